"""The training environments of a run and the random state an exact resume needs from them.

A collector hands over an episode after it has already reset its environment into the next one, and TorchRL's
checkpointing does not capture an environment's goal/placement generator. :class:`TrainingEnvs` builds the
training environment (one :class:`~torchrl_cdd.envs.CDDEnv`, or a :class:`~torchrl.envs.ParallelEnv` of
``num_envs``), saves every generator's state, and on a resume rewinds each to just before that last reset, so the
new collector's first reset draws what the uninterrupted run drew.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch
from torchrl.envs import EnvBase, ParallelEnv

from torchrl_cdd.trainers.builders import make_env, make_env_factory
from torchrl_cdd.trainers.checkpoint import CheckpointError
from torchrl_cdd.trainers.config import TrainConfig

__all__ = ["TrainingEnvs"]


class TrainingEnvs:
    """The training environment(s) of ``config`` (``env.num_envs`` of them, seeded by ``seed``): ``env`` (what the
    collector steps) and its checkpoint entries.

    With one environment it is a :class:`~torchrl_cdd.envs.CDDEnv`; with more, a ``ParallelEnv`` whose workers each
    have their own generator, seeded apart by ``ParallelEnv.set_seed`` on a fresh start. ``saved`` is the
    checkpoint's state on a resume (its ``train_env`` or ``train_envs`` entry is restored), else None.
    """

    def __init__(self, config: TrainConfig, *, saved: Mapping[str, Any] | None, device: torch.device) -> None:
        num_envs, seed, env_kwargs = config.env.num_envs, config.seed, config.env_kwargs()
        if num_envs == 1:
            self.env: EnvBase = make_env(split="train", seed=seed, device=device, **env_kwargs)
            if saved is not None:
                self.env.set_rng_state(saved["train_env"], rewind_to_last_reset=True)
            return
        factory: Callable[[], EnvBase] = make_env_factory(split="train", seed=seed, device=device, **env_kwargs)
        self.env = ParallelEnv(num_envs, factory)
        if saved is None:
            self.env.set_seed(seed)
            return
        workers = saved.get("train_envs")
        if not isinstance(workers, list) or len(workers) != num_envs:
            raise CheckpointError(
                f"checkpoint holds no random state for each of the {num_envs} training environments (it was "
                "written by an older version, which could not resume several envs exactly)"
            )
        for index, worker_state in enumerate(workers):
            self.env[index].set_rng_state(worker_state, rewind_to_last_reset=True)

    def state_entries(self) -> dict[str, Any]:
        """The checkpoint entries: ``train_env`` (one environment) or ``train_envs`` (one per worker, in order)."""
        if isinstance(self.env, ParallelEnv):
            return {"train_envs": list(self.env.rng_state())}
        return {"train_env": self.env.rng_state()}
