"""Evaluation episodes: the reference's periodic generalisation test and full goal sweeps.

* :func:`~torchrl_cdd.playback.episode.run_episode` (imported here) plays one episode of the acting policy on a
  given (or sampled) commanded goal, with stochastic or deterministic (tanh of the mean) actions, without learning
  or storing anything.
* :class:`Evaluator` owns an evaluation environment (one per split) wrapped with the policy's primers and runs the
  reference's "one stochastic episode on an unlearned goal every 50 epochs" (reference_code.rst §4.8) and sweeps over
  every learned and unlearned goal with both action modes.
* :class:`PeriodicEvaluation` is a training run's evaluate step: those two, and the dashboard's behaviour film, on
  their clocks, rolled back when a stop interrupts a sweep.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.modules.utils import get_env_transforms_from_module

from torchrl_cdd.language import Goal, Vocabulary
from torchrl_cdd.playback.episode import EpisodeOutcome, run_episode
from torchrl_cdd.trainers.checkpoint import capture_rng_state, restore_rng_state
from torchrl_cdd.trainers.clocks import EpochClocks
from torchrl_cdd.trainers.progress import StopRequest
from torchrl_cdd.trainers.results import EpisodeRecord
from torchrl_cdd.trainers.statistics import EpisodeStatistics

__all__ = [
    "Evaluator",
    "EvaluationInterrupted",
    "PeriodicEvaluation",
    "split_env_seed",
    "sweep_seed",
]


def split_env_seed(seed: int, split: str) -> int:
    """The seed an evaluation environment of ``split`` is built with, in a run of ``seed``: ``seed + 1000`` for
    the learned goals, ``seed + 2000`` for the unlearned (apart from the training environment's ``seed``)."""
    return seed + (1000 if split == "train" else 2000)


def sweep_seed(seed: int, epoch: int) -> int:
    """The seed of the sweep at ``epoch`` of a run of ``seed`` (NumPy's ``SeedSequence`` of the pair: unrelated
    to the training's streams and to every other epoch's)."""
    return int(np.random.SeedSequence([seed, epoch]).generate_state(1, dtype=np.uint32)[0])


class EvaluationInterrupted(RuntimeError):
    """An evaluation stopped part-way because the run was asked to stop (see :class:`Evaluator.sweep`)."""


class Evaluator:
    """Evaluation environments with the policy's primers, and the two evaluation schedules.

    Args:
        make_env: ``make_env(split)`` returns a fresh :class:`~torchrl_cdd.envs.CDDEnv` for ``"train"`` or
            ``"test"`` goals (same vocabulary and exceptions as training, its own seed).
        policy: the acting policy (its primers are added to each environment).
        vocabulary: the run's vocabulary, for splits.
        is_exception: tells whether a commanded goal is an exception goal (Experiment 3).
        max_steps: episode length limit.
        seed: the run's seed, from which each sweep seeds itself (:meth:`sweep`).
    """

    def __init__(
        self,
        make_env: Callable[[str], EnvBase],
        policy: TensorDictModuleBase,
        *,
        vocabulary: Vocabulary,
        is_exception: Callable[[Goal], bool] = lambda g: False,
        max_steps: int = 30,
        seed: int = 0,
    ) -> None:
        self.policy = policy
        self.seed = seed
        self.vocabulary = vocabulary
        self.is_exception = is_exception
        self.max_steps = max_steps
        self.envs = {
            split: TransformedEnv(make_env(split), get_env_transforms_from_module(policy))
            for split in ("train", "test")
        }

    def generalisation_test(self, epoch: int) -> EpisodeRecord:
        """One stochastic episode on a sampled unlearned (test-split) goal, as the reference runs every 50 epochs."""
        return self._record(run_episode(self.envs["test"], self.policy, max_steps=self.max_steps), epoch, "test")

    def _record(self, outcome: EpisodeOutcome, epoch: int, phase: str) -> EpisodeRecord:
        """The ``episodes.csv`` row of an evaluation episode."""
        goal = outcome.goal
        return EpisodeRecord(
            epoch=epoch,
            phase=phase,
            verb=goal.verb,
            colour=goal.colour,
            shape=goal.shape,
            split=self.vocabulary.split_of(goal),
            is_exception=int(self.is_exception(goal)),
            success=int(outcome.success),
            reward=outcome.reward,
            steps=outcome.steps,
        )

    def sweep(
        self,
        epoch: int,
        *,
        modes: Iterable[bool] = (True, False),
        splits: Iterable[str] = ("train", "test"),
        max_goals: int | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> list[EpisodeRecord]:
        """Every goal of each split once per action mode (deterministic, then stochastic), isolated from training.

        A sweep is a function of the policy's parameters, the run's ``seed`` and ``epoch`` alone: it seeds torch
        and each split's environment from ``(seed, epoch)`` (:func:`sweep_seed`), and restores every global random
        state and the environments' generators after it, so it draws no random number that training or the
        generalisation test uses (a run's other rows are the same with or without its sweeps), and two runs of
        one seed (two presets) sweep the same arenas at the same epoch.

        ``max_goals`` keeps only the first goals of each split (for smoke runs). ``should_stop`` is asked before
        every episode; when it answers true the sweep stops with :class:`EvaluationInterrupted` (a full sweep
        takes about a minute, longer than a preemption notice may allow)."""
        rng, generators = capture_rng_state(), copy.deepcopy(self.state_dict())
        try:
            return self._sweep(epoch, tuple(modes), tuple(splits), max_goals, should_stop)
        finally:
            restore_rng_state(rng)
            self.load_state_dict(generators)

    def seed_sweep(self, epoch: int) -> None:
        """Seed torch and each split's environment as the sweep at ``epoch`` does before its first episode
        (:func:`sweep_seed`); what follows, played goal by goal in the sweep's order, is that sweep."""
        base = sweep_seed(self.seed, epoch)
        torch.manual_seed(base)
        for k, split in enumerate(("train", "test")):
            self.envs[split].set_seed(base + 1 + k)

    def _sweep(
        self,
        epoch: int,
        modes: tuple[bool, ...],
        splits: tuple[str, ...],
        max_goals: int | None,
        should_stop: Callable[[], bool] | None,
    ) -> list[EpisodeRecord]:
        self.seed_sweep(epoch)
        records = []
        for deterministic in modes:
            phase = "sweep_deterministic" if deterministic else "sweep_stochastic"
            for split in splits:
                for goal in self.vocabulary.goals(split)[:max_goals]:
                    if should_stop is not None and should_stop():
                        raise EvaluationInterrupted(f"the sweep of epoch {epoch} was interrupted")
                    out = run_episode(
                        self.envs[split], self.policy, goal=goal, deterministic=deterministic, max_steps=self.max_steps
                    )
                    records.append(self._record(out, epoch, phase))
        return records

    def state_dict(self) -> dict:
        return {
            split: env.base_env.rng_state() for split, env in self.envs.items() if hasattr(env.base_env, "rng_state")
        }

    def load_state_dict(self, state: dict) -> None:
        for split, s in state.items():
            self.envs[split].base_env.set_rng_state(s)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


class PeriodicEvaluation:
    """The evaluate step of :mod:`~torchrl_cdd.trainers.epoch`, on four clocks: the reference's generalisation
    test (``test``: one stochastic episode on an unlearned goal, epoch 0 included), full sweeps of every goal in
    both action modes (``sweep``), the unlearned curve (``unlearned``: a deterministic sweep of every unlearned
    goal, also at the last epoch of a run at least one period long; where a full sweep is due it covers it), and
    the dashboard's behaviour film (``strip``). The sweeps draw no random number that training uses
    (:meth:`Evaluator.sweep`).

    A stop request (``stop``, the progress step's :class:`~torchrl_cdd.trainers.progress.StopRequest`) during a
    sweep ends it at once: the evaluation's effects (its episodes' rows, the rolling rates, every random state it
    drew from) are rolled back to where the epoch's evaluation began and :attr:`pending` records the epoch, so that
    the epoch skips its log and writes its checkpoint at once. The resumed run evaluates that epoch first, so its
    results equal an uninterrupted run's. ``epochs``: the run's length (the unlearned curve's last sweep).
    """

    def __init__(
        self,
        evaluator: Evaluator,
        statistics: EpisodeStatistics,
        *,
        clocks: EpochClocks,
        epochs: int,
        stop: StopRequest,
        sweep_max_goals: int | None = None,
        strip_writer: Callable[[int], None] | None = None,
    ) -> None:
        self.epochs = epochs
        self.stop = stop
        #: the epoch whose evaluation a stop interrupted (rolled back; evaluated first on resume), or None
        self.pending: int | None = None
        self.evaluator = evaluator
        self.statistics = statistics
        self.test = clocks.test
        self.sweep = clocks.sweep
        self.strip = clocks.strip
        self.unlearned = clocks.unlearned
        self.sweep_max_goals = sweep_max_goals
        self.strip_writer = strip_writer

    def _snapshot(self) -> dict[str, Any]:
        return {
            "rng": capture_rng_state(),
            "evaluator": copy.deepcopy(self.evaluator.state_dict()),
            "statistics": copy.deepcopy(self.statistics.state_dict()),
            "results": self.statistics.results.sizes(),
        }

    def _roll_back(self, snapshot: Mapping[str, Any]) -> None:
        restore_rng_state(snapshot["rng"])
        self.evaluator.load_state_dict(snapshot["evaluator"])
        self.statistics.load_state_dict(snapshot["statistics"])
        self.statistics.results.truncate_to(snapshot["results"])

    def due_sweep(self, epoch: int) -> dict[str, tuple] | None:
        """The sweep that runs after ``epoch`` (its ``modes`` and ``splits``), or None."""
        if self.sweep.due(epoch):
            return {"modes": (True, False), "splits": ("train", "test")}
        every, epochs = self.unlearned.every, self.epochs
        if self.unlearned.due(epoch) or (every and epoch >= epochs >= every):
            return {"modes": (True,), "splits": ("test",)}
        return None

    def run(self, epoch: int) -> None:
        sweep = self.due_sweep(epoch)
        snapshot = self._snapshot() if sweep is not None else None
        try:
            if self.test.due(epoch):
                self.statistics.add([self.evaluator.generalisation_test(epoch)])
            if sweep is not None:
                records = self.evaluator.sweep(
                    epoch, **sweep, max_goals=self.sweep_max_goals, should_stop=lambda: self.stop.requested
                )
                self.statistics.add(records)
        except EvaluationInterrupted:
            self._roll_back(snapshot)
            self.pending = epoch
            raise
        self.pending = None
        if self.strip_writer is not None and self.strip.due(epoch):
            self._film(epoch)

    def _film(self, epoch: int) -> None:
        """The dashboard's behaviour film, isolated as a sweep is: every global random state and the evaluation
        environments' generators are restored after it, so the film draws no number that training or the
        generalisation test uses."""
        rng, generators = capture_rng_state(), copy.deepcopy(self.evaluator.state_dict())
        try:
            self.strip_writer(epoch)
        finally:
            restore_rng_state(rng)
            self.evaluator.load_state_dict(generators)

    def state_dict(self) -> dict[str, Any]:
        return {"evaluator": self.evaluator.state_dict(), "pending": self.pending}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.evaluator.load_state_dict(state_dict["evaluator"])
        self.pending = state_dict.get("pending")
