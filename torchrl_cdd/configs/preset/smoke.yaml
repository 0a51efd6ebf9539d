# @package _global_
# A short end-to-end run for tests and first contact: every part of the loop runs (20 epochs, 26 s on the idle 2-core development machine).
preset_name: smoke
epochs: 20
env:
  vocabulary: 1
replay:
  batch_size: 8
eval:
  test_every: 5
  rolling_window: 10
  sweep_every: 10
  sweep_max_goals: 2
logger:
  scalar_every: 2
  strip_every: 10
checkpoint:
  every: 10
  keep_every: 0
