"""The episode engine shared by the TorchRL env (:class:`~torchrl_cdd.envs.cdd_env.CDDEnv`) and the gymnasium env
(:class:`~torchrl_cdd.envs.gym.CDDGymEnv`): arena + task sampling + rules + voices, in NumPy.

Both front ends own a :class:`CDDCore` and only translate its NumPy observations into their own containers, so
the goal sampling, the rules, the feedback timing and the input checks exist once.

Time convention (reference_code.rst §1.11, §1.12): the observation returned by :meth:`CDDCore.step` for step t (1-based
k = t + 1) is o_{t+1}; its feedback voice names what was in progress during step t. At reset the feedback is
silence. The episode terminates on a win and is truncated after ``max_steps`` steps without one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypedDict

import numpy as np
from numpy.typing import ArrayLike

from torchrl_cdd import keys
from torchrl_cdd.envs.actions import ACTION_SIZE, validate_action
from torchrl_cdd.envs.arena import Arena
from torchrl_cdd.envs.rules import RuleThresholds, RuleTracker, StepOutcome, win_reward
from torchrl_cdd.envs.task import EpisodeTask, sample_task
from torchrl_cdd.language import (
    SILENCE_TOKENS,
    ExceptionMap,
    Goal,
    LanguageError,
    Split,
    Vocabulary,
    exception_map,
    vocabulary,
)
from torchrl_cdd.modules.modalities import PAPER_MODALITIES, Modality, ModalityTable, check_modalities
from torchrl_cdd.modules.sizes import WorldModelSizes

__all__ = [
    "CoreOptions",
    "ACTION_SIZE",
    "TOUCH_SIZE",
    "PROPRIOCEPTION_SIZE",
    "MAX_STEPS",
    "CDDCore",
    "StepResult",
    "validate_action",
    "as_goal",
]

MAX_STEPS = 30  # steps of an episode without a win before it is truncated (reference_code.rst §1.12)
TOUCH_SIZE = 16  # body 6, arm 4, hand 6 (reference_code.rst §1.8)
PROPRIOCEPTION_SIZE = 4  # [yaw, pitch, yaw speed, pitch speed], normalised (reference_code.rst §1.9)


class CoreOptions(TypedDict, total=False):
    """The episode engine's keywords (:class:`CDDCore`, which documents them and holds their defaults), taken as
    they are by both front ends (:class:`~torchrl_cdd.envs.cdd_env.CDDEnv`, :class:`~torchrl_cdd.envs.gym.CDDGymEnv`).
    """

    vocabulary: int | str | Vocabulary
    split: Split
    exceptions: str | ExceptionMap | None
    max_steps: int
    clip_actions: bool
    reference_control_feedback: bool
    rule_thresholds: RuleThresholds | None
    win_reward_value: float
    step_discount: float
    min_object_distance: float
    max_object_distance: float
    arena_kwargs: Mapping[str, Any] | None
    modalities: Sequence[Modality]


def as_goal(value: Goal | str | Sequence[int] | np.ndarray) -> Goal:
    """A :class:`Goal` from a Goal, a phrase ("push left red cone") or three (verb, colour, shape) *indices*."""
    if isinstance(value, Goal):
        return value
    if isinstance(value, str):
        return Goal.parse(value)
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    arr = np.asarray(value)
    if arr.shape != (3,) or arr.dtype.kind not in "iu":
        raise LanguageError(
            f"a goal must be a Goal, a phrase or 3 integer (verb, colour, shape) indices; got {arr.tolist()!r} "
            f"with dtype {arr.dtype}"
        )
    return Goal(*(int(x) for x in arr))


@dataclass(frozen=True)
class StepResult:
    """What :meth:`CDDCore.step` returns."""

    observation: dict[str, np.ndarray]
    reward: float
    terminated: bool
    truncated: bool
    outcome: StepOutcome


class CDDCore:
    """Arena, task sampling, rules and voices over one episode at a time.

    Args:
        vocabulary: a scale (1, 2, 3 or "set1"...) or a :class:`~torchrl_cdd.language.Vocabulary`.
        split: where goals are sampled from: "train", "test" or "all".
        exceptions: ``None``/"none", "exceptions", "pseudo_exceptions" or an
            :class:`~torchrl_cdd.language.ExceptionMap` (reference_code.rst §2.4).
        max_steps: steps before truncation (30, reference_code.rst §1.12).
        clip_actions: clip out-of-range actions to [-1, 1] instead of raising (default: raise).
        reference_control_feedback: in the pseudo-exception control, report performing the goal as silence, like
            the reference (quirk #6), instead of its name.
        rule_thresholds: the verbs' thresholds (default: the reference's, :class:`RuleThresholds`).
        win_reward_value: reward of a win at step 1 (10).
        step_discount: per-step discount of the win reward (0.99).
        min_object_distance, max_object_distance: the objects' distance range from the robot (4, 8).
        arena_kwargs: keyword arguments of :class:`~torchrl_cdd.envs.arena.Arena`.
        modalities: the modality table whose observations an episode emits, each read by its ``read``
            (:data:`~torchrl_cdd.modules.modalities.PAPER_MODALITIES` by default).
    """

    def __init__(
        self,
        *,
        vocabulary: int | str | Vocabulary = 3,
        split: Split = "train",
        exceptions: str | ExceptionMap | None = None,
        max_steps: int = MAX_STEPS,
        clip_actions: bool = False,
        reference_control_feedback: bool = False,
        rule_thresholds: RuleThresholds | None = None,
        win_reward_value: float = 10.0,
        step_discount: float = 0.99,
        min_object_distance: float = 4.0,
        max_object_distance: float = 8.0,
        arena_kwargs: Mapping[str, Any] | None = None,
        modalities: Sequence[Modality] = PAPER_MODALITIES,
    ) -> None:
        if split not in ("train", "test", "all"):
            raise ValueError(f"split must be 'train', 'test' or 'all', got {split!r}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be an int >= 1, got {max_steps!r}")
        if not 0 < min_object_distance <= max_object_distance:
            raise ValueError(
                f"need 0 < min_object_distance <= max_object_distance, got {min_object_distance}, {max_object_distance}"
            )
        self.vocabulary: Vocabulary = vocabulary if isinstance(vocabulary, Vocabulary) else _vocabulary(vocabulary)
        self.split: Split = split
        self.exceptions: ExceptionMap = exception_map(exceptions)
        self.max_steps = max_steps
        self.clip_actions = bool(clip_actions)
        self.reference_control_feedback = bool(reference_control_feedback)
        self.rule_thresholds = rule_thresholds if rule_thresholds is not None else RuleThresholds()
        self.win_reward_value = float(win_reward_value)
        self.step_discount = float(step_discount)
        self.min_object_distance = float(min_object_distance)
        self.max_object_distance = float(max_object_distance)
        self.modalities: ModalityTable = check_modalities(modalities)
        self.arena = Arena(**dict(arena_kwargs or {}))
        self.task: EpisodeTask | None = None
        self.tracker: RuleTracker | None = None
        self.steps = 0
        self.feedback: tuple[int, int, int] = SILENCE_TOKENS
        self.success = False
        self.done = True

    # ----------------------------------------------------------------------------------------------- properties
    @property
    def goal(self) -> Goal:
        """The commanded goal of the current episode."""
        return self._require_task().commanded

    @property
    def real_goal(self) -> Goal:
        """The goal that reward and win use (differs from :attr:`goal` only for an exception)."""
        return self._require_task().real_goal

    @property
    def image_size(self) -> int:
        return int(getattr(self.arena, "image_size", 16))

    @property
    def commanded_tokens(self) -> tuple[int, int, int]:
        """The command voice of the episode: the commanded goal's token ids."""
        return self._require_task().commanded.tokens

    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        """The shape of each modality's observation: the table's, with the arena camera's image (RGB-D)."""
        size = self.image_size
        sizes = WorldModelSizes(vision_shape=(4, size, size))
        return {m.name: m.observation_shape(sizes) for m in self.modalities}

    def _require_task(self) -> EpisodeTask:
        if self.task is None:
            raise RuntimeError("no episode yet: call reset() first")
        return self.task

    # ------------------------------------------------------------------------------------------------- episode
    def reset(self, rng: np.random.Generator, goal: Goal | str | Sequence[int] | None = None) -> dict[str, np.ndarray]:
        """Start an episode (a sampled goal, or the given *commanded* goal) and return o_0."""
        commanded = None if goal is None else as_goal(goal)
        self.task = sample_task(
            rng,
            self.vocabulary,
            self.split,
            self.exceptions,
            goal=commanded,
            min_distance=self.min_object_distance,
            max_distance=self.max_object_distance,
        )
        self.tracker = RuleTracker(
            self.task.commanded,
            self.task.real_goal,
            is_exception=self.task.is_exception,
            thresholds=self.rule_thresholds,
            reference_control_feedback=self.reference_control_feedback,
        )
        self.arena.reset(self.task.objects, self.task.positions)
        self.steps = 0
        self.feedback = SILENCE_TOKENS
        self.success = False
        self.done = False
        return self.observation()

    def step(self, action: ArrayLike) -> StepResult:
        """Run one agent step (20 physics substeps) and apply the rules."""
        if self.done:
            raise RuntimeError("the episode is over (win or truncation): call reset() before stepping again")
        a = validate_action(action, clip=self.clip_actions)
        measurements = self.arena.step(a)
        assert self.tracker is not None
        outcome = self.tracker.step(measurements)
        self.steps += 1
        self.feedback = outcome.feedback_tokens
        self.success = outcome.win
        reward = (
            win_reward(self.steps, reward=self.win_reward_value, discount=self.step_discount) if outcome.win else 0.0
        )
        terminated = outcome.win
        truncated = not terminated and self.steps >= self.max_steps
        self.done = terminated or truncated
        return StepResult(self.observation(), reward, terminated, truncated, outcome)

    def observation(self) -> dict[str, np.ndarray]:
        """The current observation (each modality of the table) plus the info entries, as NumPy arrays."""
        task = self._require_task()
        return {
            **{m.name: m.observe(self) for m in self.modalities},
            keys.SUCCESS: np.asarray([self.success], dtype=bool),
            keys.GOAL: np.asarray((task.real_goal.verb, task.real_goal.colour, task.real_goal.shape), dtype=np.int64),
            keys.GOAL_IS_TRAIN: np.asarray([task.split == "train"], dtype=bool),
        }

    def render(self, view: str = "shoulder", size: int = 256) -> np.ndarray:
        """An RGB picture, uint8 (size, size, 3): "shoulder", "agent" or "above" (see ``Arena.render``)."""
        self._require_task()
        return self.arena.render(view=view, size=size)

    def close(self) -> None:
        self.arena.close()


def _vocabulary(scale: int | str) -> Vocabulary:
    return vocabulary(scale)
