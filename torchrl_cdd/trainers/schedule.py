"""The epoch schedule of a run: which hook does what around each epoch, built from the run's config.

On the Trainer's stages (:class:`~torchrl.trainers.Trainer`): ``pre_steps_log`` records the collected episodes
(:class:`~torchrl_cdd.trainers.hooks.EpisodeStatistics`), ``post_optim_complete_log`` gathers the update's metrics
(:class:`~torchrl_cdd.trainers.hooks.LossLogger`), and ``post_steps`` runs, in this order, the epoch count, the
evaluation (generalisation test every 50 epochs, sweeps, the behaviour video), the log flush, the checkpoint, then the
progress bar and the stop request (:class:`~torchrl_cdd.trainers.hooks.ProgressHook`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from torch import nn
from torchrl.collectors import Collector
from torchrl.record.loggers import CSVLogger, Logger
from torchrl.trainers import Trainer

from torchrl_cdd.devices import parse_device
from torchrl_cdd.envs import CDDEnv
from torchrl_cdd.language import ExceptionMap, Vocabulary
from torchrl_cdd.optimization import DelayedActorStepper
from torchrl_cdd.trainers import hooks
from torchrl_cdd.trainers.builders import make_env, make_trainer
from torchrl_cdd.trainers.checkpoint import Checkpointer
from torchrl_cdd.trainers.config import TrainConfig
from torchrl_cdd.trainers.evaluation import Evaluator
from torchrl_cdd.trainers.film import film_episode, film_strip
from torchrl_cdd.trainers.recipes import Agent, Losses, Recipe
from torchrl_cdd.trainers.replay import EpisodeReplayBuffer, EpisodeReplayTrainer
from torchrl_cdd.trainers.results import ResultsWriter
from torchrl_cdd.trainers.tensorboard import ResumableTensorboardLogger
from torchrl_cdd.trainers.video_file import tensorboard_video_supported

__all__ = ["EpochSchedule", "make_evaluator", "BEHAVIOUR_FPS"]

#: frames per second of the dashboard's behaviour video (one frame per agent step)
BEHAVIOUR_FPS = 4


def make_evaluator(
    config: TrainConfig, policy: nn.Module, *, vocabulary: Vocabulary, exceptions: ExceptionMap
) -> Evaluator:
    """The run's :class:`~torchrl_cdd.trainers.evaluation.Evaluator`: one environment per split, seeded apart from
    the training environment (``seed + 1000`` for the learned goals, ``seed + 2000`` for the unlearned)."""
    kwargs, seed, device = config.env_kwargs(), config.seed, parse_device(config.device)

    def make_split_env(split: str) -> CDDEnv:
        return make_env(split=split, seed=seed + (1000 if split == "train" else 2000), device=device, **kwargs)

    return Evaluator(
        make_split_env,
        policy,
        vocabulary=vocabulary,
        is_exception=exceptions.is_exception,
        max_steps=config.env.max_steps,
    )


@dataclass
class EpochSchedule:
    """The run's Trainer and hooks, built and registered by :meth:`build`."""

    trainer: Trainer
    logger: Logger | None
    results: ResultsWriter
    replay_hook: EpisodeReplayTrainer
    state: hooks.RunState
    statistics: hooks.EpisodeStatistics
    loss_logger: hooks.LossLogger
    evaluation: hooks.EvaluationHook
    checkpoints: hooks.CheckpointHook
    progress: hooks.ProgressHook

    @classmethod
    def build(
        cls,
        config: TrainConfig,
        run_dir: Path,
        *,
        collector: Collector,
        recipe: Recipe,
        agent: Agent,
        losses: Losses,
        stepper: DelayedActorStepper,
        replay: EpisodeReplayBuffer,
        task: tuple[Vocabulary, ExceptionMap],
        checkpointer: Checkpointer,
        gather: Callable[[], dict[str, Any]],
        resumed_epoch: int | None,
    ) -> EpochSchedule:
        """The Trainer, logger, results and replay ops (:func:`_trainer_with_replay`), then every hook on its stage,
        the epoch schedule last (see the module docstring)."""
        trainer, logger, results, replay_hook = _trainer_with_replay(
            config,
            run_dir,
            collector=collector,
            recipe=recipe,
            losses=losses,
            stepper=stepper,
            replay=replay,
            resumed_epoch=resumed_epoch,
        )
        state = hooks.RunState(epochs=config.epochs)
        vocabulary, exceptions = task
        policy = agent.policy
        evaluator = make_evaluator(config, policy, vocabulary=vocabulary, exceptions=exceptions)

        window, every = config.eval.rolling_window, config.logger.scalar_every or config.epochs
        statistics = hooks.EpisodeStatistics(
            state, results, vocabulary=vocabulary, exceptions=exceptions, window=window
        )
        loss_logger = hooks.LossLogger(state, results, statistics, logger, every=every)
        e = config.eval
        evaluation = hooks.EvaluationHook(
            state,
            evaluator,
            statistics,
            test_every=e.test_every,
            sweep_every=e.sweep_every,
            sweep_max_goals=e.sweep_max_goals,
            strip_every=config.logger.strip_every if logger is not None else 0,
            strip_writer=partial(_write_behaviour, evaluator, policy, logger, config.env.max_steps),
        )
        checkpoints = hooks.CheckpointHook(state, checkpointer, gather)
        epoch_end = [evaluation, loss_logger.after_epoch, checkpoints]
        progress = hooks.ProgressHook(
            state, trainer, statistics, epoch_end=epoch_end, progress_bar=config.logger.progress_bar
        )
        for hook in (statistics, loss_logger, evaluation, checkpoints, progress):
            hook.register(trainer)
        return cls(
            trainer, logger, results, replay_hook, state, statistics, loss_logger, evaluation, checkpoints, progress
        )


def _trainer_with_replay(
    config: TrainConfig,
    run_dir: Path,
    *,
    collector: Collector,
    recipe: Recipe,
    losses: Losses,
    stepper: DelayedActorStepper,
    replay: EpisodeReplayBuffer,
    resumed_epoch: int | None,
) -> tuple[Trainer, Logger | None, ResultsWriter, EpisodeReplayTrainer]:
    """The Trainer, the logger, the results files and the replay hook, with the batch and replay ops registered."""
    logger = None
    if config.logger.backend == "tensorboard":
        purge = None if resumed_epoch is None else resumed_epoch + 1
        logger = ResumableTensorboardLogger(exp_name="tb", log_dir=str(run_dir), purge_step=purge)
    elif config.logger.backend == "csv":
        # TorchRL's CSVLogger: one CSV file per tag under <run>/csv/scalars/, videos as .pt tensors under
        # <run>/csv/videos/; it appends, so after a resume the epochs since the checkpoint appear twice there
        # (scalars.csv, which every run writes, is truncated to the checkpoint instead)
        logger = CSVLogger(exp_name="csv", log_dir=str(run_dir))
    results = ResultsWriter(run_dir)
    trainer = make_trainer(
        collector,
        losses.sac,
        stepper,
        epochs=config.epochs,
        frames_per_epoch=config.env.max_steps * config.env.num_envs,
        updates_per_epoch=config.collector.updates_per_epoch,
    )
    store_after_update = config.flags().store_after_update
    replay_hook = EpisodeReplayTrainer(
        replay, batch_size=config.replay.batch_size, store_after_update=store_after_update
    )
    hooks.CollectionTimer().register(trainer)  # the first batch_process op: it stops the collection's clock
    trainer.register_op("batch_process", recipe.batch_process)
    trainer.register_op("batch_process", replay_hook.extend)
    trainer.register_op("process_optim_batch", replay_hook.sample)
    if config.env.num_envs > 1:
        trainer.register_op("post_steps", collector.reset)
    return trainer, logger, results, replay_hook


def _write_behaviour(evaluator: Evaluator, policy: nn.Module, logger: Logger, max_steps: int, epoch: int) -> None:
    """One filmed episode on a learned goal (:func:`~torchrl_cdd.trainers.film.film_episode`): a TensorBoard video,
    ``behaviour/video``, through TorchRL's ``log_video`` where TensorBoard can encode one (moviepy 1.x,
    :func:`~torchrl_cdd.trainers.video_file.tensorboard_video_supported`), else the same frames as an image strip,
    ``behaviour/strip``."""
    film = film_episode(evaluator.envs["train"], policy, max_steps=max_steps)
    if isinstance(logger, CSVLogger) or tensorboard_video_supported():
        logger.log_video("behaviour/video", film.video, step=epoch, fps=BEHAVIOUR_FPS)
    else:
        logger.experiment.add_image("behaviour/strip", film_strip(film), global_step=epoch, dataformats="HWC")
