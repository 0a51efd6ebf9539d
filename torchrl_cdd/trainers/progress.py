"""The run's progress: a bar or plain lines, and the signals that stop it cleanly (the progress step of
:mod:`~torchrl_cdd.trainers.epoch`)."""

from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass
from types import FrameType
from typing import Any

from torchrl_cdd.trainers.statistics import EpisodeStatistics

__all__ = ["Progress", "StopRequest", "STOP_SIGNALS", "PROGRESS_LINE_SECONDS"]


#: The signals that ask a run for a checkpoint and a clean stop after the current epoch: Ctrl-C, ``kill`` and
#: SLURM's preemption notice (``--signal=TERM@<seconds>``), and a closed terminal. A signal the launch was started
#: ignoring (SIGHUP under ``nohup``) stays ignored.
STOP_SIGNALS: tuple[int, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


#: seconds between two progress lines where stderr is not a terminal
PROGRESS_LINE_SECONDS = 30.0


@dataclass
class StopRequest:
    """A clean stop asked for (by a stop signal, or :meth:`request` called by hand): set once, then read by the
    epoch (a checkpoint, then the Trainer's stop) and by a sweep in progress (which it interrupts)."""

    requested: bool = False
    #: the signal that asked for the stop (``signal.SIGINT``, ``SIGTERM`` or ``SIGHUP``), or None
    signal: int | None = None

    def request(self, signum: int | None = None) -> None:
        self.requested, self.signal = True, signum


class Progress:
    """The progress bar (ETA, success rates), or a plain line where stderr is not a terminal, and the stop
    signals (:data:`STOP_SIGNALS`: the first asks for a checkpoint after the current epoch and a clean stop, a
    second Ctrl-C interrupts at once), kept in :attr:`stop`. :meth:`setup` installs the handlers, :meth:`shutdown`
    restores the old ones. ``epochs``: the run's length, for the bar and the ETA.
    """

    def __init__(self, epochs: int, statistics: EpisodeStatistics, *, progress_bar: bool = True) -> None:
        self.epochs = epochs
        self.statistics = statistics
        self.progress_bar = progress_bar
        #: the stop a signal asked for
        self.stop = StopRequest()
        self._bar = None
        self._last_line = time.monotonic()
        self._line_epoch = 0
        self._previous_handlers: dict[int, Any] = {}

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self.stop.requested:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            return  # a repeated SIGTERM/SIGHUP: the checkpoint is already on its way
        self.stop.request(signum)
        name = signal.Signals(signum).name
        again = " (Ctrl-C again to abort at once)" if signum == signal.SIGINT else ""
        print(f"\n{name}: saving a checkpoint after this epoch and stopping{again}", flush=True)

    def setup(self, epoch: int) -> None:
        """Install the stop signals' handlers and start the bar or lines at ``epoch`` (once: a second call keeps
        both)."""
        if not self._previous_handlers:
            self._install_handlers()
        if self._bar is None and self.progress_bar and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=self.epochs, initial=epoch, unit="epoch", dynamic_ncols=True)
        self._last_line = time.monotonic()
        self._line_epoch = epoch

    def _install_handlers(self) -> None:
        for signum in STOP_SIGNALS:
            if signal.getsignal(signum) is signal.SIG_IGN:  # e.g. SIGHUP under nohup: the user asked to ignore it
                continue
            try:
                self._previous_handlers[signum] = signal.signal(signum, self._on_signal)
            except ValueError:  # not the main thread: leave the signals alone
                break

    def shutdown(self) -> None:
        """Restore the handlers :meth:`setup` replaced and close the bar (a second call does nothing)."""
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers = {}
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def _rates(self) -> dict[str, str]:
        s = self.statistics.summary()
        return {
            k.split("/")[-1] if k != "train/success" else "train": f"{v:.2f}"
            for k, v in s.items()
            if k in ("train/success", "train/learned", "eval/unlearned")
        }

    def _progress_line(self, epoch: int) -> None:
        """Where stderr is not a terminal (a log file, a pipe, SLURM): a plain line every
        :data:`PROGRESS_LINE_SECONDS` and at the last epoch, instead of a bar redrawn with carriage returns."""
        now = time.monotonic()
        last = epoch >= self.epochs
        if not last and now - self._last_line < PROGRESS_LINE_SECONDS:
            return
        rate = (epoch - self._line_epoch) / max(now - self._last_line, 1e-9)
        eta = (self.epochs - epoch) / rate if rate > 0 else float("nan")
        rates = ", ".join(f"{k}={v}" for k, v in self._rates().items())
        print(
            f"epoch {epoch}/{self.epochs}: {rate:.2f} epochs/s, ETA {eta / 3600:.1f} h"
            + (f", {rates}" if rates else ""),
            file=sys.stderr,
            flush=True,
        )
        self._last_line, self._line_epoch = now, epoch

    def show(self, epoch: int) -> None:
        """The progress bar (or line) after ``epoch``."""
        if self._bar is not None:
            self._bar.set_postfix(self._rates(), refresh=False)
            self._bar.update(1)
        elif self.progress_bar:
            self._progress_line(epoch)
