# @package _global_
preset_name: exp1_sensory_motor
epochs: 60000
loss:
  curiosity: sensory_motor
env:
  vocabulary: 3
  exceptions: none
