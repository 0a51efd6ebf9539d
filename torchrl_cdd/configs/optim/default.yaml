lr: 3.0e-4
alpha_lr: null         # the entropy temperature's learning rate (null: lr, the paper's)
weight_decay: 1.0e-5
precision: fp32        # fp32 | bf16 (the world model's forward under bf16 autocast; docs: Training, Speed)
