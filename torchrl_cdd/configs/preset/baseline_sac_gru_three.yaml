# @package _global_
# The SAC-GRU baseline on watch / be near / push forward only (paper Supplementary "Experiment 1", Fig. S9; the
# reference's "three_tasks"): Set 3 restricted to those verbs (30 learned and 60 unlearned goals).
preset_name: baseline_sac_gru_three
epochs: 60000
agent:
  architecture: sac_gru
loss:
  curiosity: none
env:
  vocabulary: 3
  verbs: [watch, be near, push forward]
  exceptions: none
