"""The arena's settings in two dataclasses: its physics and the robot's drive (:class:`ArenaPhysics`), and the
agent's camera (:class:`CameraSettings`). The defaults are the reference's (reference_code.rst §1.1, §1.4, §1.7)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from torchrl_cdd.envs import urdf

__all__ = ["ArenaPhysics", "CameraSettings"]


def _positive_int(owner: str, name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{owner}: {name} must be a positive int, got {value!r}")


@dataclass(frozen=True)
class ArenaPhysics:
    """PyBullet's settings and the robot's drive.

    Attributes:
        n_substeps: physics substeps per agent step (reference ``steps_per_step = 20``). Not called
            ``frame_skip`` on purpose (TorchRL would wrap an env carrying that name).
        time_step: physics time step in seconds (0.005).
        solver_iterations: ``numSolverIterations`` (1).
        gravity: gravity along z (-9.8).
        floor_height: z of the floor's top surface (1.0, reference_code.rst §1.2).
        object_linear_damping, object_angular_damping: the objects' damping (1 and 100).
        max_wheel_speed: wheel speed at action ±1 (10); top speed is 1 unit per agent step.
        angular_scaler: yaw rate = (right − left)·``angular_scaler`` (0.4).
        max_joint_speed: arm joint speed at action ±1 and the speed clamp (8 rad/s).
        joint_force: velocity-motor force of the arm joints (30000).
    """

    n_substeps: int = 20
    time_step: float = 0.005
    solver_iterations: int = 1
    gravity: float = -9.8
    floor_height: float = 1.0
    object_linear_damping: float = 1.0
    object_angular_damping: float = 100.0
    max_wheel_speed: float = 10.0
    angular_scaler: float = 0.4
    max_joint_speed: float = urdf.JOINT_MAX_SPEED
    joint_force: float = 30000.0

    def __post_init__(self) -> None:
        _positive_int("ArenaPhysics", "n_substeps", self.n_substeps)
        _positive_int("ArenaPhysics", "solver_iterations", self.solver_iterations)
        if not self.time_step > 0:
            raise ValueError(f"ArenaPhysics: time_step must be > 0, got {self.time_step!r}")


@dataclass(frozen=True)
class CameraSettings:
    """The agent's camera at the centre of the body's front face.

    Attributes:
        image_size: side of the agent's square image (16).
        fov: vertical and horizontal field of view in degrees (90).
        eye_offset: the eye's distance ahead of the body centre along the heading (0.1).
        far: far plane from the eye (9); it also normalises linear depth.
        supersample: render at ``image_size·supersample`` and average blocks (2, as the reference rendered 32 × 32
            and resized to 16 × 16).

    The near plane and the depth channel are fidelity flags, not settings (:doc:`/differences`):
    ``reference_near_plane`` (0.91 from the eye, else 0.92, so that the near plane, 1.02 ahead of the body centre,
    lies beyond every part of the robot's own front yet before the front touch slab's face at 1.03 where a touching
    object starts) and ``zbuffer_depth`` (the raw z-buffer, min-max normalised per image, else metric depth / far).
    """

    image_size: int = 16
    fov: float = 90.0
    eye_offset: float = 0.1
    far: float = 9.0
    supersample: int = 2

    def __post_init__(self) -> None:
        _positive_int("CameraSettings", "image_size", self.image_size)
        _positive_int("CameraSettings", "supersample", self.supersample)
        if not (isinstance(self.far, (int, float)) and 0 < self.far < math.inf):
            raise ValueError(f"CameraSettings: far must be a finite positive number, got {self.far!r}")
        if not 0 < self.fov < 180:
            raise ValueError(f"CameraSettings: fov must be in (0, 180) degrees, got {self.fov!r}")
