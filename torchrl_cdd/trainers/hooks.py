"""Trainer hooks of the developmental learning loop: episode statistics, evaluation, logging, checkpoints, progress.

Each hook is a :class:`~torchrl.trainers.TrainerHookBase` registered at its stage of the TorchRL
:class:`~torchrl.trainers.Trainer` loop. They share one :class:`RunState` (the epoch counter and the stop flag),
since TorchRL's trainer counts frames while the paper's schedule counts epochs (one epoch = one collected batch of
episodes + its updates).

TensorBoard tags follow the project's taxonomy: ``train/*``, ``eval/unlearned[/<verb>]``,
``eval/sweep_<mode>/<split>[/<verb>]``, ``curiosity/<modality>``, ``loss/<term>``, ``time/*``, ``behaviour/strip``;
docs/training.rst ("Dashboards") lists every tag.
"""

from __future__ import annotations

import copy
import math
import signal
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tensordict import TensorDictBase
from torchrl import timeit
from torchrl.trainers import Trainer, TrainerHookBase

from torchrl_cdd import keys
from torchrl_cdd.language import VERBS, ExceptionMap, Goal, Vocabulary
from torchrl_cdd.trainers.checkpoint import Checkpointer, capture_rng_state, restore_rng_state
from torchrl_cdd.trainers.evaluation import EvaluationInterrupted, Evaluator
from torchrl_cdd.trainers.results import EpisodeRecord, ResultsWriter, RollingSuccess

__all__ = [
    "RunState",
    "EpisodeStatistics",
    "EvaluationHook",
    "LossLogger",
    "CollectionTimer",
    "TIMED_SECTIONS",
    "CheckpointHook",
    "ProgressHook",
    "episode_records",
    "verb_tag",
]


def verb_tag(verb: int) -> str:
    """A TensorBoard-friendly verb name: ``"touch the top"`` -> ``"touch_the_top"``."""
    return VERBS[verb].replace(" ", "_")


#: how many recent epochs' timings and step counts :class:`RunState` keeps
TIMING_HISTORY = 1000


@dataclass
class RunState:
    """Shared by the hooks: the completed epochs, the target, and a stop request (a signal)."""

    epochs: int
    epoch: int = 0
    stop_requested: bool = False
    #: the signal that asked for the stop (``signal.SIGINT``, ``SIGTERM`` or ``SIGHUP``), or None
    stop_signal: int | None = None
    started: float = field(default_factory=time.monotonic)
    epoch_times: list[float] = field(default_factory=list)
    #: environment steps of each epoch's training episodes (the last ``TIMING_HISTORY`` epochs)
    epoch_steps: list[int] = field(default_factory=list)
    #: the epoch whose evaluation a stop interrupted (rolled back; evaluated first on resume), or None
    evaluation_pending: int | None = None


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


class EpisodeStatistics(TrainerHookBase):
    """Records every episode (training and evaluation) to ``episodes.csv`` and keeps rolling success rates.

    Rates: ``train/success`` (all training episodes), ``train/learned/<verb>`` (learned goals; exception goals go to
    ``train/exception`` instead, as the reference's ``wins_exception``), ``eval/unlearned/<verb>`` and
    ``eval/unlearned`` from the periodic generalisation test, and sweep rates ``eval/sweep_<mode>/<split>[/<verb>]``.
    """

    def __init__(
        self,
        state: RunState,
        results: ResultsWriter,
        *,
        vocabulary: Vocabulary,
        exceptions: ExceptionMap,
        window: int = 500,
    ) -> None:
        self.state = state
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

    def __call__(self, batch: TensorDictBase) -> None:
        # pre_steps_log: the batch of training episodes just collected; it belongs to the coming epoch
        records = episode_records(
            batch, epoch=self.state.epoch + 1, vocabulary=self.vocabulary, exceptions=self.exceptions
        )
        self.add(records)
        self.state.epoch_steps.append(sum(r.steps for r in records))
        del self.state.epoch_steps[:-TIMING_HISTORY]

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

    def register(self, trainer: Trainer, name: str = "episode_statistics") -> None:
        trainer.register_op("pre_steps_log", self)
        trainer.register_module(name, self)


#: The sections of an epoch that the dashboards time (``time/<section>_s``, seconds per epoch), each the sum of these
#: TorchRL ``timeit`` names: the Trainer times every hook it runs as ``hook/<name>``, :class:`CollectionTimer`
#: times the collection and the stepper its update.
TIMED_SECTIONS: dict[str, tuple[str, ...]] = {
    "collect": ("collect",),
    "replay": ("hook/batch_process", "hook/extend", "hook/sample"),
    "update": ("update",),
    "evaluation": ("hook/evaluation",),
    "logging": ("hook/EpisodeStatistics", "hook/LossLogger", "hook/after_epoch"),
    "checkpoint": ("hook/checkpoint",),
}


class CollectionTimer(TrainerHookBase):
    """Times each epoch's collection as TorchRL's ``timeit("collect")``: from the end of the previous epoch (or the
    Trainer's setup) to the batch's arrival at the first ``batch_process`` op. The Trainer iterates the collector
    itself, so no hook of its own sees the collection; :meth:`register` must come before every other
    ``batch_process`` op."""

    def __init__(self) -> None:
        self._timer: timeit | None = None

    def start(self, *_: Any) -> None:
        self._timer = timeit("collect").start()

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        if self._timer is not None:
            self._timer.__exit__(None, None, None)  # records the elapsed time under "collect"
            self._timer = None
        return batch

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None

    def register(self, trainer: Trainer, name: str = "collection_timer") -> None:
        trainer.register_op("setup", self.start)
        trainer.register_op("batch_process", self)
        trainer.register_op("post_steps_log", self.start)
        trainer.register_module(name, self)


def _section_totals() -> dict[str, float]:
    totals = timeit.todict(percall=False)
    return {section: sum(totals.get(name, 0.0) for name in names) for section, names in TIMED_SECTIONS.items()}


class LossLogger(TrainerHookBase):
    """Collects the stepper's metrics; every ``every`` epochs writes their means to TensorBoard and scalars.csv."""

    def __init__(
        self,
        state: RunState,
        results: ResultsWriter,
        statistics: EpisodeStatistics,
        logger: Any | None,
        *,
        every: int = 10,
    ) -> None:
        self.state = state
        self.results = results
        self.statistics = statistics
        self.logger = logger
        self.every = every
        self._sums: dict[str, float] = {}
        self._count = 0
        # timeit's totals (process-wide) when the current window of epochs began, and that epoch
        self._section_start = _section_totals()
        self._window_start = state.epoch

    def reset_timing_window(self) -> None:
        """Start the window of the ``time/<section>_s`` averages at the current epoch (the run's start or resume)."""
        self._section_start = _section_totals()
        self._window_start = self.state.epoch

    @staticmethod
    def tag(name: str) -> str:
        if name.startswith("curiosity_"):
            return "curiosity/" + name.removeprefix("curiosity_")
        if name.startswith("loss_"):
            return "loss/" + name.removeprefix("loss_")
        return "train/" + name

    def __call__(self, optim_steps: int, average_losses: TensorDictBase | None) -> None:
        if average_losses is None:
            return
        for k, v in average_losses.items():
            self._sums[k] = self._sums.get(k, 0.0) + float(v)
        self._count += 1

    def flush(self) -> None:
        """Write the averages since the last flush, the rolling success rates and the timings."""
        epoch = self.state.epoch
        values = {self.tag(k): v / self._count for k, v in self._sums.items()} if self._count else {}
        values.update(self.statistics.summary())
        if self.statistics.sweep_unlogged:  # once per sweep, at the flush after it
            values.update(self.statistics.last_sweep)
            self.statistics.sweep_unlogged = False
        times = self.state.epoch_times[-self.every :]
        if times:
            values["time/epoch_s"] = float(np.mean(times))
            steps = self.state.epoch_steps[-len(times) :]
            values["time/steps_per_s"] = float(sum(steps) / sum(times))
        epochs = epoch - self._window_start
        if epochs > 0:
            now = _section_totals()
            for section, total in now.items():
                values[f"time/{section}_s"] = (total - self._section_start[section]) / epochs
            self._section_start, self._window_start = now, epoch
        self.results.scalars(epoch, values)
        if self.logger is not None:
            for tag, v in values.items():
                self.logger.log_scalar(tag, v, step=epoch)
        self._sums, self._count = {}, 0

    def after_epoch(self) -> None:
        """Flush every ``every`` epochs and at the last (not while the epoch's evaluation is pending: the resumed
        run flushes it after evaluating)."""
        if self.state.evaluation_pending is not None:
            return
        if self.state.epoch % self.every == 0 or self.state.epoch == self.state.epochs:
            self.flush()

    def state_dict(self) -> dict[str, Any]:
        return {"sums": dict(self._sums), "count": self._count}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._sums, self._count = dict(state_dict["sums"]), int(state_dict["count"])

    def register(self, trainer: Trainer, name: str = "loss_logger") -> None:
        trainer.register_op("setup", self.reset_timing_window)
        trainer.register_op("post_optim_complete_log", self)
        trainer.register_module(name, self)


class EvaluationHook(TrainerHookBase):
    """The reference's generalisation test every ``test_every`` epochs, full sweeps every ``sweep_every`` epochs,
    and a behaviour image strip every ``strip_every`` epochs.

    A stop request (:attr:`RunState.stop_requested`) during a sweep ends it at once: the evaluation's effects (its
    episodes' rows, the rolling rates, every random state it drew from) are rolled back to where the epoch's
    evaluation began and :attr:`RunState.evaluation_pending` records the epoch, so that :class:`LossLogger` skips
    it and :class:`CheckpointHook` writes the checkpoint at once. The resumed run evaluates that epoch first, so its
    results equal an uninterrupted run's. Registered on the Trainer's ``post_steps`` stage.
    """

    def __init__(
        self,
        state: RunState,
        evaluator: Evaluator,
        statistics: EpisodeStatistics,
        *,
        test_every: int = 50,
        sweep_every: int = 5000,
        sweep_max_goals: int | None = None,
        strip_every: int = 0,
        strip_writer: Callable[[int], None] | None = None,
    ) -> None:
        self.state = state
        self.evaluator = evaluator
        self.statistics = statistics
        self.test_every = test_every
        self.sweep_every = sweep_every
        self.sweep_max_goals = sweep_max_goals
        self.strip_every = strip_every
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

    def __call__(self) -> None:
        """Evaluate the epoch just trained (:attr:`RunState.epoch`)."""
        epoch = self.state.epoch
        try:
            self.run(epoch)
        except EvaluationInterrupted:
            print(f"the evaluation of epoch {epoch} was interrupted: it runs first on resume", flush=True)

    def run(self, epoch: int) -> None:
        # strictly periodic (no extra sweep at the last epoch): a run that stops and resumes stays on the straight
        # run's random stream
        sweep_due = bool(self.sweep_every and epoch > 0 and epoch % self.sweep_every == 0)
        snapshot = self._snapshot() if sweep_due else None
        try:
            if self.test_every and epoch % self.test_every == 0:
                self.statistics.add([self.evaluator.generalisation_test(epoch)])
            if sweep_due:
                records = self.evaluator.sweep(
                    epoch, max_goals=self.sweep_max_goals, should_stop=lambda: self.state.stop_requested
                )
                self.statistics.add(records)
        except EvaluationInterrupted:
            self._roll_back(snapshot)
            self.state.evaluation_pending = epoch
            raise
        self.state.evaluation_pending = None
        if self.strip_writer is not None and self.strip_every and epoch > 0 and epoch % self.strip_every == 0:
            self.strip_writer(epoch)

    def state_dict(self) -> dict[str, Any]:
        return {"evaluator": self.evaluator.state_dict(), "pending": self.state.evaluation_pending}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.evaluator.load_state_dict(state_dict["evaluator"])
        self.state.evaluation_pending = state_dict.get("pending")

    def register(self, trainer: Trainer, name: str = "evaluation") -> None:
        trainer.register_module(name, self)


class CheckpointHook(TrainerHookBase):
    """Writes the run's checkpoint after an epoch when the :class:`~torchrl_cdd.trainers.checkpoint.Checkpointer`
    says one is due (periodic, on a stop request, at the end). ``gather`` returns the full state to save."""

    def __init__(self, state: RunState, checkpointer: Checkpointer, gather: Callable[[], dict[str, Any]]) -> None:
        self.state = state
        self.checkpointer = checkpointer
        self.gather = gather

    def save(self) -> Path:
        return self.checkpointer.save(self.state.epoch, self.gather())

    def __call__(self) -> None:
        if self.checkpointer.due(self.state.epoch, epochs=self.state.epochs, stopping=self.state.stop_requested):
            self.save()

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None

    def register(self, trainer: Trainer, name: str = "checkpoint") -> None:
        trainer.register_module(name, self)


#: The signals that ask a run for a checkpoint and a clean stop after the current epoch: Ctrl-C, ``kill`` and
#: SLURM's preemption notice (``--signal=TERM@<seconds>``), and a closed terminal.
STOP_SIGNALS: tuple[int, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


#: seconds between two progress lines where stderr is not a terminal
PROGRESS_LINE_SECONDS = 30.0


class ProgressHook(TrainerHookBase):
    """The epoch schedule on the Trainer's ``post_steps`` stage: count the epoch, run the epoch-end hooks in order
    (``epoch_end``: evaluation, logging, checkpoint), then update the progress bar (ETA, success rates) and ask the
    Trainer to stop after the last epoch or on a stop signal (:data:`STOP_SIGNALS`: the first asks for a
    checkpoint after the current epoch and a clean stop; a second Ctrl-C interrupts at once).

    TorchRL's Trainer counts frames, not epochs; :meth:`torchrl.trainers.Trainer.request_stop` is its public way
    to end the loop early, which this hook uses.
    """

    def __init__(
        self,
        state: RunState,
        trainer: Trainer,
        statistics: EpisodeStatistics,
        *,
        epoch_end: Sequence[Callable[[], None]] = (),
        progress_bar: bool = True,
    ) -> None:
        self.state = state
        self.trainer = trainer
        self.statistics = statistics
        self.epoch_end = tuple(epoch_end)
        self.progress_bar = progress_bar
        self._bar = None
        self._last = self._last_line = time.monotonic()
        self._line_epoch = state.epoch
        self._previous_handlers: dict[int, Any] = {}

    def _on_signal(self, signum: int, frame: Any) -> None:
        if self.state.stop_requested:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            return  # a repeated SIGTERM/SIGHUP: the checkpoint is already on its way
        self.state.stop_requested = True
        self.state.stop_signal = signum
        name = signal.Signals(signum).name
        again = " (Ctrl-C again to abort at once)" if signum == signal.SIGINT else ""
        print(f"\n{name}: saving a checkpoint after this epoch and stopping{again}", flush=True)

    def setup(self) -> None:
        self._previous_handlers = {}
        for signum in STOP_SIGNALS:
            try:
                self._previous_handlers[signum] = signal.signal(signum, self._on_signal)
            except ValueError:  # not the main thread: leave the signals alone
                break
        self._bar = None
        if self.progress_bar and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=self.state.epochs, initial=self.state.epoch, unit="epoch", dynamic_ncols=True)
        self._last = self._last_line = time.monotonic()
        self._line_epoch = self.state.epoch

    def shutdown(self) -> None:
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers = {}
        if self._bar is not None:
            self._bar.close()

    def count_epoch(self) -> None:
        """The epoch just trained: timing, and :attr:`RunState.epoch` + 1 (first of the epoch-end ops)."""
        now = time.monotonic()
        self.state.epoch_times.append(now - self._last)
        del self.state.epoch_times[:-TIMING_HISTORY]
        self._last = now
        self.state.epoch += 1

    def run_epoch_end(self) -> None:
        """The epoch-end hooks of :attr:`RunState.epoch` (a resumed run calls this for an epoch whose evaluation a
        stop interrupted)."""
        for op in self.epoch_end:
            op()

    def _rates(self) -> dict[str, str]:
        s = self.statistics.summary()
        return {
            k.split("/")[-1] if k != "train/success" else "train": f"{v:.2f}"
            for k, v in s.items()
            if k in ("train/success", "train/learned", "eval/unlearned")
        }

    def _progress_line(self) -> None:
        """Where stderr is not a terminal (a log file, a pipe, SLURM): a plain line every
        :data:`PROGRESS_LINE_SECONDS` and at the last epoch, instead of a bar redrawn with carriage returns."""
        now = time.monotonic()
        last = self.state.epoch >= self.state.epochs
        if not last and now - self._last_line < PROGRESS_LINE_SECONDS:
            return
        rate = (self.state.epoch - self._line_epoch) / max(now - self._last_line, 1e-9)
        eta = (self.state.epochs - self.state.epoch) / rate if rate > 0 else float("nan")
        rates = ", ".join(f"{k}={v}" for k, v in self._rates().items())
        print(
            f"epoch {self.state.epoch}/{self.state.epochs}: {rate:.2f} epochs/s, ETA {eta / 3600:.1f} h"
            + (f", {rates}" if rates else ""),
            file=sys.stderr,
            flush=True,
        )
        self._last_line, self._line_epoch = now, self.state.epoch

    def end_epoch(self) -> None:
        """The progress bar (or line), and the stop request after the last epoch or a stop signal (last of the
        ops)."""
        if self._bar is not None:
            self._bar.set_postfix(self._rates(), refresh=False)
            self._bar.update(1)
        elif self.progress_bar:
            self._progress_line()
        if self.state.epoch >= self.state.epochs or self.state.stop_requested:
            self.trainer.request_stop(
                "epochs reached" if not self.state.stop_requested else signal.Signals(self.state.stop_signal).name
            )

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None

    def register(self, trainer: Trainer, name: str = "progress") -> None:
        trainer.register_op("setup", self.setup)
        trainer.register_op("post_steps", self.count_epoch)
        for op in self.epoch_end:
            trainer.register_op("post_steps", op)
        trainer.register_op("post_steps", self.end_epoch)
        trainer.register_op("shutdown", self.shutdown)
        trainer.register_module(name, self)
