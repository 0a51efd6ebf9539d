epochs: 10000
seed: 7
fidelity: improved
device: cpu
threads: 1
experiment: fast
preset_name: fast
env:
  vocabulary: 3
  verbs: null
  exceptions: none
  max_steps: 30
  num_envs: 1
  clip_actions: false
agent:
  architecture: cdd
  hidden_size: null
  agent_voice: false
loss:
  curiosity: all
  dkl_max: 1.0
  gamma: 0.9
  tau: 0.1
  actor_delay: 2
  target_entropy_per_dim: -1.5
  alpha_init: null
  action_prior_coef: 0.05
  sac_updates: 8
  td_lambda: null
collector:
  updates_per_epoch: 1
  compile_policy: false
  lean_policy: true
replay:
  capacity: 256
  batch_size: 32
  hindsight: 1.0
optim:
  lr: 0.0003
  alpha_lr: null
  weight_decay: 1.0e-05
  precision: fp32
logger:
  backend: tensorboard
  scalar_every: 10
  strip_every: 2000
  progress_bar: true
eval:
  test_every: 50
  rolling_window: 500
  sweep_every: 5000
  unlearned_every: 1000
  sweep_max_goals: null
checkpoint:
  every: 1000
  keep_every: 10000
  resume: auto
  overwrite: false
  allow_other_code: false
fidelity_flags:
  done_at_time_limit: false
  padding_dilution: false
  batchnorm_over_padding: false
  sequential_sac: false
  store_after_update: false
  reference_tanh: false
  silent_voice_init: false
  reference_robot: false
  white_floor: false
  default_light: false
  gaussian_resize: false
  zbuffer_depth: false
  reference_near_plane: false
  joint_overshoot: false
  silent_control_feedback: false
