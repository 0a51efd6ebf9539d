"""One training run: the paper's developmental loop (pseudocode Algorithm 1) on a TorchRL Collector and Trainer.

An epoch: the :class:`~torchrl.collectors.Collector` yields one whole episode, the replay stores it and samples 32,
the recipe's stepper makes the update, then the epoch schedule evaluates, logs and checkpoints
(:mod:`~torchrl_cdd.trainers.schedule`). The settings are a :class:`~torchrl_cdd.trainers.config.TrainConfig`;
what each architecture builds is its recipe (:mod:`~torchrl_cdd.trainers.recipes`); checkpoint files belong to the
:class:`~torchrl_cdd.trainers.checkpoint.Checkpointer`. This module tells the story and owns the checkpoint's
contents.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from torchrl_cdd.devices import parse_device
from torchrl_cdd.trainers.builders import make_collector, make_replay_buffer
from torchrl_cdd.trainers.checkpoint import (
    Checkpointer,
    CheckpointError,
    SettingsMismatchError,
    capture_rng_state,
    restore_rng_state,
    seed_everything,
    warn_if_other_threads,
)
from torchrl_cdd.trainers.collection import TrainingEnvs
from torchrl_cdd.trainers.config import ARCHITECTURES, TrainConfig
from torchrl_cdd.trainers.hindsight import FeedbackHindsight
from torchrl_cdd.trainers.recipes import RECIPES
from torchrl_cdd.trainers.run_folder import RunFolderLock, prepare_fresh_start, record_launch
from torchrl_cdd.trainers.schedule import EpochSchedule

__all__ = ["CDDTrainingRun", "seed_everything", "ARCHITECTURES"]


#: Fingerprint entries that older checkpoints lack: every checkpoint from before the baseline is the paper's model.
LEGACY = {"architecture": "cdd", "hindsight": 0.0, "alpha_lr": None, "sac_updates": 1, "td_lambda": None}


class CDDTrainingRun:
    """A training run in ``run_dir``, from a :class:`~torchrl_cdd.trainers.config.TrainConfig` (default: the
    paper's run) with any value replaced by its short name (``epochs=4, batch_size=2, checkpoint_every=0``;
    :meth:`TrainConfig.short_names`).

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
            checkpoint = self._open_folder()
            seed_everything(config.seed)
            self.agent, self.losses, self.optimizers, self.stepper = self.recipe.build(config, self.device)
            r = config.replay
            # the replay lives where the updates run (the collector hands over its episodes on that device)
            self.replay = make_replay_buffer(
                capacity=r.capacity,
                max_steps=self.max_steps,
                batch_size=r.batch_size,
                seed=config.seed + 1,
                device=self.device,
            )
            if r.hindsight > 0:
                self.replay.append_transform(
                    FeedbackHindsight(self.vocabulary, probability=r.hindsight, exceptions=self.exceptions)
                )
            self._build_collection(checkpoint)
            self._build_trainer(checkpoint)
            if checkpoint is not None:
                self._restore(checkpoint["state"])
            elif self.logger is not None and hparams:
                self.logger.log_hparams(dict(hparams))
        except BaseException:
            self._lock.release()
            raise

    # ------------------------------------------------------------------------------------------ building
    def _open_folder(self) -> dict[str, Any] | None:
        """The settings' fingerprint, the checkpointer, and the checkpoint to resume from (or a clean folder)."""
        self.vocabulary, self.exceptions = self.config.task()
        self.fingerprint = self.config.fingerprint(hidden_size=self.recipe.hidden_size(self.config))
        c = self.config.checkpoint
        self.checkpointer = Checkpointer(
            self.run_dir / "checkpoints",
            self.fingerprint,
            every=c.every,
            keep_every=c.keep_every,
            defaults=LEGACY,
            names=TrainConfig.fingerprint_names(),
        )
        try:
            checkpoint = self.checkpointer.find(c.resume)
        except SettingsMismatchError as err:
            raise SettingsMismatchError(
                f"{err}. Resume with the checkpoint's values, give another run folder, or start this one afresh with "
                "checkpoint.resume=never checkpoint.overwrite=true (the old results move to previous/)"
            ) from None
        if checkpoint is None:
            prepare_fresh_start(self.run_dir, overwrite=c.overwrite)
        return checkpoint

    def _build_collection(self, checkpoint: Mapping[str, Any] | None) -> None:
        """The training environment(s), rewound on a resume, and the collector; the evaluation environments."""
        saved = None if checkpoint is None else checkpoint["state"]
        self.training_envs = TrainingEnvs(self.config, saved=saved, device=self.device)
        self.train_env, num_envs = self.training_envs.env, self.config.env.num_envs
        policy, compile_policy = self.recipe.collector_policy(self.agent, self.config)
        self.collector = make_collector(
            self.train_env,
            policy,
            num_envs=num_envs,
            max_steps=self.max_steps,
            device=self.device,
            compile_policy=compile_policy,
        )

    def _build_trainer(self, checkpoint: Mapping[str, Any] | None) -> None:
        """TorchRL's Trainer with the replay and the epoch schedule on its stages (:mod:`.schedule`)."""
        self.schedule = sched = EpochSchedule.build(
            self.config,
            self.run_dir,
            collector=self.collector,
            recipe=self.recipe,
            agent=self.agent,
            losses=self.losses,
            stepper=self.stepper,
            replay=self.replay,
            task=(self.vocabulary, self.exceptions),
            checkpointer=self.checkpointer,
            gather=self.gather_state,
            resumed_epoch=None if checkpoint is None else int(checkpoint["state"]["epoch"]),
        )
        for name in ("trainer", "logger", "results", "replay_hook", "state", "statistics", "loss_logger", "progress"):
            setattr(self, name, getattr(sched, name))
        self.evaluation, self.checkpoints, self.evaluator = (
            sched.evaluation,
            sched.checkpoints,
            sched.evaluation.evaluator,
        )

    # ------------------------------------------------------------------------------------------ checkpoints
    def _stateful(self) -> dict[str, Any]:
        """The parts saved by name with their own ``state_dict``."""
        return {
            "sac": self.losses.sac,
            "stepper": self.stepper,
            **{name: getattr(self.schedule, name) for name in ("statistics", "loss_logger", "evaluation")},
        }

    def gather_state(self) -> dict[str, Any]:
        """Everything needed to continue the run exactly: models, optimisers, replay, every RNG, counters."""
        replay = self.replay_hook.state_dict()
        state = {
            **self.recipe.model_state(self.agent),
            **Checkpointer.gather(self._stateful()),
            "replay": replay["replay_buffer"],
            "replay_pending": replay["pending"],
            "rng": capture_rng_state(),
            # the Trainer's frame count (its stop criterion); its private optimisation counter is used by nothing
            # of the run's (the stepper counts updates), so a resume does not restore it
            "trainer": {"collected_frames": self.trainer.collected_frames},
            "epoch": self.state.epoch,
            # the float results depend on it (about 1e-5 relative from epoch 2 on CPU): recorded, checked on resume
            "threads": torch.get_num_threads(),
        }
        state.update(self.training_envs.state_entries())
        return state

    def _restore(self, s: Mapping[str, Any]) -> None:
        try:
            self.recipe.load_model_state(self.agent, s)
            self.replay_hook.load_state_dict({"replay_buffer": s["replay"], "pending": s.get("replay_pending")})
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
            record_launch(self.run_dir, start_epoch=self.state.epoch, epochs=self.epochs)
        if self.state.evaluation_pending is not None:
            self.progress.run_epoch_end()  # the epoch whose evaluation a stop interrupted (rolled back)
        if self.state.epoch == 0 and self.evaluation.test_every:
            self.statistics.add([self.evaluator.generalisation_test(0)])  # the reference also tests at epoch 0
        try:
            if self.state.epoch < self.epochs:
                self.trainer.train()
        finally:
            self.close()
        return self.statistics.summary()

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
