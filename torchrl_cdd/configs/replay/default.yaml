capacity: 256          # episodes kept (FIFO)
batch_size: 32         # episodes per update (all of them while fewer are stored)
hindsight: 0.0         # chance of replaying an episode as commanded what its feedback voice completed (0: the paper)
