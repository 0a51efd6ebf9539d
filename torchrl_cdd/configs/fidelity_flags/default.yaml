# Single fidelity flags (torchrl_cdd.fidelity.FidelityFlags; docs: differences). null: the value of the run's
# `fidelity` mode (reference: every flag true, as the authors' code; improved: every flag false). true or false sets
# that flag alone, e.g. `fidelity=reference fidelity_flags.done_at_time_limit=false`.
done_at_time_limit: null       # the critic target stops at the 30-step limit as well as at a win
padding_dilution: null         # accuracy, complexity and critic losses averaged over padded slots too (quirk #8)
batchnorm_over_padding: null   # the encoders' and decoders' BatchNorm statistics include the padded frames
sequential_sac: null           # critics, then actor on the updated critics, then alpha on a fresh sample
store_after_update: null       # an epoch's update runs before its episode is stored (first update at epoch 2)
reference_tanh: null           # the tanh log-density with log(1 - a^2 + 1e-6)
silent_voice_init: null        # heads start from the Xavier fan-in that included the silent robot voice
reference_robot: null          # colliding wheels and camera discs, pure black parts
white_floor: null              # a white floor (else light warm grey)
default_light: null            # PyBullet's default camera light (else a fixed directional light)
gaussian_resize: null          # skimage's Gaussian pre-filter before the 32 -> 16 resize
zbuffer_depth: null            # depth as the per-image min-max of the raw z-buffer (else metric depth / far)
reference_near_plane: null     # the camera's near plane at 0.91 (else 0.92)
joint_overshoot: null          # joints past a limit are only restored afterwards (overshoot up to 0.04 rad)
silent_control_feedback: null  # in the pseudo-exception control, a performed goal is answered with silence (quirk #6)
