"""The run's record of its episodes: ``episodes.csv`` and the rolling success rates (the record step of
:mod:`~torchrl_cdd.trainers.epoch`).

Rates: ``train/success``, ``train/learned/<verb>`` and ``train/exception`` from training, ``eval/unlearned[/<verb>]``
from the generalisation test, ``eval/sweep_<mode>/<split>[/<verb>]`` from sweeps; docs/training.rst ("Dashboards")
lists every tag.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from tensordict import TensorDictBase

from torchrl_cdd import keys
from torchrl_cdd.language import VERBS, ExceptionMap, Goal, Vocabulary
from torchrl_cdd.trainers.results import EpisodeRecord, ResultsWriter, RollingSuccess

__all__ = ["EpisodeStatistics", "episode_records", "verb_tag"]


def verb_tag(verb: int) -> str:
    """A TensorBoard-friendly verb name: ``"touch the top"`` -> ``"touch_the_top"``."""
    return VERBS[verb].replace(" ", "_")


def episode_records(
    batch: TensorDictBase, *, epoch: int, vocabulary: Vocabulary, exceptions: ExceptionMap, phase: str = "train"
) -> list[EpisodeRecord]:
    """One :class:`EpisodeRecord` per row of a padded ``[N, T]`` batch of whole episodes."""
    mask = batch.get(keys.MASK)
    nxt = batch.get("next")
    success = (nxt.get(keys.SUCCESS).squeeze(-1) & mask).any(-1)
    reward = (nxt.get(keys.REWARD).squeeze(-1) * mask).sum(-1)
    steps = mask.sum(-1)
    command = batch.get(keys.COMMAND)[:, 0]
    out = []
    for i in range(batch.batch_size[0]):
        goal = Goal.from_tokens(command[i].tolist())
        out.append(
            EpisodeRecord(
                epoch=epoch,
                phase=phase,
                verb=goal.verb,
                colour=goal.colour,
                shape=goal.shape,
                split=vocabulary.split_of(goal),
                is_exception=int(exceptions.is_exception(goal)),
                success=int(success[i]),
                reward=float(reward[i]),
                steps=int(steps[i]),
            )
        )
    return out


class _Rates:
    """Rolling success rates keyed by a tag."""

    def __init__(self, window: int) -> None:
        self.window = window
        self.rates: dict[str, RollingSuccess] = {}

    def add(self, tag: str, success: int) -> None:
        self.rates.setdefault(tag, RollingSuccess(self.window)).add(success)

    def values(self) -> dict[str, float]:
        return {tag: r.rate for tag, r in self.rates.items()}

    def state_dict(self) -> dict:
        return {"window": self.window, "rates": {k: r.state_dict() for k, r in self.rates.items()}}

    def load_state_dict(self, state: Mapping) -> None:
        self.window = state["window"]
        self.rates = {}
        for k, s in state["rates"].items():
            self.rates[k] = RollingSuccess(s["window"])
            self.rates[k].load_state_dict(s)


class EpisodeStatistics:
    """Records every episode (training and evaluation) to ``episodes.csv`` and keeps rolling success rates.

    Rates: ``train/success`` (all training episodes), ``train/learned/<verb>`` (learned goals; exception goals go to
    ``train/exception`` instead, as the reference's ``wins_exception``), ``eval/unlearned/<verb>`` and
    ``eval/unlearned`` from the periodic generalisation test, and sweep rates ``eval/sweep_<mode>/<split>[/<verb>]``.
    """

    def __init__(
        self,
        results: ResultsWriter,
        *,
        vocabulary: Vocabulary,
        exceptions: ExceptionMap,
        window: int = 500,
    ) -> None:
        self.results = results
        self.vocabulary = vocabulary
        self.exceptions = exceptions
        self.rates = _Rates(window)
        self.last_sweep: dict[str, float] = {}
        #: whether the last sweep's rates are still to be logged (each sweep is logged once)
        self.sweep_unlogged = False

    def add(self, records: list[EpisodeRecord]) -> None:
        self.results.episodes(records)
        sweep_counts: dict[str, list[int]] = {}
        for r in records:
            verb = verb_tag(r.verb)
            if r.phase == "train":
                self.rates.add("train/success", r.success)
                if r.is_exception:
                    self.rates.add("train/exception", r.success)
                else:
                    self.rates.add(f"train/learned/{verb}", r.success)
            elif r.phase == "test":
                self.rates.add("eval/unlearned", r.success)
                self.rates.add(f"eval/unlearned/{verb}", r.success)
            else:
                mode = r.phase.removeprefix("sweep_")
                which = "learned" if r.split == "train" else "unlearned"
                for tag in (f"eval/sweep_{mode}/{which}", f"eval/sweep_{mode}/{which}/{verb}"):
                    sweep_counts.setdefault(tag, []).append(r.success)
        if sweep_counts:
            self.last_sweep = {tag: float(np.mean(v)) for tag, v in sweep_counts.items()}
            self.sweep_unlogged = True

    def record_training(self, batch: TensorDictBase, epoch: int) -> int:
        """The training episodes just collected, which belong to ``epoch`` (the coming one); returns their
        environment steps."""
        records = episode_records(batch, epoch=epoch, vocabulary=self.vocabulary, exceptions=self.exceptions)
        self.add(records)
        return sum(r.steps for r in records)

    def summary(self) -> dict[str, float]:
        out = {k: v for k, v in self.rates.values().items() if not math.isnan(v)}
        learned = [v for k, v in out.items() if k.startswith("train/learned/")]
        if learned:
            out["train/learned"] = float(np.mean(learned))
        return out

    def state_dict(self) -> dict[str, Any]:
        return {
            "rates": self.rates.state_dict(),
            "last_sweep": dict(self.last_sweep),
            "sweep_unlogged": self.sweep_unlogged,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.rates.load_state_dict(state_dict["rates"])
        self.last_sweep = dict(state_dict["last_sweep"])
        self.sweep_unlogged = bool(state_dict.get("sweep_unlogged", False))
