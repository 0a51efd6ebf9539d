"""The run's counters and the named clocks of its epoch (:mod:`~torchrl_cdd.trainers.epoch`).

TorchRL's :class:`~torchrl.trainers.Trainer` counts frames; the paper's schedule counts epochs (one epoch = one
collected episode and its update, pseudocode Algorithm 1). :class:`EpochCounter`, which the epoch owns, counts the
epochs and keeps their environment steps; a :class:`Clock` says at which epochs a periodic step runs. The epoch's steps get
the count as an argument; only the epoch counts, and only the checkpoint's ``epoch`` part restores the count.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["EpochClocks", "Clock", "EpochCounter", "TIMING_HISTORY"]

#: how many recent epochs' step counts :class:`EpochCounter` keeps
TIMING_HISTORY = 1000


@dataclass(frozen=True)
class Clock:
    """A periodic step: due at every ``every``-th epoch (never where ``every`` is 0), at epoch 0 too unless
    ``skip_zero``, and at the run's last epoch too if ``at_end``."""

    name: str
    every: int
    skip_zero: bool = True
    at_end: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 0:
            raise ValueError(f"clock {self.name}: every must be a non-negative int, got {self.every!r}")

    def due(self, epoch: int, *, epochs: int | None = None) -> bool:
        """Whether the step runs after ``epoch`` (of ``epochs``, for ``at_end``)."""
        if self.at_end and epochs is not None and epoch >= epochs:
            return True
        if not self.every or (self.skip_zero and epoch == 0):
            return False
        return epoch % self.every == 0


@dataclass
class EpochCounter:
    """The completed epochs of a run of ``epochs``, and the recent epochs' environment steps."""

    epochs: int
    epoch: int = 0
    #: environment steps of each epoch's training episodes (the last ``TIMING_HISTORY`` epochs)
    epoch_steps: list[int] = field(default_factory=list)

    def count_epoch(self) -> None:
        """The epoch just trained: :attr:`epoch` + 1."""
        self.epoch += 1

    def count_steps(self, steps: int) -> None:
        """The environment steps of the coming epoch's training episodes."""
        self.epoch_steps.append(steps)
        del self.epoch_steps[:-TIMING_HISTORY]


@dataclass(frozen=True)
class EpochClocks:
    """The epoch's periodic steps (config keys in brackets): the generalisation test (``eval.test_every``, epoch 0
    included), the sweeps (``eval.sweep_every``), the unlearned curve (``eval.unlearned_every``), the behaviour film (``logger.strip_every``), the metrics log
    (``logger.scalar_every``, and the last epoch) and the checkpoint (``checkpoint.every``, and the last epoch)."""

    test: Clock
    sweep: Clock
    strip: Clock
    log: Clock
    checkpoint: Clock
    unlearned: Clock = Clock("unlearned", 0)

    @classmethod
    def of(
        cls,
        *,
        test_every: int,
        sweep_every: int,
        strip_every: int,
        log_every: int,
        checkpoint_every: int,
        unlearned_every: int = 0,
    ) -> EpochClocks:
        return cls(
            test=Clock("test", test_every, skip_zero=False),
            sweep=Clock("sweep", sweep_every),
            unlearned=Clock("unlearned", unlearned_every),
            strip=Clock("strip", strip_every),
            log=Clock("log", log_every, at_end=True),
            checkpoint=Clock("checkpoint", checkpoint_every, at_end=True),
        )
