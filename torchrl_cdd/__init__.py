"""torchrl-cdd: curiosity-driven development of action and language, as TorchRL components.

Reproduces Tinker, Doya & Tani, *Curiosity-Driven Development of Action and Language in Robots Through
Self-Exploration*: a truck-crane robot in PyBullet (:mod:`torchrl_cdd.envs`), a per-modality VRNN world model
with SAC actor and twin critics (:mod:`torchrl_cdd.modules`), and free-energy, KL-curiosity and SAC losses
(:mod:`torchrl_cdd.losses`).
"""

from torchrl_cdd.registration import register_gym_env as _register_gym_env

__version__ = "0.1.0"

_register_gym_env()  # gymnasium.make("torchrl_cdd/CDD-v0") after `import torchrl_cdd` (torchrl_cdd.registration)
