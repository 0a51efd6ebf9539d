capacity: 256          # episodes kept (FIFO)
batch_size: 32         # episodes per update (all of them while fewer are stored)
