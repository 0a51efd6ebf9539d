backend: tensorboard   # tensorboard | none
scalar_every: 10       # epochs between scalar logs (losses, curiosity, success rates)
strip_every: 2000      # epochs between behaviour image strips (0: never)
progress_bar: true
