# @package _global_
preset_name: exp2_set3
epochs: 60000
loss:
  curiosity: all
env:
  vocabulary: 3
  exceptions: none
