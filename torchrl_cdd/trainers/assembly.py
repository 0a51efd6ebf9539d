"""A run's parts, built from its config: the replay (:func:`make_run_replay`), the training environments and
their collector (:func:`make_training_collection`), and around the epoch the logger, the results files, the
evaluator, the Trainer and the :class:`~torchrl_cdd.trainers.epoch.TrainingEpoch` on its stages
(:func:`build_epoch`)."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import torch
from torch import nn
from torchrl.collectors import Collector
from torchrl.record.loggers import CSVLogger, Logger

from torchrl_cdd.devices import parse_device
from torchrl_cdd.envs import CDDEnv
from torchrl_cdd.language import ExceptionMap, Task, Vocabulary
from torchrl_cdd.optimization import DelayedActorStepper
from torchrl_cdd.playback.film import film_episode
from torchrl_cdd.trainers.builders import make_collector, make_env, make_trainer
from torchrl_cdd.trainers.checkpoint import Checkpointer
from torchrl_cdd.trainers.clocks import EpochClocks, EpochCounter
from torchrl_cdd.trainers.collection import TrainingEnvs
from torchrl_cdd.trainers.config import TrainConfig
from torchrl_cdd.trainers.epoch import TrainingEpoch
from torchrl_cdd.trainers.evaluation import Evaluator, PeriodicEvaluation, split_env_seed
from torchrl_cdd.trainers.hindsight import FeedbackHindsight
from torchrl_cdd.trainers.metrics import LossLogger
from torchrl_cdd.trainers.progress import Progress, StopRequest
from torchrl_cdd.trainers.recipes import Agent, Losses, Recipe
from torchrl_cdd.trainers.replay import EpisodeReplayBuffer, EpisodeReplayTrainer, make_replay_buffer
from torchrl_cdd.trainers.results import ResultsWriter
from torchrl_cdd.trainers.statistics import EpisodeStatistics
from torchrl_cdd.trainers.tensorboard import ResumableTensorboardLogger

__all__ = [
    "build_epoch",
    "make_evaluator",
    "make_logger",
    "make_run_replay",
    "make_training_collection",
    "BEHAVIOUR_FPS",
]

#: frames per second of the dashboard's behaviour video (one frame per agent step)
BEHAVIOUR_FPS = 4


def make_run_replay(config: TrainConfig, task: Task, device: torch.device) -> EpisodeReplayBuffer:
    """The run's episode replay (``replay.*``), seeded ``seed + 1``, on the update's device (the collector hands
    over its episodes there), with the feedback-voice hindsight where ``replay.hindsight`` > 0."""
    r = config.replay
    replay = make_replay_buffer(
        capacity=r.capacity,
        max_steps=config.env.max_steps,
        batch_size=r.batch_size,
        seed=config.seed + 1,
        device=device,
    )
    if r.hindsight > 0:
        replay.append_transform(FeedbackHindsight(task.vocabulary, probability=r.hindsight, exceptions=task.exceptions))
    return replay


def make_training_collection(
    config: TrainConfig, recipe: Recipe, agent: Agent, *, device: torch.device
) -> tuple[TrainingEnvs, Collector]:
    """The training environment(s) and the collector acting with the recipe's policy (the environments' part
    resets it when a resume rewinds them: :class:`~torchrl_cdd.trainers.collection.TrainingEnvs`)."""
    envs = TrainingEnvs(config, device=device)
    policy, compile_policy = recipe.collector_policy(agent, config)
    collector = make_collector(
        envs.env,
        policy,
        num_envs=config.env.num_envs,
        max_steps=config.env.max_steps,
        device=device,
        compile_policy=compile_policy,
        postproc=recipe.batch_process,
    )
    envs.collector = collector
    return envs, collector


def make_evaluator(
    config: TrainConfig, policy: nn.Module, *, vocabulary: Vocabulary, exceptions: ExceptionMap
) -> Evaluator:
    """The run's :class:`~torchrl_cdd.trainers.evaluation.Evaluator`: one environment per split, seeded apart from
    the training environment (:func:`~torchrl_cdd.trainers.evaluation.split_env_seed`)."""
    kwargs, seed, device = config.env_kwargs(), config.seed, parse_device(config.device)

    def make_split_env(split: str) -> CDDEnv:
        return make_env(split=split, seed=split_env_seed(seed, split), device=device, **kwargs)

    return Evaluator(
        make_split_env,
        policy,
        vocabulary=vocabulary,
        is_exception=exceptions.is_exception,
        max_steps=config.env.max_steps,
        seed=seed,
    )


def make_logger(config: TrainConfig, run_dir: Path, *, purge_step: int | None) -> Logger | None:
    """TensorBoard (on a resume, its events from ``purge_step`` on dropped: those a stopped launch logged after the
    checkpoint), TorchRL's CSV logger, or none."""
    if config.logger.backend == "tensorboard":
        return ResumableTensorboardLogger(exp_name="tb", log_dir=str(run_dir), purge_step=purge_step)
    if config.logger.backend == "csv":
        # TorchRL's CSVLogger: one CSV file per tag under <run>/csv/scalars/, videos as .pt tensors under
        # <run>/csv/videos/; it appends, so after a resume the epochs since the checkpoint appear twice there
        # (scalars.csv, which every run writes, is truncated to the checkpoint instead)
        return CSVLogger(exp_name="csv", log_dir=str(run_dir))
    return None


def build_epoch(
    config: TrainConfig,
    run_dir: Path,
    *,
    collector: Collector,
    agent: Agent,
    losses: Losses,
    stepper: DelayedActorStepper,
    replay: EpisodeReplayBuffer,
    task: Task,
    checkpointer: Checkpointer,
    purge_step: int | None,
) -> tuple[TrainingEpoch, Logger | None, ResultsWriter]:
    """The run's epoch on TorchRL's Trainer (registered), its logger and its results files."""
    logger = make_logger(config, run_dir, purge_step=purge_step)
    results = ResultsWriter(run_dir)
    trainer = make_trainer(
        collector,
        losses.sac,
        stepper,
        epochs=config.epochs,
        frames_per_epoch=config.env.max_steps * config.env.num_envs,
        updates_per_epoch=config.collector.updates_per_epoch,
    )
    lg = config.logger
    clocks = EpochClocks.of(
        test_every=config.eval.test_every,
        sweep_every=config.eval.sweep_every,
        unlearned_every=config.eval.unlearned_every,
        strip_every=lg.strip_every if logger is not None else 0,
        log_every=lg.scalar_every,
        checkpoint_every=config.checkpoint.every,
    )
    statistics = EpisodeStatistics(
        results, vocabulary=task.vocabulary, exceptions=task.exceptions, window=config.eval.rolling_window
    )
    progress = Progress(config.epochs, statistics, progress_bar=lg.progress_bar)
    evaluation = _periodic_evaluation(
        config, agent.policy, statistics, clocks, stop=progress.stop, task=task, logger=logger
    )
    epoch = TrainingEpoch(
        counter=EpochCounter(epochs=config.epochs),
        clocks=clocks,
        replay=EpisodeReplayTrainer(
            replay,
            batch_size=config.replay.batch_size,
            store_after_update=config.flags().store_after_update,
        ),
        statistics=statistics,
        evaluation=evaluation,
        metrics=LossLogger(results, statistics, logger),
        checkpointer=checkpointer,
        progress_display=progress,
    )
    if config.env.num_envs > 1:  # between epochs, restart every training environment (their episodes end apart)
        trainer.register_op("post_steps", collector.reset)
    epoch.register(trainer)
    return epoch, logger, results


def _periodic_evaluation(
    config: TrainConfig,
    policy: nn.Module,
    statistics: EpisodeStatistics,
    clocks: EpochClocks,
    *,
    stop: StopRequest,
    task: Task,
    logger: Logger | None,
) -> PeriodicEvaluation:
    """The evaluate step: the run's evaluator on the test, sweep and strip clocks; a ``stop`` interrupts a sweep."""
    evaluator = make_evaluator(config, policy, vocabulary=task.vocabulary, exceptions=task.exceptions)
    return PeriodicEvaluation(
        evaluator,
        statistics,
        clocks=clocks,
        epochs=config.epochs,
        stop=stop,
        sweep_max_goals=config.eval.sweep_max_goals,
        strip_writer=partial(_write_behaviour, evaluator, policy, logger, config.env.max_steps),
    )


def _write_behaviour(evaluator: Evaluator, policy: nn.Module, logger: Logger, max_steps: int, epoch: int) -> None:
    """One filmed episode on a learned goal (:func:`~torchrl_cdd.playback.film.film_episode`), ``behaviour/video``:
    in TensorBoard a looping GIF that shows each frame 1 / :data:`BEHAVIOUR_FPS` s
    (:meth:`~torchrl_cdd.trainers.tensorboard.ResumableTensorboardLogger.log_gif`); with TorchRL's CSV logger, its
    ``log_video``."""
    film = film_episode(evaluator.envs["train"], policy, max_steps=max_steps)
    if isinstance(logger, ResumableTensorboardLogger):
        logger.log_gif("behaviour/video", film.frames, step=epoch, fps=BEHAVIOUR_FPS)
    else:
        logger.log_video("behaviour/video", film.video, step=epoch, fps=BEHAVIOUR_FPS)
