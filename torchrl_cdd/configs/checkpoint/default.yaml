every: 1000            # epochs between checkpoints (last.pt, written atomically)
keep_every: 10000      # also keep epoch_<N>.pt every this many epochs (0: never)
resume: auto           # auto (resume from the run folder's last.pt if present) | never | <path to a .pt>
overwrite: false       # a fresh start in a folder with results: refuse (false) or move them into previous/<time>/ (true)
allow_other_code: false  # resume a checkpoint that other code wrote (another package source or torch/torchrl/tensordict version): false refuses it, naming what differs
