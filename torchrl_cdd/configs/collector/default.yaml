updates_per_epoch: 1   # gradient updates per collected episode (the paper: 1)
compile_policy: false  # torch.compile the acting step (10-40 s to compile; docs: Training, Speed)
lean_policy: true      # act with LeanActingStep where one env trains (the same actions, less overhead)
