# @package _global_
preset_name: exp3_exceptions
epochs: 60000
loss:
  curiosity: all
env:
  vocabulary: 3
  exceptions: exceptions
