"""Composition data: the command latents of a trained agent over every goal, the input of the PCA (paper Figs. 5, 8).

reference_code.rst §5.2, with two of the reference's quirks fixed (quirk #5):

* **Two distinct objects.** The reference built one single-colour, single-shape processor per goal, so both
  objects in the scene were identical. Here every episode is an ordinary episode of the run's environment with
  ``split="all"``: the goal's object and a distractor that is a *different* (colour, shape) drawn from the
  objects of the goal's verb over the whole vocabulary (:func:`~torchrl_cdd.envs.task.sample_distractor`). For an
  exception goal the scene holds the real goal's object and a distractor that is neither.
* **No chained episodes.** The reference chained real episodes into 30-step buffer rows and rewrote the ``done``
  flags, so the hidden state carried across episodes. Here each episode starts from a zero belief and a zero
  previous action, as in training.

For every goal of the vocabulary (train and test), ``episodes_per_goal`` episodes (5, as the reference's
``get_compositional_data.py``) are played with the acting policy (stochastic actions unless ``deterministic``).
Then the world model runs once over each episode (its frames 0..T, i.e. T + 1 frames for T steps: 31 for a full
30-step episode, as the reference's 31 valid steps), and every frame's command latent
``("latent", "command")``, the 16-D posterior sample mu + sigma * eps, is one point, labelled with the *commanded*
goal's verb, colour and shape. Its mean ``("posterior", "command", "loc")`` is kept too (the command posterior
sees the command alone, so every point of a goal shares this mean).

Everything is seeded: the environment's generator with ``seed`` and torch's (inside a forked RNG state, so the
caller's global RNG is left as it was) with ``seed`` too.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase

from torchrl_cdd import keys
from torchrl_cdd.analysis.acting import play_episode
from torchrl_cdd.analysis.pca import CommandLatents
from torchrl_cdd.language import Goal
from torchrl_cdd.modules import CDDWorldModel
from torchrl_cdd.trainers.trained_agent import LoadedAgent

__all__ = ["CompositionData", "collect_command_latents"]


@dataclass(frozen=True)
class CompositionData:
    """The collected command latents, and where each point came from.

    Attributes:
        latents: the PCA input (points [N, 16], verb / colour / shape labels, the checkpoint's epoch).
        loc: float64 [N, 16], the command posterior's mean at each point.
        episode: int64 [N], the episode index of each point.
        step: int64 [N], the frame of each point within its episode (0..T).
        goals: int64 [E, 3], the commanded goal (verb, colour, shape) of each episode.
        objects: int64 [E, 2, 2], the (colour, shape) of the two objects in each episode's scene (goal object
            first).
        success: bool [E], whether the episode was won.
        steps: int64 [E], the episode's length in steps.
    """

    latents: CommandLatents
    loc: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    goals: np.ndarray
    objects: np.ndarray
    success: np.ndarray
    steps: np.ndarray

    def save(self, path: str | Path) -> Path:
        """Write one ``.npz`` that :meth:`CommandLatents.load` (and the ``pca`` command) reads, with the extra
        arrays ``loc``, ``episode``, ``step``, ``episode_goals``, ``episode_objects``, ``episode_success`` and
        ``episode_steps``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        lat = self.latents
        extra = {} if lat.epoch is None else {"epoch": np.asarray(lat.epoch)}
        np.savez_compressed(
            path,
            points=lat.points,
            verb=lat.verb,
            colour=lat.colour,
            shape=lat.shape,
            loc=self.loc,
            episode=self.episode,
            step=self.step,
            episode_goals=self.goals,
            episode_objects=self.objects,
            episode_success=self.success,
            episode_steps=self.steps,
            **extra,
        )
        # np.savez_compressed appends .npz to a name without it
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def _check_positive(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return value


def _goals_to_collect(loaded: LoadedAgent, goals: Sequence[Goal] | None) -> list[Goal]:
    """``goals``, or every goal of the run's vocabulary (train and test), checked against the vocabulary.

    Raises:
        ValueError: no goals.
        TypeError: a goal is not a :class:`~torchrl_cdd.language.Goal`.
        LanguageError: a goal lies outside the run's vocabulary.
    """
    goal_list = list(loaded.vocabulary.goals("all") if goals is None else goals)
    if not goal_list:
        raise ValueError("no goals to collect")
    for g in goal_list:
        if not isinstance(g, Goal):
            raise TypeError(f"goals must be Goal objects, got {type(g).__name__}")
        loaded.vocabulary.split_of(g)  # raises LanguageError for a goal outside the run's vocabulary
    return goal_list


def _episode_command_latents(world_model: CDDWorldModel, rollout: TensorDictBase) -> tuple[np.ndarray, np.ndarray]:
    """The command latent z_{t,c} and its posterior mean at every frame 0..T of one episode (reference_code.rst
    §5.2), float64 ``[T + 1, 16]`` each, from one forward pass of the world model over the episode."""
    batch = world_model(rollout.unsqueeze(0).clone())
    root = batch.get(keys.latent(keys.COMMAND))[0]  # [T, 16], frames 0..T-1
    last = batch.get(("next", *keys.latent(keys.COMMAND)))[0, -1:]  # frame T
    root_loc = batch.get(keys.posterior(keys.COMMAND, "loc"))[0]
    last_loc = batch.get(("next", *keys.posterior(keys.COMMAND, "loc")))[0, -1:]
    z = torch.cat([root, last]).cpu().double().numpy()
    mu = torch.cat([root_loc, last_loc]).cpu().double().numpy()
    return z, mu


@torch.no_grad()
def collect_command_latents(
    loaded: LoadedAgent,
    *,
    episodes_per_goal: int = 5,
    seed: int = 0,
    goals: Sequence[Goal] | None = None,
    deterministic: bool = False,
    max_steps: int | None = None,
    progress: Callable[[int, int, Goal], None] | None = None,
) -> CompositionData:
    """Play ``episodes_per_goal`` episodes per goal and collect the command latent at every frame (reference_code.rst §5.2).

    Args:
        loaded: the agent and its run's settings (:func:`~torchrl_cdd.trainers.trained_agent.load_agent`).
        episodes_per_goal: episodes per goal (5).
        seed: seeds the environment's episodes and torch's draws.
        goals: the commanded goals (default: every goal of the run's vocabulary, train and test).
        deterministic: act with tanh(mean) instead of sampling.
        max_steps: episode length limit (default: the run's, 30).
        progress: called as ``progress(done, total, goal)`` after each goal.
    """
    _check_positive("episodes_per_goal", episodes_per_goal)
    if max_steps is not None:
        _check_positive("max_steps", max_steps)
    goal_list = _goals_to_collect(loaded, goals)
    policy, world_model = loaded.policy, loaded.world_model
    world_model.eval()
    env = loaded.make_env(split="all", seed=seed, max_steps=max_steps)
    points, locs, episode_idx, step_idx, labels = [], [], [], [], []
    ep_goals, ep_objects, ep_success, ep_steps = [], [], [], []
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            for gi, goal in enumerate(goal_list):
                for _ in range(episodes_per_goal):
                    rollout = play_episode(
                        env,
                        policy,
                        goal,
                        hidden_size=world_model.hidden_size,
                        action_size=world_model.action_size,
                        deterministic=deterministic,
                    )
                    objects = env.task.objects
                    z, mu = _episode_command_latents(world_model, rollout)
                    e = len(ep_goals)
                    points.append(z)
                    locs.append(mu)
                    episode_idx.append(np.full(z.shape[0], e, dtype=np.int64))
                    step_idx.append(np.arange(z.shape[0], dtype=np.int64))
                    labels.append(np.tile([goal.verb, goal.colour, goal.shape], (z.shape[0], 1)))
                    ep_goals.append((goal.verb, goal.colour, goal.shape))
                    ep_objects.append(objects)
                    ep_success.append(bool(rollout.get(("next", keys.SUCCESS)).any()))
                    ep_steps.append(int(rollout.batch_size[-1]))
                if progress is not None:
                    progress(gi + 1, len(goal_list), goal)
    finally:
        env.close()
    lab = np.concatenate(labels).astype(np.int64)
    latents = CommandLatents(np.concatenate(points), lab[:, 0], lab[:, 1], lab[:, 2], epoch=loaded.epoch)
    return CompositionData(
        latents=latents,
        loc=np.concatenate(locs),
        episode=np.concatenate(episode_idx),
        step=np.concatenate(step_idx),
        goals=np.asarray(ep_goals, dtype=np.int64),
        objects=np.asarray(ep_objects, dtype=np.int64),
        success=np.asarray(ep_success, dtype=bool),
        steps=np.asarray(ep_steps, dtype=np.int64),
    )
