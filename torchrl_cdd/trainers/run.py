"""One training run: the paper's developmental loop on a TorchRL Collector and Trainer (pseudocode Algorithm 1).

One epoch: the :class:`~torchrl.collectors.Collector` yields one whole training episode (padded, with
``("collector", "mask")``); the replay hook stores it and samples 32 distinct episodes; the recipe's stepper
makes the update (free energy, critics and their soft update, actor and α); then the epoch-end schedule runs on
the Trainer's ``post_steps`` stage: evaluation, logging, checkpoint (:class:`~torchrl_cdd.trainers.hooks.ProgressHook`).

Where the pieces live: the settings in :class:`~torchrl_cdd.trainers.config.TrainConfig`, what each architecture
builds in :mod:`~torchrl_cdd.trainers.recipes`, the checkpoint files in
:class:`~torchrl_cdd.trainers.checkpoint.Checkpointer`, the run folder's lock and history in
:mod:`~torchrl_cdd.trainers.run_folder`. This module wires them. It also owns what TorchRL's checkpointing does not
capture: an exact resume needs the training environments' random states *before* the collector's reset into the
next episode.
"""

from __future__ import annotations

import math
import random
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torchrl.envs import ParallelEnv
from torchrl.trainers import Trainer

from torchrl_cdd.language import exception_map
from torchrl_cdd.language import vocabulary as make_vocabulary
from torchrl_cdd.trainers import hooks
from torchrl_cdd.trainers.builders import make_collector, make_env, make_env_factory, make_replay_buffer, restrict_verbs
from torchrl_cdd.trainers.checkpoint import Checkpointer, CheckpointError, capture_rng_state, restore_rng_state
from torchrl_cdd.trainers.config import ARCHITECTURES, TrainConfig
from torchrl_cdd.trainers.evaluation import Evaluator
from torchrl_cdd.trainers.recipes import RECIPES
from torchrl_cdd.trainers.replay import EpisodeReplayTrainer
from torchrl_cdd.trainers.results import ResultsWriter
from torchrl_cdd.trainers.run_folder import RunFolderLock, prepare_fresh_start, record_launch
from torchrl_cdd.trainers.strip import behaviour_strip
from torchrl_cdd.trainers.tensorboard import ResumableTensorboardLogger

__all__ = ["CDDTrainingRun", "seed_everything", "ARCHITECTURES", "RESUME_FIXED"]

#: The settings a resume cannot change (the restored optimisers, α and statistics' windows would keep the old
#: value without a word): a checkpoint that differs in any of them is refused, naming them. The epochs and the
#: logging, evaluation and checkpoint intervals can change.
RESUME_FIXED: tuple[str, ...] = (
    *("seed", "env.max_steps", "env.num_envs", "agent.agent_voice", "loss.curiosity", "replay.capacity"),
    *("replay.batch_size", "agent.architecture", "fidelity", "env.clip_actions", "env.reference_control_feedback"),
    *("loss.dkl_max", "loss.gamma", "loss.tau", "loss.actor_delay", "loss.target_entropy_per_dim", "loss.alpha_init"),
    *("loss.action_prior_coef", "collector.updates_per_epoch", "optim.lr", "optim.weight_decay", "eval.rolling_window"),
)


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch (CPU and CUDA)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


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
        self.max_steps, self.device = config.env.max_steps, torch.device(config.device)
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._lock = RunFolderLock(self.run_dir)
        self._lock.acquire()  # released by close(), or here if building fails
        try:
            checkpoint = self._open_folder()
            seed_everything(config.seed)
            built = self.recipe.build(config, self.device)
            self.agent, self.losses, self.optimizers, self.stepper = (
                built.agent,
                built.losses,
                built.optimizers,
                built.stepper,
            )
            self.replay = make_replay_buffer(
                capacity=config.replay.capacity,
                max_steps=self.max_steps,
                batch_size=config.replay.batch_size,
                seed=config.seed + 1,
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
        env = self.config.env
        self.vocabulary = (
            env.vocabulary if not isinstance(env.vocabulary, (int, str)) else make_vocabulary(env.vocabulary)
        )
        if env.verbs is not None:
            self.vocabulary = restrict_verbs(self.vocabulary, list(env.verbs))
        self.exceptions = exception_map(env.exceptions)
        flat = self.config.flat()
        self.fingerprint = {key.split(".")[-1]: flat[key] for key in RESUME_FIXED}
        self.fingerprint.update(
            vocabulary=self.vocabulary.name,
            exceptions=self.exceptions.name,
            hidden_size=self.recipe.hidden_size(self.config),
            verbs=None if env.verbs is None else sorted(str(v) for v in env.verbs),
            replay_capacity=self.config.replay.capacity,
        )
        self.fingerprint.pop("capacity", None)
        c = self.config.checkpoint
        self.checkpointer = Checkpointer(
            self.run_dir / "checkpoints",
            self.fingerprint,
            every=c.every,
            keep_every=c.keep_every,
            defaults={"architecture": "cdd"},  # checkpoints from before the baseline are the paper's model
        )
        checkpoint = self.checkpointer.find(c.resume)
        if checkpoint is None:
            prepare_fresh_start(self.run_dir, overwrite=c.overwrite)
        return checkpoint

    def _env_kwargs(self) -> dict[str, Any]:
        env = self.config.env
        return dict(
            vocabulary=self.vocabulary,
            exceptions=self.exceptions,
            max_steps=env.max_steps,
            clip_actions=env.clip_actions,
            reference_control_feedback=env.reference_control_feedback,
            fidelity=self.config.fidelity,
        )

    def _build_collection(self, checkpoint: Mapping[str, Any] | None) -> None:
        """The training environment(s), rewound on a resume, and the collector; the evaluation environments."""
        seed, num_envs, kwargs = self.config.seed, self.config.env.num_envs, self._env_kwargs()
        if num_envs == 1:
            self.train_env = make_env(split="train", seed=seed, device=self.device, **kwargs)
            if checkpoint is not None:
                self.train_env.set_rng_state(checkpoint["state"]["train_env"], rewind_to_last_reset=True)
        else:
            # each worker its own generator: seeded apart on a fresh start, restored on a resume
            factory = make_env_factory(split="train", seed=seed, device=self.device, **kwargs)
            self.train_env = ParallelEnv(num_envs, factory)
            if checkpoint is None:
                self.train_env.set_seed(seed)
            else:
                self._restore_worker_rng(checkpoint["state"])
        self.collector = make_collector(
            self.train_env, self.agent.policy, num_envs=num_envs, max_steps=self.max_steps, device=self.device
        )
        self.evaluator = Evaluator(
            lambda split: make_env(
                split=split, seed=seed + (1000 if split == "train" else 2000), device=self.device, **kwargs
            ),
            self.agent.policy,
            vocabulary=self.vocabulary,
            is_exception=self.exceptions.is_exception,
            max_steps=self.max_steps,
        )

    def _build_trainer(self, checkpoint: Mapping[str, Any] | None) -> None:
        """TorchRL's Trainer and the hooks on its stages (the epoch-end schedule in ``ProgressHook``)."""
        cfg = self.config
        self.logger = None
        if cfg.logger.backend == "tensorboard":
            purge = None if checkpoint is None else int(checkpoint["state"]["epoch"]) + 1
            self.logger = ResumableTensorboardLogger(exp_name="tb", log_dir=str(self.run_dir), purge_step=purge)
        self.results = ResultsWriter(self.run_dir)
        self.state = hooks.RunState(epochs=self.epochs)
        self.trainer = Trainer(
            collector=self.collector,
            total_frames=(self.epochs + 1) * self.max_steps * cfg.env.num_envs,
            frame_skip=1,
            optim_steps_per_batch=cfg.collector.updates_per_epoch,
            loss_module=self.losses.sac,
            optimization_stepper=self.stepper,
            logger=None,
            progress_bar=False,
            save_trainer_interval=math.inf,
            log_interval=math.inf,
            # the Trainer would keep every epoch's losses in memory for ever; LossLogger writes them out instead
            auto_log_optim_steps=False,
        )
        self.replay_hook = EpisodeReplayTrainer(
            self.replay, batch_size=cfg.replay.batch_size, store_after_update=cfg.fidelity == "reference"
        )
        self.trainer.register_op("batch_process", self.recipe.batch_process)
        self.trainer.register_op("batch_process", self.replay_hook.extend)
        self.trainer.register_op("process_optim_batch", self.replay_hook.sample)
        self.statistics = hooks.EpisodeStatistics(
            self.state,
            self.results,
            vocabulary=self.vocabulary,
            exceptions=self.exceptions,
            window=cfg.eval.rolling_window,
        )
        self.loss_logger = hooks.LossLogger(
            self.state, self.results, self.statistics, self.logger, every=cfg.logger.scalar_every or self.epochs
        )
        e = cfg.eval
        self.evaluation = hooks.EvaluationHook(
            self.state,
            self.evaluator,
            self.statistics,
            test_every=e.test_every,
            sweep_every=e.sweep_every,
            sweep_max_goals=e.sweep_max_goals,
            strip_every=cfg.logger.strip_every if self.logger else 0,
            strip_writer=self._write_strip,
        )
        self.checkpoints = hooks.CheckpointHook(self.state, self.checkpointer, self.gather_state)
        if cfg.env.num_envs > 1:
            # every epoch starts each worker afresh: the episodes in flight when the epoch's whole episodes are in
            # are dropped (never stored), so only the workers' random states carry over to the next epoch
            self.trainer.register_op("post_steps", self.collector.reset)
        self.progress = hooks.ProgressHook(
            self.state,
            self.trainer,
            self.statistics,
            progress_bar=cfg.logger.progress_bar,
            epoch_end=[self.evaluation, self.loss_logger.after_epoch, self.checkpoints],
        )
        for hook in (self.statistics, self.loss_logger, self.evaluation, self.checkpoints, self.progress):
            hook.register(self.trainer)

    # ------------------------------------------------------------------------------------------ checkpoints
    def gather_state(self) -> dict[str, Any]:
        """Everything needed to continue the run exactly: models, optimisers, replay, every RNG, counters."""
        replay = self.replay_hook.state_dict()
        state = {
            **self.recipe.model_state(self.agent),
            "sac": self.losses.sac.state_dict(),
            "stepper": self.stepper.state_dict(),
            "replay": replay["replay_buffer"],
            "replay_pending": replay["pending"],
            "rng": capture_rng_state(),
            "statistics": self.statistics.state_dict(),
            "loss_logger": self.loss_logger.state_dict(),
            "evaluation": self.evaluation.state_dict(),
            # the Trainer's frame count (its stop criterion); its private optimisation counter is used by nothing
            # of the run's (the stepper counts updates), so a resume does not restore it
            "trainer": {"collected_frames": self.trainer.collected_frames},
            "epoch": self.state.epoch,
            # the float results depend on it (about 1e-5 relative from epoch 2 on CPU): recorded, checked on resume
            "threads": torch.get_num_threads(),
        }
        if isinstance(self.train_env, ParallelEnv):
            state["train_envs"] = list(self.train_env.rng_state())  # one per worker, in worker order
        else:
            state["train_env"] = self.train_env.rng_state()
        return state

    def _restore_worker_rng(self, state: Mapping[str, Any]) -> None:
        saved = state.get("train_envs")
        if not isinstance(saved, list) or len(saved) != self.train_env.num_workers:
            raise CheckpointError(
                f"checkpoint holds no random state for each of the {self.train_env.num_workers} training "
                "environments (it was written by an older version, which could not resume several envs exactly)"
            )
        for index, worker_state in enumerate(saved):
            self.train_env[index].set_rng_state(worker_state, rewind_to_last_reset=True)

    def _restore(self, s: Mapping[str, Any]) -> None:
        try:
            self.recipe.load_model_state(self.agent, s)
            self.losses.sac.load_state_dict(s["sac"])
            self.stepper.load_state_dict(s["stepper"])
            self.replay_hook.load_state_dict({"replay_buffer": s["replay"], "pending": s.get("replay_pending")})
            self.statistics.load_state_dict(s["statistics"])
            self.loss_logger.load_state_dict(s["loss_logger"])
            self.evaluation.load_state_dict(s["evaluation"])
        except (KeyError, RuntimeError, ValueError) as err:
            raise CheckpointError(f"checkpoint does not match this run's models or buffers: {err}") from err
        saved_threads = s.get("threads")
        if saved_threads is not None and saved_threads != torch.get_num_threads():
            warnings.warn(
                f"resuming a run written with {saved_threads} torch threads on {torch.get_num_threads()}: the run "
                "goes on correctly, but its numbers will not equal an uninterrupted run's (set threads= to match)",
                stacklevel=3,
            )
        self.trainer.collected_frames = s["trainer"]["collected_frames"]
        self.state.epoch = int(s["epoch"])
        self.results.truncate(self.state.epoch)
        restore_rng_state(s["rng"])

    # ------------------------------------------------------------------------------------------ running
    def _write_strip(self, epoch: int) -> None:
        image = behaviour_strip(self.evaluator.envs["train"], self.agent.policy, max_steps=self.max_steps)
        self.logger.experiment.add_image("behaviour/strip", image, global_step=epoch, dataformats="HWC")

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
            if self.logger is not None:
                self.logger.experiment.flush()
        finally:
            self._lock.release()
