updates_per_epoch: 1   # gradient updates per collected episode (the paper: 1)
