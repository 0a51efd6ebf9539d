"""One epoch of a training run, top to bottom (pseudocode Algorithm 1; :doc:`/architecture`).

TorchRL's :class:`~torchrl.trainers.Trainer` iterates the collector and calls the stepper. :class:`TrainingEpoch`
is everything else an epoch does, one method per step, in the order they run; :meth:`TrainingEpoch.register` is
the only code that knows the Trainer's stages, and plugs each step into the one that runs it:

==========  ===============================================================  ==============================
step        what it does                                                     Trainer stage
==========  ===============================================================  ==============================
collect     the Collector yields one whole episode (the acting policy),      the Trainer's loop
            trimmed by the recipe (the collector's ``postproc``)
store       the replay stores it now, or after the update (fidelity flag     ``batch_process``
            ``store_after_update``)
record      ``episodes.csv`` and the rolling success rates                   ``pre_steps_log``
update      a batch of 32 episodes from the replay; the stepper's update     ``process_optim_batch``; the
            (world model, curiosity, SAC); its metrics kept for the log      stepper; ``post_optim_complete_log``
evaluate    the ``test``, ``sweep`` and ``strip`` clocks                     ``post_steps``
log         the ``log`` clock: TensorBoard and ``scalars.csv``               ``post_steps``
checkpoint  the ``checkpoint`` clock, a stop request, the last epoch         ``post_steps``
progress    the bar or line; the Trainer's stop after the last epoch         ``post_steps``
==========  ===============================================================  ==============================

Each step is timed under its name (TorchRL's ``timeit``: ``time/<step>_s`` on the dashboard; the stepper times
``update``).
"""

from __future__ import annotations

import signal

from tensordict import TensorDictBase
from torchrl import timeit
from torchrl.trainers import Trainer

from torchrl_cdd.trainers.checkpoint import Checkpointer
from torchrl_cdd.trainers.clocks import EpochClocks, EpochCounter
from torchrl_cdd.trainers.evaluation import EvaluationInterrupted, Evaluator, PeriodicEvaluation
from torchrl_cdd.trainers.metrics import LossLogger
from torchrl_cdd.trainers.progress import Progress, StopRequest
from torchrl_cdd.trainers.replay import EpisodeReplayTrainer
from torchrl_cdd.trainers.statistics import EpisodeStatistics

__all__ = ["TrainingEpoch"]


class TrainingEpoch:
    """The steps of one epoch (see the module docstring). It owns the run's
    :class:`~torchrl_cdd.trainers.clocks.EpochCounter` and hands each step the epoch it works on; the stop request
    is the progress step's (:attr:`~torchrl_cdd.trainers.progress.Progress.stop`), and an evaluation a stop
    interrupted is the evaluate step's (:attr:`~torchrl_cdd.trainers.evaluation.PeriodicEvaluation.pending`).

    The Trainer that drives the loop (and which :meth:`progress` stops) is the one :meth:`register` plugs the steps
    into; with several training environments, a ``post_steps`` op registered before :meth:`end` restarts them
    between epochs (their episodes end at different steps).

    Args:
        counter: the epoch count (restored by the checkpoint's ``epoch`` part).
        clocks: when the periodic steps run.
        replay: the replay hook: store (now or after the update) and sample.
        statistics: the record step's ``episodes.csv`` and rates.
        evaluation: the evaluate step.
        metrics: the log step.
        checkpointer (~torchrl_cdd.trainers.checkpoint.Checkpointer): the checkpoint step's files, holding the
            run's parts (:class:`~torchrl_cdd.trainers.parts.RunParts`), which it saves.
        progress_display: the progress step's bar and stop signals.
    """

    def __init__(
        self,
        *,
        counter: EpochCounter,
        clocks: EpochClocks,
        replay: EpisodeReplayTrainer,
        statistics: EpisodeStatistics,
        evaluation: PeriodicEvaluation,
        metrics: LossLogger,
        checkpointer: Checkpointer,
        progress_display: Progress,
    ) -> None:
        self.counter = counter
        self.clocks = clocks
        self.replay = replay
        self.statistics = statistics
        self.evaluation = evaluation
        self.metrics = metrics
        self.checkpointer = checkpointer
        self.progress_display = progress_display
        self.trainer: Trainer | None = None
        self._collecting: timeit | None = None

    @property
    def evaluator(self) -> Evaluator:
        return self.evaluation.evaluator

    @property
    def stop(self) -> StopRequest:
        """The stop a signal (or :meth:`~torchrl_cdd.trainers.progress.StopRequest.request`) asked for: the
        progress step's."""
        return self.progress_display.stop

    # ------------------------------------------------------------------------------------------ the epoch
    def collected(self, batch: TensorDictBase) -> TensorDictBase:
        """collect → store: the episode arrives (the collection's clock stops); the replay stores it, or holds it
        until after the update. The Trainer's later steps get a host copy."""
        if self._collecting is not None:
            self._collecting.__exit__(None, None, None)  # records the collection's time under "collect"
            self._collecting = None
        with timeit("replay"):
            return self.replay.extend(batch)

    def record(self, batch: TensorDictBase) -> None:
        """record: the episode's row in ``episodes.csv`` and the rolling rates (it belongs to the coming epoch)."""
        with timeit("logging"):
            self.counter.count_steps(self.statistics.record_training(batch, self.counter.epoch + 1))

    def sample(self, batch: TensorDictBase) -> TensorDictBase:
        """update, first half: the update's batch (``StopIteration`` where the replay is still empty: no update)."""
        with timeit("replay"):
            return self.replay.sample(batch)

    def updated(self, optim_steps: int, average_losses: TensorDictBase | None) -> None:
        """update, second half: the stepper's metrics (the Trainer's average over the epoch's steps), for the log."""
        with timeit("logging"):
            self.metrics.add(average_losses)

    def end(self) -> None:
        """The epoch is trained: count it, then evaluate, log, checkpoint (:meth:`finish`) and show the progress."""
        self.counter.count_epoch()
        self.finish()
        self.progress()
        self._collecting = timeit("collect").start()  # the next epoch's collection

    def finish(self) -> None:
        """evaluate → log → checkpoint for the epoch just counted (a resumed run calls this first for an epoch
        whose evaluation a stop interrupted)."""
        epoch, epochs = self.counter.epoch, self.counter.epochs
        with timeit("evaluation"):
            try:
                self.evaluation.run(epoch)
            except EvaluationInterrupted:
                print(f"the evaluation of epoch {epoch} was interrupted: it runs first on resume", flush=True)
        if self.evaluation.pending is None and self.clocks.log.due(epoch, epochs=epochs):
            with timeit("logging"):
                self.metrics.flush(self.counter)
        if self.clocks.checkpoint.due(epoch, epochs=epochs) or self.stop.requested:
            with timeit("checkpoint"):
                self.checkpointer.save(epoch)

    def progress(self) -> None:
        """progress: the bar or line; after the last epoch or a stop signal, the Trainer's stop."""
        self.progress_display.show(self.counter.epoch)
        if self.counter.epoch >= self.counter.epochs or self.stop.requested:
            signum = self.stop.signal
            assert self.trainer is not None, "TrainingEpoch.register(trainer) plugs the steps in first"
            self.trainer.request_stop("epochs reached" if signum is None else signal.Signals(signum).name)

    def before_first(self) -> None:
        """Before a launch's first epoch: the stop signals' handlers (a stop from here on is one during training:
        a checkpoint, then the stop); the epoch whose evaluation a stop interrupted (rolled back), finished first;
        at epoch 0, the generalisation test (the reference also tests before training)."""
        self.progress_display.setup(self.counter.epoch)
        if self.evaluation.pending is not None:
            self.finish()
        if self.counter.epoch == 0 and self.clocks.test.due(0):
            self.statistics.add([self.evaluator.generalisation_test(0)])

    # ------------------------------------------------------------------------------------------ the Trainer
    def setup(self) -> None:
        """Before the first epoch of a launch: the timing window, the stop signals, the collection's clock."""
        self.metrics.reset_timing_window(self.counter.epoch)
        self.progress_display.setup(self.counter.epoch)
        self._collecting = timeit("collect").start()

    def register(self, trainer: Trainer) -> None:
        """Each step on the Trainer's stage that runs it (the table of the module docstring); ``trainer`` is the
        one :meth:`progress` stops."""
        self.trainer = trainer
        trainer.register_op("setup", self.setup)
        trainer.register_op("batch_process", self.collected)
        trainer.register_op("pre_steps_log", self.record)
        trainer.register_op("process_optim_batch", self.sample)
        trainer.register_op("post_optim_complete_log", self.updated)
        trainer.register_op("post_steps", self.end)
        trainer.register_op("shutdown", self.progress_display.shutdown)
