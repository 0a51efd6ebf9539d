# @package _global_
# The `fast` preset without curiosity (loss.curiosity=none): the control for the paper's H1 at a sixth of the cost
# (docs: "Developing faster").
preset_name: fast_no_curiosity
epochs: 10000
fidelity: improved
replay:
  hindsight: 1.0
loss:
  curiosity: none
  sac_updates: 8
