"""One training run: the paper's developmental loop (pseudocode Algorithm 1) on a TorchRL Collector and Trainer.

The run builds its parts from a :class:`~torchrl_cdd.trainers.config.TrainConfig` (:mod:`.assembly`, its agent from
the architecture's :mod:`.recipes`), restores them from a checkpoint, whose contents this module owns, and lets the
Trainer run its epochs: one epoch, top to bottom, is :class:`~torchrl_cdd.trainers.epoch.TrainingEpoch`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from torchrl_cdd.devices import parse_device
from torchrl_cdd.provenance import current_code
from torchrl_cdd.trainers.assembly import build_epoch, make_run_replay, make_training_collection
from torchrl_cdd.trainers.checkpoint import (
    Checkpointer,
    CheckpointError,
    capture_rng_state,
    restore_rng_state,
    seed_everything,
    warn_if_other_threads,
)
from torchrl_cdd.trainers.config import TrainConfig
from torchrl_cdd.trainers.recipes import RECIPES
from torchrl_cdd.trainers.run_folder import RunFolderLock, check_resume_code, open_checkpoints, record_launch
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
        **settings: Any,
    ) -> None:
        self.config = config = (config or TrainConfig()).replace(**settings)
        self.recipe = RECIPES[config.agent.architecture]
        self.architecture, self.epochs, self.seed = config.agent.architecture, config.epochs, config.seed
        self.max_steps, self.device = config.env.max_steps, parse_device(config.device)
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._lock = RunFolderLock(self.run_dir)
        self._lock.acquire()  # released by close(), or here if building fails
        try:
            self.vocabulary, self.exceptions = task = config.task()
            hidden_size = self.recipe.hidden_size(config)
            self.checkpointer, checkpoint = open_checkpoints(self.run_dir, config, hidden_size=hidden_size)
            self.fingerprint = self.checkpointer.fingerprint
            saved = None if checkpoint is None else checkpoint["state"]
            #: the code of every launch so far (provenance.CodeVersion dicts with their start epoch), in the checkpoint
            self.launches: list[dict[str, Any]] = [] if saved is None else list(saved.get("launches", []))
            if saved is not None:
                other = check_resume_code(
                    self.checkpointer.resumed_from,
                    self.launches,
                    current_code(),
                    allow=config.checkpoint.allow_other_code,
                )
                if other is not None:
                    print(other, flush=True)
            seed_everything(config.seed)
            self.agent, self.losses, self.optimizers, self.stepper = self.recipe.build(config, self.device)
            self.replay = make_run_replay(config, task, self.device)
            self.training_envs, self.collector = make_training_collection(
                config, self.recipe, self.agent, saved=saved, device=self.device
            )
            self.train_env = self.training_envs.env
            self.epoch, self.logger, self.results = build_epoch(
                config, self.run_dir, collector=self.collector, recipe=self.recipe, agent=self.agent,
                losses=self.losses, stepper=self.stepper, replay=self.replay, task=task,
                checkpointer=self.checkpointer, gather=self.gather_state,
                resumed_epoch=None if saved is None else int(saved["epoch"]),
            )  # fmt: skip
            self.state, self.trainer, self.evaluator = self.epoch.state, self.epoch.trainer, self.epoch.evaluator
            if saved is not None:
                self._restore(saved)
            elif self.logger is not None and hparams:
                self.logger.log_hparams(dict(hparams))
        except BaseException:
            self._lock.release()
            raise

    # ------------------------------------------------------------------------------------------ checkpoints
    def _stateful(self) -> dict[str, Any]:
        """The parts saved by name with their own ``state_dict``."""
        e, parts = self.epoch, {"sac": self.losses.sac, "stepper": self.stepper}
        return {**parts, "statistics": e.statistics, "loss_logger": e.metrics, "evaluation": e.evaluation}

    def gather_state(self) -> dict[str, Any]:
        """Everything needed to continue the run exactly: models, optimisers, replay, every RNG, counters."""
        replay = self.epoch.replay.state_dict()
        state = {
            **self.recipe.model_state(self.agent),
            **Checkpointer.gather(self._stateful()),
            "replay": replay["replay_buffer"],
            "replay_pending": replay["pending"],
            "rng": capture_rng_state(),
            # the Trainer's frame count (its stop criterion); the stepper counts the updates
            "trainer": {"collected_frames": self.trainer.collected_frames},
            "epoch": self.state.epoch,
            "launches": list(self.launches),
            # the float results depend on it (about 1e-5 relative from epoch 2 on CPU): recorded, checked on resume
            "threads": torch.get_num_threads(),
        }
        state.update(self.training_envs.state_entries())
        return state

    def _restore(self, s: Mapping[str, Any]) -> None:
        try:
            self.recipe.load_model_state(self.agent, s)
            self.epoch.replay.load_state_dict({"replay_buffer": s["replay"], "pending": s.get("replay_pending")})
        except (KeyError, RuntimeError, ValueError) as err:
            raise CheckpointError(f"checkpoint does not match this run's models or replay: {err}") from err
        Checkpointer.restore(s, self._stateful())
        warn_if_other_threads(s.get("threads"))
        self.trainer.collected_frames = s["trainer"]["collected_frames"]
        self.state.epoch = int(s["epoch"])
        self.results.truncate(self.state.epoch)
        restore_rng_state(s["rng"])

    # ------------------------------------------------------------------------------------------ running
    @property
    def complete(self) -> bool:
        """Whether the run has all its epochs, each evaluated (nothing is left for :meth:`train` to do)."""
        return self.state.epoch >= self.epochs and self.state.evaluation_pending is None

    def train(self) -> dict[str, float]:
        """Run the remaining epochs (recorded in ``launches.csv``); returns the final rolling success rates."""
        if not self.complete:
            code = current_code()
            source = self.checkpointer.resumed_from
            checkpoint = "" if source is None else source.name
            record_launch(
                self.run_dir, start_epoch=self.state.epoch, epochs=self.epochs, code=code, checkpoint=checkpoint
            )
            self.launches.append({"start_epoch": self.state.epoch, "checkpoint": checkpoint, **code.as_dict()})
        self.epoch.before_first()
        try:
            if self.state.epoch < self.epochs:
                self.trainer.train()
            if self.complete:
                self.save_weights()
        finally:
            self.close()
        return self.epoch.statistics.summary()

    def save_weights(self) -> Path:
        """``<run>/weights.pt``: the trained agent in compact form (:mod:`~torchrl_cdd.trainers.weights`), written
        when the run completes (and by a relaunch of a complete run that a kill stopped before it was written)."""
        return save_weights(
            self.run_dir / "weights.pt",
            modules={**self.recipe.model_state(self.agent), "sac": self.losses.sac.state_dict()},
            config=self.config,
            epoch=self.state.epoch,
            launches=self.launches,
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
