# Free energy, curiosity and SAC (paper Eqs. 1, 3, 4; reference_code.rst §4.2-§4.6).
curiosity: all         # none | sensory_motor | all (paper Table S9)
dkl_max: 1.0           # clamp of each per-modality KL in the intrinsic reward
gamma: 0.9
tau: 0.1               # soft target update
actor_delay: 2         # actor and alpha update every 2nd update
target_entropy_per_dim: -1.5   # the reference's per-dimension target; the summed-log-prob target is 4x this
alpha_init: null               # initial entropy temperature; null: 1 / action_size = 0.25 (the reference's 1 on a mean log-prob)
action_prior_coef: 0.05        # the reference's normal_alpha (policy prior N(0, I) on the action)
sac_updates: 1                 # SAC steps per update on the batch's world-model latents (1: the paper's)
td_lambda: null                # the critics' target: null = TD(0) (the paper's), or TD(lambda) with this lambda
