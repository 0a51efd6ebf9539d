"""The paper's world and task: the PyBullet arena, the success rules, and the TorchRL / gymnasium envs.

The gymnasium id ``"torchrl_cdd/CDD-v0"`` (:class:`CDDGymEnv`) is registered by ``import torchrl_cdd``
(:mod:`torchrl_cdd.registration`).
"""

from torchrl_cdd.envs.arena_settings import ArenaPhysics, CameraSettings
from torchrl_cdd.envs.cdd_env import CDDEnv
from torchrl_cdd.envs.core import CDDCore, validate_action
from torchrl_cdd.envs.gym import GYM_ID, CDDGymEnv
from torchrl_cdd.envs.measurements import ObjectMeasurement, RobotMeasurement, StepMeasurements
from torchrl_cdd.envs.rules import RuleThresholds, RuleTracker, StepOutcome, rules_step, win_reward
from torchrl_cdd.envs.task import EpisodeTask, sample_task

__all__ = [
    "ArenaPhysics",
    "CameraSettings",
    "CDDEnv",
    "CDDGymEnv",
    "CDDCore",
    "GYM_ID",
    "EpisodeTask",
    "ObjectMeasurement",
    "RobotMeasurement",
    "RuleThresholds",
    "RuleTracker",
    "StepMeasurements",
    "StepOutcome",
    "rules_step",
    "sample_task",
    "validate_action",
    "win_reward",
]
