"""What the arena measures after each agent step: the inputs of the success rules.

These are plain frozen dataclasses so that :mod:`torchrl_cdd.envs.rules` stays a set of pure functions that tests
can drive by hand, without PyBullet (reference_code.rst §1.10 lists every quantity).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ObjectMeasurement", "RobotMeasurement", "StepMeasurements"]


@dataclass(frozen=True)
class ObjectMeasurement:
    """One object's relation to the robot over one agent step (reference_code.rst §1.10).

    Attributes:
        colour, shape: the object's identity (indices into ``language.COLOURS`` / ``language.SHAPES``).
        angle: signed angle (radians) at the *end* of the step between the robot's heading (body x axis) and the
            2-D vector from the robot to the object; positive means the object is to the robot's left.
        distance: 2-D distance between the robot's and the object's base centres at the end of the step.
        touching: any of the 16 touch sensors touched this object during the step.
        touching_body: any of the 6 body sensors touched this object during the step.
        movement_forward: the object's 2-D displacement during the step projected onto the robot's heading at the
            *start* of the step.
        movement_left: the same displacement projected onto the robot's left vector at the start of the step.
    """

    colour: int
    shape: int
    angle: float
    distance: float
    touching: bool
    touching_body: bool
    movement_forward: float
    movement_left: float


@dataclass(frozen=True)
class RobotMeasurement:
    """The robot's own state at the end of a step (reference_code.rst §1.10).

    Attributes:
        hand_height: world z of the centre of the hand's rear touch slab (the hand-centre height).
        left_wheel_speed, right_wheel_speed: wheel speeds recovered from the base velocity at the end of the step,
            in the action's units (abs(speed) <= 10).
        yaw_speed: the arm's yaw (joint 1) angular speed at the end of the step, rad/s.
    """

    hand_height: float
    left_wheel_speed: float
    right_wheel_speed: float
    yaw_speed: float


@dataclass(frozen=True)
class StepMeasurements:
    """Everything the rules need about one agent step."""

    robot: RobotMeasurement
    objects: tuple[ObjectMeasurement, ...]
