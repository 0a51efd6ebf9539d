"""Training: the typed config, recipes, builders, episode replay, the optimisation stepper, one epoch
(:mod:`~torchrl_cdd.trainers.epoch`), evaluation, checkpoints and a trained agent loaded from them
(:func:`~torchrl_cdd.trainers.trained_agent.load_agent`). Episodes are played and filmed by
:mod:`torchrl_cdd.playback`, which the trainers use and which does not import them."""

from torchrl_cdd.losses import CDDLosses as CDDLosses  # documented with torchrl_cdd.losses
from torchrl_cdd.modules import CDDAgent as CDDAgent  # documented with torchrl_cdd.modules
from torchrl_cdd.playback.episode import run_episode
from torchrl_cdd.trainers.builders import (
    make_agent,
    make_collector,
    make_env,
    make_env_factory,
    make_losses,
    make_optimizers,
)
from torchrl_cdd.trainers.checkpoint import (
    Checkpointer,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
    seed_everything,
)
from torchrl_cdd.trainers.config import ConfigError, TrainConfig
from torchrl_cdd.trainers.evaluation import Evaluator
from torchrl_cdd.trainers.recipes import RECIPES, CDDRecipe, Recipe, SACGRURecipe
from torchrl_cdd.trainers.replay import EpisodeReplayBuffer, EpisodeSampler, make_replay_buffer
from torchrl_cdd.trainers.results import EpisodeRecord, ResultsWriter
from torchrl_cdd.trainers.run import CDDTrainingRun
from torchrl_cdd.trainers.stepper import CDDOptimizationStepper

__all__ = [
    "TrainConfig",
    "ConfigError",
    "Checkpointer",
    "Recipe",
    "CDDRecipe",
    "SACGRURecipe",
    "RECIPES",
    "CDDOptimizationStepper",
    "CDDTrainingRun",
    "CheckpointError",
    "EpisodeRecord",
    "EpisodeReplayBuffer",
    "EpisodeSampler",
    "Evaluator",
    "ResultsWriter",
    "load_checkpoint",
    "make_agent",
    "make_collector",
    "make_env",
    "make_env_factory",
    "make_losses",
    "make_optimizers",
    "make_replay_buffer",
    "run_episode",
    "save_checkpoint",
    "seed_everything",
]
