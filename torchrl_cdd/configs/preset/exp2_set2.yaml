# @package _global_
preset_name: exp2_set2
epochs: 60000
loss:
  curiosity: all
env:
  vocabulary: 2
  exceptions: none
