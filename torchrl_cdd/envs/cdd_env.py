"""The paper's task as a TorchRL environment: :class:`CDDEnv`.

A truck-crane robot, two objects, a command voice naming one of them and a verb, and a tutor's feedback voice
(paper "Results"; reference_code.rst §1-§2). The world is :class:`~torchrl_cdd.envs.arena.Arena`; the rules are
:mod:`torchrl_cdd.envs.rules`; episode sampling is :mod:`torchrl_cdd.envs.task`; :class:`~torchrl_cdd.envs.core.CDDCore`
ties them together and is shared with the gymnasium env.

Keys and specs (``torchrl_cdd.keys``; unbatched env, batch size ``[]``):

============================  ===============================================  =====================================
key                           spec                                             meaning
============================  ===============================================  =====================================
``vision``                    Bounded [0, 1], float32 (4, 16, 16)              RGB + normalised depth, channel-first
``touch``                     Bounded [0, 1], float32 (16,)                    body 6, arm 4, hand 6 (§1.8)
``proprioception``            Unbounded float32 (4,)                           yaw, pitch, speeds (§1.9; not clipped)
``command``                   Categorical(18) int64 (3,)                       the commanded goal's token ids
``feedback``                  Categorical(18) int64 (3,)                       what was in progress last step
``action``                    Bounded [-1, 1] float32 (4,)                     wheels L/R, arm yaw / pitch speed
``reward``                    Unbounded float32 (1,)                           10 * 0.99^(k-1) on a win at step k
``done`` / ``terminated`` /   Categorical(2) bool (1,)                         terminated on a win, truncated at
``truncated``                                                                  ``max_steps`` (30)
``success``                   Categorical(2) bool (1,), in the done spec       this step won (the episode's success;
                                                                               a win terminates, so it equals
                                                                               ``terminated``)
============================  ===============================================  =====================================

The observation spec is built from the modality table (:mod:`~torchrl_cdd.modules.modalities`; ``modalities=``,
the paper's five by default): a voice is ``Categorical``, a sense ``Bounded`` in its bounds or ``Unbounded``. It holds
the modalities only, so a generic "every observation" pipeline (``CatTensors`` over
``env.observation_keys``) never sees the answer: the success flag is a done entry, and the real goal and its split
are properties of the env (:attr:`CDDEnv.real_goal`, :attr:`CDDEnv.goal_is_train`, :attr:`CDDEnv.task`), not step
outputs. A reset still takes a commanded goal from its input tensordict's ``"goal"`` (verb, colour, shape indices)
or its ``goal=`` keyword.

Bad input: a NaN/inf action, a non-float dtype or a shape other than (4,) raises ``ValueError``; an action outside
[-1, 1] raises too unless ``clip_actions=True`` (default ``False``: raise).
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch.profiler import record_function
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from torchrl_cdd import keys
from torchrl_cdd.envs.arena import Arena
from torchrl_cdd.envs.core import ACTION_SIZE, CDDCore, CoreOptions
from torchrl_cdd.envs.rules import StepOutcome
from torchrl_cdd.envs.task import EpisodeTask
from torchrl_cdd.language import NUM_TOKENS, ExceptionMap, Goal, Split, Vocabulary
from torchrl_cdd.modules.modalities import Modality

if TYPE_CHECKING:
    from typing_extensions import Unpack  # PEP 692 (typing.Unpack from Python 3.11)

__all__ = ["CDDEnv"]


def _observation_spec(modality: Modality, shape: tuple[int, ...]) -> TensorSpec:
    """A modality's spec: token ids (a voice), a sense in its bounds, or an unbounded sense."""
    if modality.kind == "voice":
        return Categorical(NUM_TOKENS, shape=shape, dtype=torch.int64)
    if modality.bounds is None:
        return Unbounded(shape=shape, dtype=torch.float32)
    return Bounded(*modality.bounds, shape=shape, dtype=torch.float32)


class CDDEnv(EnvBase):
    """Curiosity-driven development task (Tinker, Doya, Tani) as an unbatched TorchRL ``EnvBase``.

    Args:
        vocabulary: vocabulary scale 1, 2 or 3 (default, the full 180-goal vocabulary; paper Table 2) or a
            :class:`~torchrl_cdd.language.Vocabulary` (custom words and splits).
        split: where sampled goals come from: "train" (default), "test" or "all".
        exceptions: ``None``/"none", "exceptions" (the paper's swap of "watch magenta pillar" and "be near green
            pole"), "pseudo_exceptions" (the control) or an :class:`~torchrl_cdd.language.ExceptionMap`.
        max_steps: steps before truncation (30).
        seed: seed of the env's ``numpy.random.Generator`` (all of its randomness); ``None`` seeds from entropy.
        device: where the tensordicts live ("cpu" default; the physics always runs on the CPU).
        clip_actions: clip out-of-range actions to [-1, 1] instead of raising ``ValueError`` (default: raise).
        reference_control_feedback: in the pseudo-exception control, report performing the goal as silence as the
            reference does (quirk #6, reference_code.rst §2.4); default ``False`` reports its normal name.
        arena_kwargs: keyword arguments for :class:`~torchrl_cdd.envs.arena.Arena` (physics, camera).
        rule_thresholds: the verbs' thresholds (default: the reference's values, see
            :class:`~torchrl_cdd.envs.rules.RuleThresholds`).
        win_reward_value: reward of a win on the first step (10); ``step_discount`` (0.99) discounts it per step.
        min_object_distance, max_object_distance: the objects' distance from the robot at reset, U(4, 8).

    ``reset(goal=...)`` runs a given *commanded* goal (a :class:`~torchrl_cdd.language.Goal`, its text, or its
    (verb, colour, shape) indices), e.g. for an evaluation sweep; otherwise a goal is sampled from ``split``. The
    keyword passes through :class:`~torchrl.envs.TransformedEnv` (which drops unknown tensordict entries on reset);
    on a bare ``CDDEnv`` a reset tensordict with ``goal`` = the indices, int64 (3,), works too. Note that the
    ``goal`` *observation* is the real goal, which differs for an exception.

    Examples:
        >>> env = CDDEnv(seed=0)
        >>> td = env.reset()
        >>> td["command"].shape, td["vision"].shape
        (torch.Size([3]), torch.Size([4, 16, 16]))
        >>> td = env.rand_step(td)
        >>> td["next", "feedback"].dtype
        torch.int64
        >>> env.close()
    """

    def __init__(
        self, *, seed: int | None = None, device: torch.device | str = "cpu", **options: Unpack[CoreOptions]
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self._core = CDDCore(**options)
        self._rng = np.random.default_rng(seed)
        self._last_outcome: StepOutcome | None = None
        #: what a step's tensordict takes from the engine's observation: each modality, and the success flag
        self._observation_keys = (*(m.name for m in self._core.modalities), keys.SUCCESS)
        self._make_specs()

    # ------------------------------------------------------------------------------------------------- specs
    def _make_specs(self) -> None:
        bool_flag = Categorical(2, shape=(1,), dtype=torch.bool)
        shapes = self._core.observation_shapes()
        self.observation_spec = Composite(
            {m.name: _observation_spec(m, shapes[m.name]) for m in self._core.modalities}, shape=()
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=torch.float32)
        self.reward_spec = Unbounded(shape=(1,), dtype=torch.float32)
        self.done_spec = Composite(
            {
                keys.DONE: bool_flag.clone(),
                keys.TERMINATED: bool_flag.clone(),
                keys.TRUNCATED: bool_flag.clone(),
                keys.SUCCESS: bool_flag.clone(),
            },
            shape=(),
        )

    # -------------------------------------------------------------------------------------------- properties
    @property
    def arena(self) -> Arena:
        """The PyBullet world (privileged state for oracles and tests)."""
        return self._core.arena

    @property
    def goal(self) -> Goal:
        """The commanded goal of the current episode."""
        return self._core.goal

    @property
    def real_goal(self) -> Goal:
        """The goal that reward and win use (the commanded goal unless it is an exception)."""
        return self._core.real_goal

    @property
    def goal_is_train(self) -> bool:
        """Whether the commanded goal is one of the vocabulary's training goals."""
        return self.task.split == "train"

    @property
    def task(self) -> EpisodeTask:
        """The current episode's task: goals, objects and positions."""
        return self._core._require_task()

    @property
    def last_outcome(self) -> StepOutcome | None:
        """The rules' verdict on the last step (``None`` right after a reset)."""
        return self._last_outcome

    @property
    def vocabulary(self) -> Vocabulary:
        return self._core.vocabulary

    @property
    def exceptions(self) -> ExceptionMap:
        return self._core.exceptions

    @property
    def split(self) -> Split:
        return self._core.split

    @property
    def max_steps(self) -> int:
        return self._core.max_steps

    @property
    def step_count(self) -> int:
        """Steps taken in the current episode."""
        return self._core.steps

    # -------------------------------------------------------------------------------------------- EnvBase API
    def _to_tensordict(self, obs: dict[str, np.ndarray], extra: dict[str, torch.Tensor] | None = None) -> TensorDict:
        data = {k: torch.from_numpy(np.array(obs[k], copy=True)) for k in self._observation_keys}
        if extra:
            data.update(extra)
        return TensorDict(data, batch_size=torch.Size([]), device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: object) -> TensorDictBase:
        goal = kwargs.pop("goal", None)
        if goal is None and tensordict is not None and keys.GOAL in tensordict:
            goal = tensordict.get(keys.GOAL)
        self._rng_state_at_reset = copy.deepcopy(self._rng.bit_generator.state)
        obs = self._core.reset(self._rng, goal=goal)
        self._last_outcome = None
        false = torch.zeros(1, dtype=torch.bool)
        return self._to_tensordict(
            obs, {keys.DONE: false.clone(), keys.TERMINATED: false.clone(), keys.TRUNCATED: false.clone()}
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        with record_function("cdd/env_step"):  # a torch.profiler label (benchmarks/epoch_profile.py)
            result = self._core.step(tensordict.get(keys.ACTION))
        self._last_outcome = result.outcome
        return self._to_tensordict(
            result.observation,
            {
                keys.REWARD: torch.tensor([result.reward], dtype=torch.float32),
                keys.DONE: torch.tensor([result.terminated or result.truncated]),
                keys.TERMINATED: torch.tensor([result.terminated]),
                keys.TRUNCATED: torch.tensor([result.truncated]),
            },
        )

    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    def rng_state(self) -> dict[str, Any]:
        """The goal/placement generator's state now and just before the last reset (for exact resumes)."""
        return {
            "current": copy.deepcopy(self._rng.bit_generator.state),
            "before_last_reset": copy.deepcopy(self.__dict__.get("_rng_state_at_reset")),
        }

    def set_rng_state(self, state: dict[str, Any], *, rewind_to_last_reset: bool = False) -> None:
        """Restore :meth:`rng_state`. With ``rewind_to_last_reset`` the next reset redraws the same episode as the
        last one did: a collector hands over an episode after it has already reset into the next one, so a resumed
        run rewinds to that reset before its new collector's first reset."""
        which = "before_last_reset" if rewind_to_last_reset and state.get("before_last_reset") else "current"
        self._rng.bit_generator.state = copy.deepcopy(state[which])

    # ----------------------------------------------------------------------------------------------- extras
    def render(self, view: str = "shoulder", size: int = 256) -> np.ndarray:
        """An RGB picture, uint8 (size, size, 3): "shoulder" (over the robot's right shoulder), "agent" (the
        robot's own camera, upscaled) or "above" (top-down)."""
        return self._core.render(view=view, size=size)

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Disconnect the arena's PyBullet client. Closing twice is harmless."""
        core = self.__dict__.get("_core")
        if core is not None and not self.__dict__.get("_arena_closed", False):
            core.close()
            self.__dict__["_arena_closed"] = True
        super().close(raise_if_closed=raise_if_closed)
