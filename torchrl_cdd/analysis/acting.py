"""Play one episode of a trained agent on a chosen goal, step by step, for the analyses that need the model's state.

Why not ``TransformedEnv(env, policy primers).rollout(...)``: TorchRL's ``TransformedEnv.reset`` passes to the
base environment only the reset keys and the state-spec keys of the input tensordict, so a ``goal`` entry never
reaches :class:`~torchrl_cdd.envs.CDDEnv` and the episode runs a *sampled* goal instead (TorchRL 0.14.1). The
loop here resets the base environment itself and does what the primers and ``InitTracker`` do: ``belief``
(h_{-1}) and ``prev_action`` (a_{-1}) start at zero and ``is_init`` is set at step 0 only (docs/keys.rst).

:func:`initial_state` and :func:`next_state` are the two halves of that loop; :func:`play_episode` puts them
together and returns the episode in the layout of ``env.rollout`` (``[T]``, root = step t, ``"next"`` = step t + 1),
which :class:`~torchrl_cdd.modules.CDDWorldModel` reads after an ``unsqueeze(0)``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_cdd import keys
from torchrl_cdd.envs.cdd_env import CDDEnv
from torchrl_cdd.language import Goal

__all__ = ["goal_reset", "initial_state", "next_state", "play_episode"]

_OBS_KEYS = (*keys.MODALITIES, keys.SUCCESS, keys.DONE, keys.TERMINATED, keys.TRUNCATED)


def goal_reset(env: CDDEnv, goal: Goal) -> TensorDictBase:
    """Reset ``env`` to the commanded ``goal`` and check that the command voice carries it."""
    if not isinstance(goal, Goal):
        raise TypeError(f"goal must be a Goal, got {type(goal).__name__}")
    td = env.reset(TensorDict({keys.GOAL: torch.tensor([goal.verb, goal.colour, goal.shape], device=env.device)}, []))
    if env.goal != goal:  # pragma: no cover - guards against a reset that ignores the goal
        raise RuntimeError(f"the environment reset to {env.goal.text!r} instead of the commanded {goal.text!r}")
    return td


def initial_state(observation: TensorDictBase, *, hidden_size: int, action_size: int) -> TensorDictBase:
    """The policy's input at step 0: o_0, zero ``belief`` and ``prev_action``, ``is_init`` set."""
    td = observation.select(*_OBS_KEYS, strict=False).clone()
    device = td.get(keys.VISION).device
    td.set(keys.BELIEF, torch.zeros(hidden_size, device=device))
    td.set(keys.PREV_ACTION, torch.zeros(action_size, device=device))
    td.set(keys.IS_INIT, torch.ones(1, dtype=torch.bool, device=device))
    return td


def next_state(step: TensorDictBase) -> TensorDictBase:
    """The policy's input at step t + 1 from the tensordict of step t (after the policy and ``env.step``)."""
    td = step.get("next").select(*_OBS_KEYS, strict=False).clone()
    td.set(keys.BELIEF, step.get(("next", keys.BELIEF)).clone())
    td.set(keys.PREV_ACTION, step.get(("next", keys.PREV_ACTION)).clone())
    td.set(keys.IS_INIT, torch.zeros(1, dtype=torch.bool, device=td.device))
    return td


@torch.no_grad()
def play_episode(
    env: CDDEnv,
    policy: TensorDictModuleBase,
    goal: Goal,
    *,
    hidden_size: int,
    action_size: int = 4,
    max_steps: int | None = None,
    deterministic: bool = False,
) -> TensorDictBase:
    """One episode of ``policy`` on the commanded ``goal`` (until a win or ``max_steps``, default the env's).

    Returns:
        The ``[T]`` episode: root entries are step t (o_t, ``belief``, ``prev_action``, ``is_init``, the policy's
        outputs), ``"next"`` entries step t + 1 (o_{t+1}, reward, done flags, ``belief`` = h_t, ``prev_action`` =
        a_t).
    """
    limit = env.max_steps if max_steps is None else int(max_steps)
    if limit < 1:
        raise ValueError(f"max_steps must be positive, got {max_steps!r}")
    td = initial_state(goal_reset(env, goal), hidden_size=hidden_size, action_size=action_size)
    steps = []
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(mode):
        for _ in range(limit):
            td = env.step(policy(td))
            steps.append(td)
            if bool(td.get(("next", keys.DONE)).any()):
                break
            td = next_state(td)
    return torch.stack(steps)
