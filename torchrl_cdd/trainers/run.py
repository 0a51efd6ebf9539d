"""One training run: the paper's developmental loop (pseudocode Algorithm 1) on a TorchRL Collector and Trainer.

The run builds its parts from a :class:`~torchrl_cdd.trainers.config.TrainConfig` (:mod:`.assembly`, its agent from
the architecture's :mod:`.recipes`), restores them from a checkpoint, whose contents this module owns, and lets the
Trainer run its epochs: one epoch, top to bottom, is :class:`~torchrl_cdd.trainers.epoch.TrainingEpoch`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from torchrl_cdd.devices import parse_device
from torchrl_cdd.provenance import current_code
from torchrl_cdd.trainers.assembly import build_epoch, make_run_replay, make_training_collection
from torchrl_cdd.trainers.checkpoint import seed_everything
from torchrl_cdd.trainers.config import TrainConfig
from torchrl_cdd.trainers.parts import (
    EpochCount,
    GlobalRandomStates,
    LaunchHistory,
    ModelWeights,
    ResultsFiles,
    RunParts,
    ThreadCount,
    TrainerFrames,
)
from torchrl_cdd.trainers.progress import StopRequest
from torchrl_cdd.trainers.recipes import RECIPES
from torchrl_cdd.trainers.run_folder import RunFolderLock, check_resume_code, open_checkpoints, record_launch
from torchrl_cdd.trainers.tensorboard import ResumableTensorboardLogger
from torchrl_cdd.trainers.weights import save_weights

__all__ = ["CDDTrainingRun"]


class CDDTrainingRun:
    """A training run in ``run_dir``, from a :class:`~torchrl_cdd.trainers.config.TrainConfig` (default: the paper's
    run) with any value replaced by its short name (``epochs=4, checkpoint_every=0``; :meth:`TrainConfig.short_names`).
    ``run_dir`` receives ``episodes.csv``, ``scalars.csv``, TensorBoard events (``tb/``), ``launches.csv`` and
    ``checkpoints/``. It is locked for the run's lifetime (one launch per folder); a fresh start in a folder that
    holds results is refused unless ``checkpoint.overwrite`` moves them aside. ``hparams`` (a flat mapping) is
    logged as the run's hyperparameters.
    """

    def __init__(
        self,
        run_dir: str | Path,
        config: TrainConfig | None = None,
        *,
        hparams: Mapping[str, Any] | None = None,
        **settings: object,
    ) -> None:
        self.config = config = (config or TrainConfig()).replace(**settings)
        self.recipe = RECIPES[config.agent.architecture]
        self.architecture, self.epochs, self.seed = config.agent.architecture, config.epochs, config.seed
        self.max_steps, self.device = config.env.max_steps, parse_device(config.device)
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        #: the code of every launch so far, with its start epoch and the checkpoint it resumed from
        self.launches = LaunchHistory()
        self._lock = RunFolderLock(self.run_dir)
        self._lock.acquire()  # released by close(), or here if building fails
        try:
            self._build(config, hparams)
        except BaseException:
            self._lock.release()
            raise

    # ------------------------------------------------------------------------------------------ build, restore
    def _build(self, config: TrainConfig, hparams: Mapping[str, Any] | None) -> None:
        task = config.task()
        self.vocabulary, self.exceptions = task.vocabulary, task.exceptions
        self.checkpointer, checkpoint = open_checkpoints(
            self.run_dir, config, hidden_size=self.recipe.hidden_size(config)
        )
        self.fingerprint = self.checkpointer.fingerprint
        saved = None if checkpoint is None else checkpoint["state"]
        seed_everything(config.seed)
        self.agent, self.losses, self.optimizers, self.stepper = self.recipe.build(config, self.device)
        self.replay = make_run_replay(config, task, self.device)
        self.training_envs, self.collector = make_training_collection(
            config, self.recipe, self.agent, device=self.device
        )
        self.train_env = self.training_envs.env
        # TensorBoard drops the events a stopped launch logged after the checkpoint: those of the epochs after it,
        # and of the checkpoint's own epoch where its evaluation (and so its log) was still pending
        purge_step, logged = None, config
        if saved is not None:
            epoch, pending = int(saved["epoch"]), saved.get("evaluation", {}).get("pending")
            purge_step = epoch if pending == epoch else epoch + 1
            if epoch >= config.epochs and pending is None:  # complete: no logger, so no empty TensorBoard file
                logged = config.replace(logger=None)
        self.epoch, self.logger, self.results = build_epoch(
            logged,
            self.run_dir,
            collector=self.collector,
            agent=self.agent,
            losses=self.losses,
            stepper=self.stepper,
            replay=self.replay,
            task=task,
            checkpointer=self.checkpointer,
            purge_step=purge_step,
        )
        #: the completed epochs (the epoch's counter)
        self.counter = self.epoch.counter
        self.trainer, self.evaluator = self.epoch.trainer, self.epoch.evaluator
        self.parts = self.checkpointer.parts = self._parts()
        if saved is not None:
            self._restore(saved)
        elif isinstance(self.logger, ResumableTensorboardLogger):  # a fresh start: the dashboard's layout, hparams
            self.logger.log_layout()
            if hparams:
                self.logger.log_hparams(dict(hparams))
        elif self.logger is not None and hparams:
            self.logger.log_hparams(dict(hparams))

    def _parts(self) -> RunParts:
        """Everything a checkpoint holds, by name, in the order a resume restores it (the global random states
        last): the models, the SAC loss, the optimisers' stepper, the replay, the training environments'
        generators, the statistics, the metrics log, the evaluation, the counters and the records."""
        model = {name: ModelWeights(module) for name, module in self.recipe.modules(self.agent).items()}
        e = self.epoch
        return RunParts(
            {
                **model,
                "replay": e.replay,
                "sac": self.losses.sac,
                "stepper": self.stepper,
                "statistics": e.statistics,
                "loss_logger": e.metrics,
                "evaluation": e.evaluation,
                self.training_envs.name: self.training_envs,
                "threads": ThreadCount(),
                "trainer": TrainerFrames(self.trainer),
                "results": ResultsFiles(self.results),
                "epoch": EpochCount(self.counter, self.results),
                "launches": self.launches,
                "rng": GlobalRandomStates(),
            }
        )

    def _restore(self, saved: Mapping[str, Any]) -> None:
        """Check the code that wrote ``saved`` (:func:`~torchrl_cdd.trainers.run_folder.check_resume_code`), then
        load every part."""
        other = check_resume_code(
            self.checkpointer.resumed_from,
            saved.get("launches", []),
            current_code(),
            allow=self.config.checkpoint.allow_other_code,
        )
        if other is not None:
            print(other, flush=True)
        self.parts.load_state_dict(saved)

    # ------------------------------------------------------------------------------------------ running
    @property
    def complete(self) -> bool:
        """Whether the run has all its epochs, each evaluated (nothing is left for :meth:`train` to do)."""
        return self.counter.epoch >= self.epochs and self.epoch.evaluation.pending is None

    @property
    def stop(self) -> StopRequest:
        """The clean stop asked for (by a stop signal or :meth:`request_stop`), and its signal."""
        return self.epoch.stop

    def request_stop(self, signum: int | None = None) -> None:
        """Ask for a checkpoint after the current epoch and a clean stop, as a stop signal does."""
        self.epoch.stop.request(signum)

    def train(self) -> dict[str, float]:
        """Run the remaining epochs (recorded in ``launches.csv``); returns the final rolling success rates."""
        if not self.complete:
            code = current_code()
            source = self.checkpointer.resumed_from
            checkpoint = "" if source is None else source.name
            record_launch(
                self.run_dir, start_epoch=self.counter.epoch, epochs=self.epochs, code=code, checkpoint=checkpoint
            )
            self.launches.launches.append(
                {"start_epoch": self.counter.epoch, "checkpoint": checkpoint, **code.as_dict()}
            )
        try:
            self.epoch.before_first()
            if self.counter.epoch < self.epochs and not self.epoch.stop.requested:
                self.trainer.train()
            if self.complete:
                self.save_weights()
        finally:
            self.epoch.progress_display.shutdown()
            self.close()
        return self.epoch.statistics.summary()

    def save_weights(self) -> Path:
        """``<run>/weights.pt``: the trained agent in compact form (:mod:`~torchrl_cdd.trainers.weights`), written
        when the run completes (and by a relaunch of a complete run that a kill stopped before it was written)."""
        return save_weights(
            self.run_dir / "weights.pt",
            modules={name: self.parts[name].state_dict() for name in (*self.recipe.model_modules, "sac")},
            config=self.config,
            epoch=self.counter.epoch,
            launches=self.launches.state_dict(),
        )

    def close(self) -> None:
        """Shut the collector and the evaluation envs down, flush the logger and release the run folder."""
        try:
            self.collector.shutdown()
            self.evaluator.close()
            flush = getattr(getattr(self.logger, "experiment", None), "flush", None)
            if flush is not None:  # TensorBoard's writer (TorchRL's CSV experiment writes through)
                flush()
        finally:
            self._lock.release()
