# @package _global_
preset_name: exp1_no_curiosity
epochs: 60000
loss:
  curiosity: none
env:
  vocabulary: 3
  exceptions: none
