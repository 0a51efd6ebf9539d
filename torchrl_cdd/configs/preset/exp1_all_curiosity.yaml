# @package _global_
preset_name: exp1_all_curiosity
epochs: 60000
loss:
  curiosity: all
env:
  vocabulary: 3
  exceptions: none
