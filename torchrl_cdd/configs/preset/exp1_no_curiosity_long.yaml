# @package _global_
preset_name: exp1_no_curiosity_long
epochs: 120000
loss:
  curiosity: none
env:
  vocabulary: 3
  exceptions: none
