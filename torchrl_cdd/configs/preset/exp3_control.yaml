# @package _global_
preset_name: exp3_control
epochs: 60000
loss:
  curiosity: all
env:
  vocabulary: 3
  exceptions: pseudo_exceptions
