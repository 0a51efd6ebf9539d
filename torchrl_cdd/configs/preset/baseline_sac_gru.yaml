# @package _global_
# The SAC-GRU baseline on all six verbs (paper Supplementary "Experiment 1", Fig. S8): TorchRL's stock SACLoss with
# a recurrent actor and recurrent critics (2.96 M parameters), no world model, no curiosity, the full vocabulary.
preset_name: baseline_sac_gru
epochs: 60000
agent:
  architecture: sac_gru
loss:
  curiosity: none
env:
  vocabulary: 3
  verbs: null
  exceptions: none
