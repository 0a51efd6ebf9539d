# @package _global_
# The paper's agent, trained faster (docs: "Developing faster"): the paper's model, senses, language and curiosity
# settings, on fidelity=improved, with the two levers the probes chose, for 10,000 epochs (a sixth of the paper's):
#   replay.hindsight=1.0  an episode whose feedback voice completed a learned goal other than its command is replayed
#                         as if commanded that goal (FeedbackHindsight), so wins reach the replay from the start;
#   loss.sac_updates=8    eight SAC steps per update on the batch's world-model latents (the world model's pass, two
#                         thirds of an update, is not repeated), which also steps the entropy temperature 8x as often.
preset_name: fast
epochs: 10000
fidelity: improved
replay:
  hindsight: 1.0
loss:
  sac_updates: 8
