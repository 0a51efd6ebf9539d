# @package _global_
preset_name: exp2_set1
epochs: 60000
loss:
  curiosity: all
env:
  vocabulary: 1
  exceptions: none
