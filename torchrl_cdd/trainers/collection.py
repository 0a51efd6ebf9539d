"""The training environments of a run and the random state an exact resume needs from them.

A collector hands over an episode after it has already reset its environment into the next one, and TorchRL's
checkpointing does not capture an environment's goal/placement generator. :class:`TrainingEnvs` builds the
training environment (one :class:`~torchrl_cdd.envs.CDDEnv`, or a :class:`~torchrl.envs.ParallelEnv` of
``num_envs``), saves every generator's state, and on a resume rewinds each to just before that last reset, so the
new collector's first reset draws what the uninterrupted run drew.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from torchrl.collectors import Collector
from torchrl.envs import EnvBase, ParallelEnv

from torchrl_cdd.trainers.builders import make_env, make_env_factory
from torchrl_cdd.trainers.checkpoint import CheckpointError
from torchrl_cdd.trainers.config import TrainConfig

__all__ = ["TrainingEnvs", "GeneratorStates"]

#: The training environments' generator states: one environment's, or one per worker of a ``ParallelEnv``.
GeneratorStates = dict[str, Any] | list[dict[str, Any]]


class TrainingEnvs:
    """The training environment(s) of ``config`` (``env.num_envs`` of them, seeded by ``seed``): ``env`` (what the
    collector steps), and a run part (:mod:`~torchrl_cdd.trainers.parts`) holding their generators' states.

    With one environment it is a :class:`~torchrl_cdd.envs.CDDEnv`; with more, a ``ParallelEnv`` whose workers each
    have their own generator, seeded apart by ``ParallelEnv.set_seed``. :attr:`name` is the checkpoint entry:
    ``train_env`` (one environment) or ``train_envs`` (one state per worker, in order).

    A collector resets its environment when it is built, and hands over each episode after it has already reset
    into the next one. So :meth:`load_state_dict` rewinds every generator to just before that last reset and then
    resets :attr:`collector` (set once the collector is built), whose reset draws what the uninterrupted run drew.
    """

    def __init__(self, config: TrainConfig, *, device: torch.device) -> None:
        num_envs, seed, env_kwargs = config.env.num_envs, config.seed, config.env_kwargs()
        self.collector: Collector | None = None
        self.name = "train_env" if num_envs == 1 else "train_envs"
        if num_envs == 1:
            self.env: EnvBase = make_env(split="train", seed=seed, device=device, **env_kwargs)
            return
        factory: Callable[[], EnvBase] = make_env_factory(split="train", seed=seed, device=device, **env_kwargs)
        self.env = ParallelEnv(num_envs, factory)
        self.env.set_seed(seed)

    def state_dict(self) -> GeneratorStates:
        if isinstance(self.env, ParallelEnv):
            return list(self.env.rng_state())
        return self.env.rng_state()

    def load_state_dict(self, state: GeneratorStates) -> None:
        if not isinstance(self.env, ParallelEnv):
            self.env.set_rng_state(state, rewind_to_last_reset=True)
        else:
            if not isinstance(state, list) or len(state) != self.env.num_workers:
                raise CheckpointError(
                    f"checkpoint holds no random state for each of the {self.env.num_workers} training environments "
                    "(it was written by an older version, which could not resume several envs exactly)"
                )
            for index, worker_state in enumerate(state):
                self.env[index].set_rng_state(worker_state, rewind_to_last_reset=True)
        if self.collector is not None:
            self.collector.reset()
