"""The arena's gymnasium id, registered when :mod:`torchrl_cdd` is imported.

``gymnasium.make("torchrl_cdd/CDD-v0")`` works after ``import torchrl_cdd``: the id points at
:class:`~torchrl_cdd.envs.gym.CDDGymEnv` by name, so registering it imports neither PyBullet nor TorchRL (the
environment's modules load on the first ``gymnasium.make``). Gymnasium 1.x has no plugin entry points, so the id
cannot be registered before the package is imported.
"""

from __future__ import annotations

import gymnasium

__all__ = ["GYM_ID", "GYM_MAX_EPISODE_STEPS", "register_gym_env"]

#: The arena's gymnasium id.
GYM_ID = "torchrl_cdd/CDD-v0"
#: The episode's step limit the id is registered with: the paper's 30 steps (``torchrl_cdd.envs.core.MAX_STEPS``,
#: tested equal), so ``env.spec.max_episode_steps`` tells generic tools the limit.
GYM_MAX_EPISODE_STEPS = 30


def register_gym_env() -> None:
    """Register :data:`GYM_ID` with gymnasium (idempotent)."""
    if GYM_ID not in gymnasium.registry:
        gymnasium.register(
            id=GYM_ID, entry_point="torchrl_cdd.envs.gym:CDDGymEnv", max_episode_steps=GYM_MAX_EPISODE_STEPS
        )
