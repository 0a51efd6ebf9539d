"""The run's metrics log: the update's losses and curiosity, the success rates and the timings, every
``logger.scalar_every`` epochs, to TensorBoard and ``scalars.csv`` (the log step of
:mod:`~torchrl_cdd.trainers.epoch`).

Tags: ``loss/<term>``, ``curiosity/<modality>``, ``train/*``, ``time/*`` (docs/training.rst, "Dashboards").
"""

from __future__ import annotations

import time
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl import timeit
from torchrl.record.loggers import Logger

from torchrl_cdd.trainers.clocks import EpochCounter
from torchrl_cdd.trainers.results import ResultsWriter
from torchrl_cdd.trainers.statistics import EpisodeStatistics

__all__ = ["LossLogger", "TIMED_SECTIONS"]


#: The sections of an epoch that the dashboards time (``time/<section>_s``, seconds per epoch): each a TorchRL
#: ``timeit`` name, timed by :class:`~torchrl_cdd.trainers.epoch.TrainingEpoch` (the stepper times ``update``).
TIMED_SECTIONS: tuple[str, ...] = ("collect", "replay", "update", "evaluation", "logging", "checkpoint")


def _section_totals() -> dict[str, float]:
    totals = timeit.todict(percall=False)
    return {section: totals.get(section, 0.0) for section in TIMED_SECTIONS}


class LossLogger:
    """Collects the stepper's metrics (:meth:`add`); :meth:`flush` writes their means, the rolling success rates and
    the timings to TensorBoard and ``scalars.csv`` (the epoch's log clock says when). Every ``time/*`` value is a
    mean over the epochs since the previous flush (or the launch's start): ``time/epoch_s`` their wall time, each
    ``time/<section>_s`` the section's, so the sections add up to about the epoch."""

    def __init__(
        self,
        results: ResultsWriter,
        statistics: EpisodeStatistics,
        logger: Logger | None,
    ) -> None:
        self.results = results
        self.statistics = statistics
        self.logger = logger
        self._sums: dict[str, float | torch.Tensor] = {}
        self._count = 0
        # timeit's totals (process-wide) when the current window of epochs began, and that epoch
        self._section_start = _section_totals()
        self._window_start = 0
        self._window_clock = time.monotonic()

    def reset_timing_window(self, epoch: int) -> None:
        """Start the window of the ``time/*`` averages at ``epoch`` (the run's start or resume)."""
        self._section_start = _section_totals()
        self._window_start = epoch
        self._window_clock = time.monotonic()

    @staticmethod
    def tag(name: str) -> str:
        if name.startswith("curiosity_"):
            return "curiosity/" + name.removeprefix("curiosity_")
        if name.startswith("loss_"):
            return "loss/" + name.removeprefix("loss_")
        return "train/" + name

    def add(self, average_losses: TensorDictBase | None) -> None:
        """One update's metrics (the Trainer's average over the epoch's optimisation steps; None: no update)."""
        if average_losses is None:
            return
        # kept as float64 tensors, on the update's device, until the flush reads them: the same sums as Python
        # floats (float32 to float64 is exact, and each sum a float64 addition), and no read back per update
        for k, v in average_losses.items():
            self._sums[k] = self._sums.get(k, 0.0) + v.detach().to(torch.float64)
        self._count += 1

    def flush(self, counter: EpochCounter) -> None:
        """Write the averages since the last flush, the rolling success rates and the timings, at
        ``counter.epoch`` (its recent epochs' times and steps give ``time/epoch_s`` and ``time/steps_per_s``)."""
        epoch = counter.epoch
        values = {self.tag(k): float(v) / self._count for k, v in self._sums.items()} if self._count else {}
        values.update(self.statistics.summary())
        if self.statistics.sweep_unlogged:  # once per sweep, at the flush after it
            values.update(self.statistics.last_sweep)
            self.statistics.sweep_unlogged = False
        epochs = epoch - self._window_start
        if epochs > 0:  # every time/* over the same window: the epochs since the last flush (they add up)
            clock, now = time.monotonic(), _section_totals()
            elapsed = clock - self._window_clock
            values["time/epoch_s"] = elapsed / epochs
            steps = counter.epoch_steps[-epochs:]
            if steps and elapsed > 0:
                values["time/steps_per_s"] = sum(steps) / elapsed * (epochs / len(steps))
            for section, total in now.items():
                values[f"time/{section}_s"] = (total - self._section_start[section]) / epochs
            self._section_start, self._window_start, self._window_clock = now, epoch, clock
        self.results.scalars(epoch, values)
        if self.logger is not None:
            for tag, v in values.items():
                self.logger.log_scalar(tag, v, step=epoch)
        self._sums, self._count = {}, 0

    def state_dict(self) -> dict[str, Any]:
        return {"sums": {k: float(v) for k, v in self._sums.items()}, "count": self._count}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._sums, self._count = dict(state_dict["sums"]), int(state_dict["count"])
