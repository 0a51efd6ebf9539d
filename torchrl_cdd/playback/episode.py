"""One episode of a policy, played without learning or storing anything (:func:`run_episode`): what a training
run's evaluation, the dashboard's behaviour film and ``python -m torchrl_cdd.play`` all play."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_cdd import keys
from torchrl_cdd.language import Goal

__all__ = ["EpisodeOutcome", "run_episode"]


@dataclass(frozen=True)
class EpisodeOutcome:
    """What one played episode produced. ``goal`` is the commanded goal."""

    goal: Goal
    success: bool
    reward: float
    steps: int
    rollout: TensorDictBase


def _commanded_goal(td: TensorDictBase) -> Goal:
    return Goal.from_tokens(td.get(keys.COMMAND).reshape(-1).tolist())


@torch.no_grad()
def run_episode(
    env: EnvBase,
    policy: TensorDictModuleBase,
    *,
    goal: Goal | None = None,
    deterministic: bool = False,
    max_steps: int = 30,
    callback: Callable[[EnvBase, TensorDictBase], Any] | None = None,
) -> EpisodeOutcome:
    """Play one episode; ``env`` must already carry the policy's primers (:class:`~torchrl.envs.TransformedEnv` with ``get_env_transforms_from_module(policy)``, as :class:`~torchrl_cdd.trainers.evaluation.Evaluator` makes it).

    ``callback(env, tensordict)``, when given, is called after the reset and after every step, the last included
    (:meth:`~torchrl.envs.EnvBase.rollout` skips the last), e.g. to render each frame."""
    td = env.reset() if goal is None else env.reset(goal=goal)
    commanded = _commanded_goal(td)
    if callback is not None:
        callback(env, td)
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(mode):
        rollout = env.rollout(
            max_steps, policy, tensordict=td, auto_reset=False, break_when_any_done=True, callback=callback
        )
    if callback is not None:  # rollout calls it after every step but the last
        callback(env, rollout[-1].get("next"))
    nxt = rollout.get("next")
    success = bool(nxt.get(keys.SUCCESS).any())
    reward = float(nxt.get(keys.REWARD).sum())
    return EpisodeOutcome(goal=commanded, success=success, reward=reward, steps=rollout.batch_size[-1], rollout=rollout)
