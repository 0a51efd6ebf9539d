"""Mental planning: closed-loop imagination of a trained agent from its first real observation (paper Fig. 6).

The paper's procedure (Results, "mental planning"): the robot receives a real observation only at the first step;
afterwards it takes its own predictions as if they were its observations, and acts on the belief they produce.
:func:`mental_plan` does exactly that, step by step (t = 0, 1, ...):

1. the agent's input x_t is the real o_t at t = 0 and its own prediction ô_t afterwards: vision, touch and
   proprioception as the decoders predict them, the feedback voice as the argmax token of each position of the
   feedback decoder's logits, and the command voice unchanged (the command is constant over an episode);
2. the acting policy runs on x_t as it would on a real observation: the encoders, the VRNN **posterior** on those
   inputs (the paper's "views its predicted sensory observations as if they are true inputs"; the prior is not
   used), h_t, and the actor's action a_t;
3. the decoders predict ô_{t+1} from (h_t, enc(a_t)) (reference_code.rst §3.3);
4. a_t is executed in the real environment, which gives the true o_{t+1} and the over-the-shoulder view. The
   "truth" rows of Fig. 6 are therefore what the robot's imagined plan really does in the world.

The result holds, for the frames 0..T (T steps, T + 1 frames): the shoulder views, the real vision o_t, the
imagined vision (x_t: o_0 at frame 0, ô_t afterwards, so the error is exactly 0 at frame 0) and the per-frame
error :func:`~torchrl_cdd.analysis.figures.imagined_vision_error`. With ``feed="real"`` the agent sees the real
observations instead (ordinary acting) while the same predictions are recorded: the one-step-ahead prediction
error, a baseline for the closed-loop one.

Everything is seeded: the environment with ``seed`` (goal placement) and torch (the latent samples and the actions,
inside a forked RNG state) with ``seed`` too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from matplotlib.figure import Figure
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_cdd import keys
from torchrl_cdd.analysis.acting import goal_reset, initial_state, next_state
from torchrl_cdd.analysis.figures import imagined_vision_error, plot_mental_planning, save_planning_arrays
from torchrl_cdd.envs.cdd_env import CDDEnv
from torchrl_cdd.language import Goal
from torchrl_cdd.modules import CDDWorldModel
from torchrl_cdd.trainers.trained_agent import LoadedAgent

__all__ = ["MentalPlan", "mental_plan", "predict_next_observation"]

Feed = Literal["imagined", "real"]


@torch.no_grad()
def predict_next_observation(
    world_model: CDDWorldModel, hidden: torch.Tensor, action: torch.Tensor, command: torch.Tensor
) -> dict[str, torch.Tensor]:
    """ô_{t+1} from (h_t, enc(a_t)) as an observation the agent can take in (reference_code.rst §3.3).

    Args:
        world_model: the world model (in eval mode).
        hidden: h_t, ``[hidden]``.
        action: a_t, ``[action]``.
        command: the command tokens, int64 ``[3]`` (kept as they are).

    Returns:
        ``vision`` (4, 16, 16), ``touch`` (16,), ``proprioception`` (4,) in [0, 1]; ``feedback`` int64 (3,), the
        argmax token per position; ``command`` unchanged.
    """
    dec_in = torch.cat([hidden, world_model.action_encoder(action)], dim=-1).unsqueeze(0)
    out = {m: world_model.decoders[m](dec_in)[0] for m in (keys.VISION, keys.TOUCH, keys.PROPRIOCEPTION)}
    out[keys.FEEDBACK] = world_model.decoders[keys.FEEDBACK](dec_in)[0].argmax(dim=-1)
    out[keys.COMMAND] = command.clone()
    return out


@dataclass(frozen=True)
class MentalPlan:
    """One mental-planning rollout (paper Fig. 6). T + 1 frames for T executed steps.

    Attributes:
        goal: the commanded goal.
        epoch: the checkpoint's training epoch.
        feed: "imagined" (closed-loop imagination after frame 0) or "real" (one-step predictions, real inputs).
        shoulder_views: uint8 [T + 1, H, W, 3], the real scene over the robot's right shoulder.
        real_vision: float32 [T + 1, 4, 16, 16], the real o_t.
        imagined_vision: float32 [T + 1, 4, 16, 16], the vision the agent took in (o_0, then ô_t).
        error: float64 [T + 1], the per-frame MSE of imagined against real vision.
        actions: float32 [T, 4], the actions executed.
        real_touch, imagined_touch: [T + 1, 16]; real_proprioception, imagined_proprioception: [T + 1, 4].
        real_feedback, imagined_feedback: int64 [T + 1, 3] token ids.
        success: the real episode was won.
    """

    goal: Goal
    epoch: int
    feed: str
    shoulder_views: np.ndarray
    real_vision: np.ndarray
    imagined_vision: np.ndarray
    error: np.ndarray
    actions: np.ndarray
    real_touch: np.ndarray
    imagined_touch: np.ndarray
    real_proprioception: np.ndarray
    imagined_proprioception: np.ndarray
    real_feedback: np.ndarray
    imagined_feedback: np.ndarray
    success: bool

    @property
    def steps(self) -> int:
        return int(self.actions.shape[0])

    @property
    def title(self) -> str:
        what = "mental plan" if self.feed == "imagined" else "one-step predictions"
        outcome = "won" if self.success else "not won"
        return f'"{self.goal.text}", epoch {self.epoch}: {what}, {self.steps} steps ({outcome})'

    def save(self, path: str | Path) -> Path:
        """The ``.npz`` of :func:`~torchrl_cdd.analysis.figures.save_planning_arrays` (``planning`` and ``figures``
        commands read it): truth = real vision, imagined, real_views = shoulder views, the title."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_planning_arrays(
            path,
            truth=self.real_vision,
            imagined=self.imagined_vision,
            real_views=self.shoulder_views,
            title=self.title,
        )
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    def figure(self, *, show_depth: bool = False) -> Figure:
        """The Fig. 6 strip (:func:`~torchrl_cdd.analysis.figures.plot_mental_planning`)."""
        return plot_mental_planning(
            self.real_vision, self.imagined_vision, self.shoulder_views, title=self.title, show_depth=show_depth
        )


def _numpy(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy().copy()


@torch.no_grad()
def mental_plan(
    loaded: LoadedAgent,
    goal: Goal | str,
    *,
    seed: int = 0,
    feed: Feed = "imagined",
    deterministic: bool = False,
    max_steps: int | None = None,
    view_size: int = 128,
) -> MentalPlan:
    """Closed-loop imagination from the first real observation, the actions executed in the real environment.

    Args:
        loaded: the agent (:func:`~torchrl_cdd.trainers.trained_agent.load_agent`).
        goal: the commanded goal (a :class:`~torchrl_cdd.language.Goal` or its text, e.g.
            ``"touch the top yellow pillar"``); it must belong to the run's vocabulary.
        seed: seeds the scene (environment) and the agent's draws (torch).
        feed: "imagined" (the paper's mental planning) or "real" (the agent sees real observations; the
            predictions are one step ahead).
        deterministic: act with tanh(mean) instead of sampling.
        max_steps: step limit (default: the run's, 30); the episode also ends on a win.
        view_size: side of the rendered shoulder views.
    """
    if feed not in ("imagined", "real"):
        raise ValueError(f"feed must be 'imagined' or 'real', got {feed!r}")
    if isinstance(view_size, bool) or not isinstance(view_size, int) or view_size < 16:
        raise ValueError(f"view_size must be an int >= 16, got {view_size!r}")
    goal = Goal.parse(goal) if isinstance(goal, str) else goal
    loaded.vocabulary.split_of(goal)  # a LanguageError names a goal outside the run's vocabulary
    world_model, policy = loaded.world_model, loaded.policy
    world_model.eval()
    env = loaded.make_env(split="all", seed=seed, max_steps=max_steps)
    limit = env.max_steps
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    try:
        with torch.random.fork_rng(devices=[]), set_exploration_type(mode):
            torch.manual_seed(seed)
            record = _plan_episode(env, policy, world_model, goal, feed=feed, steps=limit, view_size=view_size)
    finally:
        env.close()
    return _as_mental_plan(record, goal=goal, epoch=loaded.epoch, feed=feed)


@dataclass
class _PlanRecord:
    """What :func:`_plan_episode` records: per frame the real observation, the agent's input and the shoulder
    view; per step the action executed; and whether the real episode was won."""

    real: list[TensorDictBase] = field(default_factory=list)
    seen: list[dict[str, torch.Tensor]] = field(default_factory=list)
    views: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    success: bool = False


def _plan_episode(
    env: CDDEnv,
    policy: nn.Module,
    world_model: CDDWorldModel,
    goal: Goal,
    *,
    feed: Feed,
    steps: int,
    view_size: int,
) -> _PlanRecord:
    """Steps 1-4 of the module docstring (paper Fig. 6) for at most ``steps`` steps: act on x_t, predict ô_{t+1}
    from (h_t, enc(a_t)) (reference_code.rst §3.3), execute a_t in the real environment, and take ô_{t+1}
    (``feed="imagined"``) or the real o_{t+1} (``"real"``) as the next input."""
    record = _PlanRecord()
    obs = goal_reset(env, goal)
    command = obs.get(keys.COMMAND)
    td = initial_state(obs, hidden_size=world_model.hidden_size, action_size=world_model.action_size)
    record.real.append(obs)
    record.seen.append({m: td.get(m) for m in keys.MODALITIES})
    record.views.append(env.render("shoulder", view_size))
    for _ in range(steps):
        td = policy(td)
        hidden, action = td.get(keys.HIDDEN), td.get(keys.ACTION)
        prediction = predict_next_observation(world_model, hidden, action, command)
        td = env.step(td)
        record.actions.append(_numpy(action))
        record.real.append(td.get("next"))
        record.views.append(env.render("shoulder", view_size))
        record.seen.append(prediction)
        if bool(td.get(("next", keys.SUCCESS)).any()):
            record.success = True
        if bool(td.get(("next", keys.DONE)).any()):
            break
        td = next_state(td) if feed == "real" else _imagined_input(td, prediction, hidden.device)
    return record


def _imagined_input(step: TensorDictBase, prediction: dict[str, torch.Tensor], device: torch.device) -> TensorDict:
    """The policy's next input when the agent takes its prediction ô_{t+1} as the observation: ô_{t+1} with the
    belief and previous action that step t carries under ``"next"`` (the paper's mental planning)."""
    return TensorDict(
        {
            **prediction,
            keys.BELIEF: step.get(("next", keys.BELIEF)).clone(),
            keys.PREV_ACTION: step.get(("next", keys.PREV_ACTION)).clone(),
            keys.IS_INIT: torch.zeros(1, dtype=torch.bool, device=device),
        },
        [],
    )


def _stack(frames: Sequence[TensorDictBase | dict[str, torch.Tensor]], key: str) -> np.ndarray:
    """One entry of every frame, stacked along a new leading axis."""
    return np.stack([_numpy(f[key] if isinstance(f, dict) else f.get(key)) for f in frames])


def _as_mental_plan(record: _PlanRecord, *, goal: Goal, epoch: int, feed: str) -> MentalPlan:
    """The :class:`MentalPlan` of a recorded rollout, with the per-frame error of the imagined vision
    (:func:`~torchrl_cdd.analysis.figures.imagined_vision_error`)."""
    real, seen = record.real, record.seen
    real_vision = _stack(real, keys.VISION).astype(np.float32)
    imagined_vision = _stack(seen, keys.VISION).astype(np.float32)
    return MentalPlan(
        goal=goal,
        epoch=epoch,
        feed=feed,
        shoulder_views=np.stack(record.views).astype(np.uint8),
        real_vision=real_vision,
        imagined_vision=imagined_vision,
        error=imagined_vision_error(imagined_vision, real_vision),
        actions=np.stack(record.actions).astype(np.float32),
        real_touch=_stack(real, keys.TOUCH),
        imagined_touch=_stack(seen, keys.TOUCH),
        real_proprioception=_stack(real, keys.PROPRIOCEPTION),
        imagined_proprioception=_stack(seen, keys.PROPRIOCEPTION),
        real_feedback=_stack(real, keys.FEEDBACK).astype(np.int64),
        imagined_feedback=_stack(seen, keys.FEEDBACK).astype(np.int64),
        success=record.success,
    )
