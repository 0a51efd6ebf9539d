backend: tensorboard   # tensorboard | csv (TorchRL's CSVLogger, under <run>/csv) | none
scalar_every: 10       # epochs between scalar logs (losses, curiosity, success rates)
strip_every: 2000      # epochs between behaviour videos (a strip where TensorBoard cannot show video; 0: never)
progress_bar: true
