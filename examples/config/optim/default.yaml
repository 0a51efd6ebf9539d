lr: 3.0e-4
weight_decay: 1.0e-5
precision: fp32        # fp32 | bf16 (the world model's forward under bf16 autocast; docs: Training, Speed)
