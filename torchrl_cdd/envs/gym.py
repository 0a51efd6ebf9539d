"""The same task behind ``gymnasium.Env``, for users outside TorchRL: :class:`CDDGymEnv`.

Registered as ``"torchrl_cdd/CDD-v0"`` when :mod:`torchrl_cdd` is imported (:mod:`torchrl_cdd.registration`)::

    import gymnasium as gym
    import torchrl_cdd  # noqa: F401  (registers the id)

    env = gym.make("torchrl_cdd/CDD-v0", vocabulary=3, split="train")
    obs, info = env.reset(seed=0, options={"goal": "push left red cone"})

Without that import, name the module in the id and gymnasium imports it:
``gym.make("torchrl_cdd:torchrl_cdd/CDD-v0")`` (gymnasium 1.x has no plugin entry points).

It runs the very same :class:`~torchrl_cdd.envs.core.CDDCore` as :class:`~torchrl_cdd.envs.cdd_env.CDDEnv`
(goal sampling, rules, voices, input checks); only the containers differ. The env truncates at ``max_steps`` (30)
itself; the id is also registered with ``max_episode_steps=30``, so ``env.spec.max_episode_steps`` tells generic
tools the episode length. With another ``max_steps``, pass the same ``max_episode_steps`` to ``gym.make``.
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from torchrl_cdd import keys
from torchrl_cdd.envs.core import ACTION_SIZE, CDDCore, CoreOptions
from torchrl_cdd.language import NUM_TOKENS, Goal, tokens_to_text
from torchrl_cdd.modules.modalities import Modality
from torchrl_cdd.registration import GYM_ID, register_gym_env

if TYPE_CHECKING:
    from typing_extensions import Unpack  # PEP 692 (typing.Unpack from Python 3.11)

__all__ = ["CDDGymEnv", "GYM_ID", "register_gym_env"]


#: float32's finite range, proprioception's bounds in the gymnasium space (the class docstring says why).
FLOAT32_RANGE: tuple[float, float] = (float(np.finfo(np.float32).min), float(np.finfo(np.float32).max))


def _observation_space(modality: Modality, shape: tuple[int, ...]) -> spaces.Space:
    """A modality's space: token ids (a voice), a sense in its bounds, or a sense in float32's finite range."""
    if modality.kind == "voice":
        return spaces.MultiDiscrete([NUM_TOKENS] * shape[0], dtype=np.int64)
    low, high = FLOAT32_RANGE if modality.bounds is None else modality.bounds
    return spaces.Box(low, high, shape=shape, dtype=np.float32)


def _display_available() -> bool:
    """Whether a PyBullet window can open here (on Linux: an X or Wayland display is set)."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class CDDGymEnv(gymnasium.Env):
    """Curiosity-driven development task as a ``gymnasium.Env`` with a ``Dict`` observation space.

    Observation keys: ``vision`` (4, 16, 16) float32 in [0, 1], ``touch`` (16,) float32 in [0, 1],
    ``proprioception`` (4,) float32, ``command`` and ``feedback`` (3,) int64 token ids in [0, 18). Proprioception's
    bounds are float32's finite range (:data:`FLOAT32_RANGE`: any finite value, not NaN or ±inf, which the
    checker's ``contains`` then refuses): the joint angles and speeds are normalised to [0, 1] by their software
    limits, but, as in the reference, not clipped, and a joint pushed past its limit (or a speed past 8 rad/s by a
    collision) reads outside [0, 1] (reference_code.rst §1.9), so no tighter bound holds. (The TorchRL env's spec
    is ``Unbounded``, TorchRL's name for the same.)
    ``info`` holds ``success`` (bool), ``goal`` (the real goal's indices), ``goal_is_train``, ``command_text``,
    ``feedback_text`` and ``is_exception``.

    Args:
        render_mode: ``None``, ``"rgb_array"`` (:meth:`render` returns a picture) or ``"human"`` (the arena opens
            a PyBullet GUI window, which shows the episode as it runs; it needs a display, so where none exists
            ``metadata["render_modes"]`` does not list it and the constructor raises ``RuntimeError``).
        render_view: the view :meth:`render` shows in ``"rgb_array"`` mode: "shoulder", "agent" or "above".
        render_size: the rendered picture's side in pixels (256).
        options: the episode engine's keywords (:class:`~torchrl_cdd.envs.core.CoreOptions`, documented by
            :class:`~torchrl_cdd.envs.core.CDDCore`). Seeding goes through ``reset(seed=...)``.

    ``reset(options={"goal": g})`` runs the *commanded* goal ``g`` (a Goal, a phrase or (verb, colour, shape)
    indices) instead of sampling one.
    """

    #: "human" is offered only where a PyBullet window can open (a display), so that gymnasium's ``check_env``, which
    #: makes the env in every declared mode, passes on a headless machine
    metadata = {"render_modes": ["rgb_array", *(["human"] if _display_available() else [])], "render_fps": 10}

    def __init__(
        self,
        *,
        render_mode: str | None = None,
        render_view: str = "shoulder",
        render_size: int = 256,
        **options: Unpack[CoreOptions],
    ) -> None:
        if render_mode not in (None, "rgb_array", "human"):
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        if render_mode == "human":
            _require_display()
            options = {**options, "arena_kwargs": {**dict(options.get("arena_kwargs") or {}), "gui": True}}
        self.render_mode = render_mode
        self.render_view = render_view
        self.render_size = int(render_size)
        self._core = CDDCore(**options)
        shapes = self._core.observation_shapes()
        self.observation_space = spaces.Dict(
            {m.name: _observation_space(m, shapes[m.name]) for m in self._core.modalities}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32)

    # -------------------------------------------------------------------------------------------- properties
    @property
    def arena(self):
        """The PyBullet world (privileged state for oracles and tests)."""
        return self._core.arena

    @property
    def goal(self) -> Goal:
        return self._core.goal

    @property
    def real_goal(self) -> Goal:
        return self._core.real_goal

    # ------------------------------------------------------------------------------------------ gymnasium API
    def _split(self, full: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        obs = {m.name: full[m.name].copy() for m in self._core.modalities}
        task = self._core._require_task()
        info = {
            keys.SUCCESS: bool(full[keys.SUCCESS][0]),
            keys.GOAL: full[keys.GOAL].copy(),
            keys.GOAL_IS_TRAIN: bool(full[keys.GOAL_IS_TRAIN][0]),
            "is_exception": task.is_exception,
            "command_text": task.commanded.text,
            "feedback_text": _voice_text(np.asarray(self._core.feedback)),
        }
        return obs, info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        unknown = sorted(set(options or {}) - {"goal"})
        if unknown:
            raise ValueError(f"reset(options=...): unknown option(s) {unknown}; the only option is 'goal'")
        goal = None if options is None else options.get("goal")
        return self._split(self._core.reset(self.np_random, goal=goal))

    def step(self, action: ArrayLike) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """One agent step: ``(observation, reward, terminated, truncated, info)``; ``info`` also holds
        ``wrong_object`` (the step acted on an object other than the commanded one)."""
        result = self._core.step(action)
        obs, info = self._split(result.observation)
        info["wrong_object"] = result.outcome.wrong_object
        return obs, float(result.reward), bool(result.terminated), bool(result.truncated), info

    def render(self) -> np.ndarray | None:
        if self.render_mode == "human":
            return None  # the PyBullet window shows the arena as it is
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        return self._core.render(view=self.render_view, size=self.render_size)

    def close(self) -> None:
        if not getattr(self, "_closed", False):
            self._core.close()
            self._closed = True


def _require_display() -> None:
    """Raise a clear error where a PyBullet window cannot open (Linux without an X or Wayland display)."""
    if not _display_available():
        raise RuntimeError(
            "render_mode='human' opens a PyBullet window, which needs a display, and DISPLAY is not set; "
            "use render_mode='rgb_array' (or python -m torchrl_cdd.play, which writes a video)"
        )


def _voice_text(tokens: np.ndarray) -> str:
    return tokens_to_text([int(t) for t in tokens])
