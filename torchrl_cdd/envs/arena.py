"""The PyBullet world of the paper: a truck-crane robot, five shapes in six colours, a floor (reference_code.rst §1).

:class:`Arena` owns one PyBullet client (``p.DIRECT`` unless ``gui=True``), so several arenas live side by side in
one process or in worker processes. It has no randomness of its own: the environment decides what goes where.
It imports neither torch nor torchrl.

One agent step (:meth:`Arena.step`, reference_code.rst §1.4) runs ``n_substeps`` = 20 physics substeps of ``time_step`` =
0.005 s. The base is kinematic: at each substep its velocity is reset from wheel speeds interpolated linearly from
the measured ones to the commanded ones. The two arm joints run under velocity control, their targets interpolated
the same way, clamped to ±8 rad/s and, when a joint is past a software limit, to a restoring speed. That clamp runs
at *every* substep (the reference overwrote only planned substeps 1 and 2, its quirk #4); by default each target is
also capped so that it would not carry the joint across a limit within the substep (``stop_at_limits``), which
keeps the overshoot below about 0.02 rad instead of the reference's 0.04.

Sensors (read them after :meth:`reset` or :meth:`step`):

* :meth:`Arena.vision`: float32 (4, 16, 16), R, G, B and depth in [0, 1] (reference_code.rst §1.7): the eye sits 0.1 ahead
  of the body centre, inside the body, looking along the heading with a 90° × 90° field of view; near plane 0.92
  (1.02 ahead of the centre), far plane 9. Every part of the robot's own front lies behind the near plane, and the
  camera lens is drawn *on* the front face, so nothing opaque sits in front of the eye: the reference's possible
  occlusion by its black ``camera_1`` disc, whose front cap stood 0.95 ahead of the eye (quirk #16), cannot
  happen. The arm and hand come into view when lowered, as in the paper's vision figure. The image is rendered at
  twice the size with PyBullet's tiny renderer and averaged over 2×2 blocks, as the reference resized 32 → 16.

  Depth (without the flag ``zbuffer_depth``) is the metric distance along the view axis divided by the far plane:
  about 0.1 at the near plane, 1 at the far plane and beyond (sky). The same distance gives the same value in every
  image. With the flag (``fidelity="reference"``) it is the reference's instead: the raw non-linear z-buffer,
  min-max normalised per image (left unchanged when the image is constant).

  The tiny renderer can stall on a face that lies almost exactly in the plane of the eye (parallel to the image
  and within ~1e-4 of it). The robot is built so that none of its faces comes near that plane, whatever the arm
  does; an object's flat facet could only get there while it stands beside the body, aligned to ~1e-4 in both
  angle and distance, which is the same (negligible) risk the reference ran.
* :meth:`Arena.touch`: float32 (16,), body 6, arm 4, hand 6 (reference_code.rst §1.8). Per sensor, the fraction of the step's
  substeps in contact with each task object is summed over the objects, then squashed by
  (tanh(10·(x − 0.5)) + 1)/2 (``touch_squash=True``, the reference's ``tanh_touch``). With ``touch_squash=False``
  the sum is clipped to 1 (only reachable when both objects touch the same slab).
  Contacts come from ONE ``getContactPoints(robot, object)`` per object per substep. The robot's fixed parts are
  merged into the links that move them (see :mod:`torchrl_cdd.envs.urdf`), so the slabs are collision boxes of
  the body and of the pitch link rather than links of their own; all of a step's contact points are bucketed at
  once (NumPy) by the slab box that holds them, in their link's frame at their substep.
* :meth:`Arena.proprioception`: float32 (4,), [yaw, pitch, yaw speed, pitch speed] (reference_code.rst §1.9): angles
  normalised by the software limits, (angle - min)/(max - min), speeds as (speed + 8)/16. Not clipped.

:meth:`Arena.step` returns :class:`~torchrl_cdd.envs.measurements.StepMeasurements`, the inputs of the success rules
(reference_code.rst §1.10).

World: a static 200 × 200 × 1 floor slab with its top at z = 1 and no walls (reference_code.rst §1.2); gravity -9.8, one
solver iteration, PyBullet's default friction (§1.1). Objects: two copies of each shape are preloaded. Idle copies are parked far away, static (mass 0) and invisible
(alpha 0), so they cost neither physics nor rendering time. :meth:`Arena.reset` teleports the two task objects
into place, gives them their mass back and colours them (fast resets, reference_code.rst §1.2).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from torchrl_cdd.envs import urdf
from torchrl_cdd.envs.actions import validate_action
from torchrl_cdd.envs.arena_settings import ArenaPhysics, CameraSettings
from torchrl_cdd.envs.measurements import ObjectMeasurement, RobotMeasurement, StepMeasurements
from torchrl_cdd.envs.quiet_pybullet import import_pybullet
from torchrl_cdd.fidelity import Fidelity, FidelityFlags, fidelity_flags
from torchrl_cdd.language import COLOUR_RGBA, COLOURS, SHAPES

p = import_pybullet()  # PyBullet without its build-time banner on standard output

__all__ = ["Arena", "gaussian_prefilter", "RenderView", "NUM_TOUCH_SENSORS", "IMAGE_CHANNELS"]

RenderView = Literal["shoulder", "agent", "above"]

NUM_TOUCH_SENSORS = len(urdf.SENSOR_NAMES)
IMAGE_CHANNELS = 4
_COPIES_PER_SHAPE = 2
_PARK_Z = -100.0
#: A contact point counts for a slab when it lies within this distance of the slab's box (world units).
_SLAB_TOLERANCE = 0.02
#: The light of a fresh PyBullet client's tiny renderer (z up), which the reference's camera used by passing no light
#: settings (reference_code.rst §1.7). Given explicitly, because PyBullet keeps the last light a call set (e.g. a figure's)
#: for later calls without settings; these values reproduce a fresh client's image bit for bit (tested).
_PYBULLET_DEFAULT_LIGHT: dict[str, Any] = dict(
    lightDirection=[-50.0, 30.0, 100.0], lightAmbientCoeff=0.6, lightDiffuseCoeff=0.35, lightSpecularCoeff=0.05
)
#: Near plane of the agent's camera per fidelity (reference_code.rst §1.7: the reference's 0.91).
#: The wheels' radius (the URDF's) and the motor force that spins them: the spin is cosmetic, the base is kinematic.
WHEEL_RADIUS = 0.4
WHEEL_SPIN_FORCE = 50.0
_REFERENCE_CAMERA_NEAR = 0.91
_IMPROVED_CAMERA_NEAR = 0.92


def gaussian_prefilter(image: np.ndarray, sigma: float) -> np.ndarray:
    """Blur the two leading (image) axes of ``image`` with a Gaussian of std ``sigma`` pixels, mirrored edges.

    This is the anti-aliasing step of ``skimage.transform.resize`` when it shrinks an image by an integer factor
    k (σ = (k − 1)/2, kernel truncated at 4σ, its "reflect" edge mode); its bilinear sampling then averages each
    k×k block for k = 2 (reference_code.rst §1.7: the reference resizes its 32 × 32 × 4 render to 16 × 16 × 4 that way).
    """
    if sigma <= 0:
        return image
    radius = int(4.0 * sigma + 0.5)
    offsets = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (offsets / sigma) ** 2)
    kernel /= kernel.sum()
    out = image.astype(np.float64)
    for axis in (0, 1):
        padded = np.pad(out, [(radius, radius) if a == axis else (0, 0) for a in range(out.ndim)], mode="reflect")
        n = out.shape[axis]
        out = sum(w * np.take(padded, np.arange(i, i + n), axis=axis) for i, w in enumerate(kernel))
    return out.astype(image.dtype)


def _touch_squash(x: np.ndarray) -> np.ndarray:
    """The reference's ``tanh_touch`` squash (reference_code.rst §1.8): (tanh(10·(x − 0.5)) + 1)/2."""
    return (np.tanh(10.0 * (x - 0.5)) + 1.0) / 2.0


def camera_near_plane(camera: CameraSettings, flags: FidelityFlags) -> float:
    """The camera's near plane from the eye (reference_code.rst §1.7; flag ``reference_near_plane``: 0.91, else
    0.92), checked against ``camera``'s far plane."""
    near = _REFERENCE_CAMERA_NEAR if flags.reference_near_plane else _IMPROVED_CAMERA_NEAR
    if not near < camera.far:
        raise ValueError(f"CameraSettings: far ({camera.far!r}) must lie beyond the near plane ({near!r})")
    return near


def joint_speed_targets(
    angles: Sequence[float],
    planned: Sequence[float],
    limits: Sequence[tuple[float, float]],
    *,
    vmax: float,
    dt: float,
    stop_at_limits: bool,
) -> list[float]:
    """The arm joints' speed targets for one substep: the planned speed within ±``vmax``; past a joint limit at
    least the restoring speed back into range; with ``stop_at_limits`` never a speed that would cross a limit within
    the substep (``dt``). See :doc:`/arena` for the joint limits and :doc:`/differences` for ``stop_at_limits``."""
    targets = []
    for angle, plan, (lo, hi) in zip(angles, planned, limits, strict=True):
        target = min(max(plan, -vmax), vmax)
        if angle > hi:
            target = min(target, (hi - angle) * vmax)
        elif angle < lo:
            target = max(target, (lo - angle) * vmax)
        elif stop_at_limits:
            target = min(max(target, (lo - angle) / dt), (hi - angle) / dt)
        targets.append(target)
    return targets


class Arena:
    """The paper's world: one robot, two task objects, a floor, in one PyBullet client (reference_code.rst §1).

    Args:
        physics: PyBullet's settings and the robot's drive (:class:`~torchrl_cdd.envs.arena_settings.ArenaPhysics`,
            the reference's by default).
        camera: the agent's camera (:class:`~torchrl_cdd.envs.arena_settings.CameraSettings`); its near plane and
            depth channel are the fidelity's.
        gui: open a PyBullet GUI window instead of a DIRECT client.
        fidelity: a mode or :class:`~torchrl_cdd.fidelity.FidelityFlags` (:doc:`/differences`): the robot's body
            and the floor (``reference_robot``, ``white_floor``: :func:`~torchrl_cdd.envs.urdf.robot_urdf`), the
            camera's light, resize, depth and near plane (``default_light``, ``gaussian_resize``,
            ``zbuffer_depth``, ``reference_near_plane``: PyBullet's default light, skimage's Gaussian pre-filter of
            σ 0.5 before the 2×2 block mean, the per-image min-max depth, 0.91), and the joints (``joint_overshoot``).
        touch_squash: apply the reference's tanh squash to touch (True, reference_code.rst §1.8).

    Without the flag ``joint_overshoot`` each substep's joint speed target is also capped so that it would not carry
    the joint past a software limit within the substep (:attr:`stop_at_limits`). The reference only restored a joint
    once it was past a limit, so its joints overshot by up to about 0.04 rad.
    """

    def __init__(
        self,
        physics: ArenaPhysics = ArenaPhysics(),
        camera: CameraSettings = CameraSettings(),
        *,
        gui: bool = False,
        fidelity: Fidelity | FidelityFlags = "reference",
        touch_squash: bool = True,
    ) -> None:
        self.fidelity = flags = fidelity_flags(fidelity)
        #: PyBullet's settings and the robot's drive.
        self.physics = physics
        #: The camera's settings.
        self.camera = camera
        #: The camera's near plane from the eye (the fidelity's: :func:`camera_near_plane`).
        self.camera_near = camera_near_plane(camera, flags)
        self.touch_squash = bool(touch_squash)
        #: Whether each substep's joint speed target stops the joint at its limit (the flag ``joint_overshoot`` off).
        self.stop_at_limits = not flags.joint_overshoot
        #: Accumulated seconds per phase ("physics", "contacts", "camera") when ``profile`` is True, measured with
        #: ``profile_clock`` (wall clock by default; ``time.process_time`` gives CPU time, robust to a busy machine).
        self.profile = False
        self.profile_clock = time.perf_counter
        self.timings: dict[str, float] = {"physics": 0.0, "contacts": 0.0, "camera": 0.0}

        self._client = self._connect(gui)
        self._build_world()
        self._projection = self._camera_projection()

        self._objects: list[tuple[int, int]] = []
        self._bodies: list[int] = []
        self._counts = np.zeros((0, NUM_TOUCH_SENSORS), dtype=np.int64)
        self._vision: np.ndarray | None = None
        self._closed = False
        self.reset([], [])

    # ------------------------------------------------------------------------------------------------ settings
    @property
    def n_substeps(self) -> int:
        """Physics substeps per agent step (:attr:`ArenaPhysics.n_substeps`, 20; reference_code.rst §1.4)."""
        return self.physics.n_substeps

    @property
    def time_step(self) -> float:
        """Physics time step in seconds (:attr:`ArenaPhysics.time_step`, 0.005; reference_code.rst §1.4)."""
        return float(self.physics.time_step)

    @property
    def max_wheel_speed(self) -> float:
        """Wheel speed at action ±1 (:attr:`ArenaPhysics.max_wheel_speed`, 10; reference_code.rst §1.4)."""
        return float(self.physics.max_wheel_speed)

    @property
    def angular_scaler(self) -> float:
        """Yaw rate per unit of (right − left) wheel speed (:attr:`ArenaPhysics.angular_scaler`, 0.4; §1.4)."""
        return float(self.physics.angular_scaler)

    @property
    def max_joint_speed(self) -> float:
        """Arm joint speed at action ±1 and the speed clamp (:attr:`ArenaPhysics.max_joint_speed`, 8 rad/s; §1.4)."""
        return float(self.physics.max_joint_speed)

    @property
    def image_size(self) -> int:
        """Side of the agent's square image (:attr:`CameraSettings.image_size`, 16; reference_code.rst §1.7)."""
        return self.camera.image_size

    # ------------------------------------------------------------------------------------------------ set-up
    def _connect(self, gui: bool) -> int:
        """A PyBullet client (its world is built by :meth:`_build_world`)."""
        client = p.connect(p.GUI if gui else p.DIRECT)
        if client < 0:
            raise RuntimeError("could not connect to PyBullet")
        return client

    def _build_world(self) -> None:
        """An empty world with the physics of reference_code.rst §1.1 (gravity, one solver iteration), then the
        floor, the robot and the parked objects.

        :meth:`reset` builds it anew for every episode after the first. A reused world carries something from one
        episode to the next that none of PyBullet's getters shows (poses, velocities, joint states, dynamics and
        contact points all compared equal), and rounds an episode's contacts by the episodes before it: a world
        that had played 26 episodes and a new one, both playing episodes 27 and 28 from the same draws and actions,
        parted in the fourth digit of the proprioception in episode 28. Built anew, an episode's physics depends on its own
        draws and actions only, so a resumed run (whose environment is new) and an evaluation (whatever it
        played before) replay exactly (docs: Training, "Speed", for its cost).
        """
        cid = self._client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, float(self.physics.gravity), physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.time_step,
            numSolverIterations=int(self.physics.solver_iterations),
            numSubSteps=1,
            deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        assets = urdf.asset_directory()
        self._load_floor_and_robot(assets)
        self._preload_objects(assets)
        self._world_is_new = True

    def _load_floor_and_robot(self, assets: Path) -> None:
        """Load the floor (reference_code.rst §1.2) and the robot (§1.3), and find the robot's joints and slabs."""
        cid, flags = self._client, self.fidelity
        floor_height = float(self.physics.floor_height)
        self._floor = p.loadURDF(
            str(assets / urdf.FLOOR_FILES[flags.white_floor]),
            [0.0, 0.0, floor_height],
            useFixedBase=True,
            physicsClientId=cid,
        )
        self._robot_rest_z = floor_height + 1.0 + urdf.SLAB_THICKNESS / 2
        robot_file = assets / urdf.ROBOT_FILES[flags.reference_robot]
        self._robot = p.loadURDF(str(robot_file), [0.0, 0.0, self._robot_rest_z], physicsClientId=cid)
        links = {
            p.getJointInfo(self._robot, j, physicsClientId=cid)[12].decode(): j
            for j in range(p.getNumJoints(self._robot, physicsClientId=cid))
        }
        self._yaw_joint = links["joint_1"]
        self._pitch_joint = links["joint_2"]
        self._arm_joints = [self._yaw_joint, self._pitch_joint]
        self._wheel_joints = [links["left_wheel"], links["right_wheel"]]
        self._locate_slabs(links)
        for j in self._arm_joints:
            p.changeDynamics(self._robot, j, maxJointVelocity=10000.0, physicsClientId=cid)
        # wheels spin freely for show; the base itself is kinematic
        p.setJointMotorControlArray(
            self._robot,
            self._wheel_joints,
            p.VELOCITY_CONTROL,
            targetVelocities=[0.0, 0.0],
            forces=[50.0, 50.0],
            physicsClientId=cid,
        )

    def _locate_slabs(self, links: dict[str, int]) -> None:
        """The touch slabs (reference_code.rst §1.8) as boxes (centre, half size + tolerance) in the frame of the
        link carrying them (-1 = body), for :meth:`_bucket_contacts`."""
        slabs = urdf.sensor_slabs()
        self._slab_link = np.array([-1 if s.link == "body" else links[s.link] for s in slabs], dtype=np.int64)
        self._slab_centre = np.array([s.centre for s in slabs], dtype=np.float64)
        self._slab_half = np.array([s.size for s in slabs], dtype=np.float64) / 2 + _SLAB_TOLERANCE
        self._hand_rear_offset = np.array(self._slab_centre[urdf.SENSOR_NAMES.index(urdf.HAND_REAR_SENSOR)])
        self._n_body_sensors = len(urdf.BODY_SENSORS)

    def _preload_objects(self, assets: Path) -> None:
        """Preload two copies of every shape (reference_code.rst §1.2, §1.5), parked: static, invisible and far
        from everything."""
        cid = self._client
        self._pool: list[list[int]] = []
        self._inertia: dict[int, tuple[float, tuple[float, float, float], tuple[float, float, float]]] = {}
        for shape, name in enumerate(urdf.SHAPE_FILES):
            copies = []
            for copy in range(_COPIES_PER_SHAPE):
                body = p.loadURDF(str(assets / name), self._park_position(shape, copy), physicsClientId=cid)
                info = p.getDynamicsInfo(body, -1, physicsClientId=cid)
                self._inertia[body] = (info[0], tuple(info[2]), tuple(info[3]))
                p.changeDynamics(
                    body,
                    -1,
                    linearDamping=float(self.physics.object_linear_damping),
                    angularDamping=float(self.physics.object_angular_damping),
                    maxJointVelocity=10000.0,
                    physicsClientId=cid,
                )
                self._park(body, shape, copy)
                copies.append(body)
            self._pool.append(copies)

    def _camera_projection(self) -> tuple[float, ...]:
        """The agent's projection matrix: a square frustum of the camera's field of view from its near to its far
        plane (reference_code.rst §1.7)."""
        camera = self.camera
        near, far = self.camera_near, float(camera.far)
        half = math.tan(math.radians(float(camera.fov)) / 2) * near
        return p.computeProjectionMatrix(-half, half, -half, half, near, far, physicsClientId=self._client)

    @staticmethod
    def _park_position(shape: int, copy: int) -> list[float]:
        return [1000.0 + 10.0 * shape, 1000.0 + 10.0 * copy, _PARK_Z]

    def _park(self, body: int, shape: int, copy: int) -> None:
        cid = self._client
        p.changeDynamics(body, -1, mass=0.0, physicsClientId=cid)
        p.resetBasePositionAndOrientation(body, self._park_position(shape, copy), [0, 0, 0, 1], physicsClientId=cid)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        p.changeVisualShape(body, -1, rgbaColor=[1.0, 1.0, 1.0, 0.0], physicsClientId=cid)

    def _place_object(self, body: int, x: float, y: float) -> None:
        """Stand ``body`` upright with its base on the floor at (x, y), yawed to face the robot, at rest."""
        cid = self._client
        rx, ry, _ = self.robot_pose()
        yaw = math.atan2(ry - y, rx - x)
        orn = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        com = self._inertia[body][2]  # inertial-frame offset from the base-disc centre (upright: along z)
        z = float(self.physics.floor_height) + urdf.OBJECT_BASE_HALF_HEIGHT + 1e-3
        p.resetBasePositionAndOrientation(body, [x, y, z + com[2]], orn, physicsClientId=cid)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)

    def reset(self, objects: Sequence[tuple[int, int]], positions: Sequence[tuple[float, float]]) -> None:
        """Start an episode (reference_code.rst §1.3, §1.6).

        Args:
            objects: ``[(colour, shape), ...]``, at most two per shape (normally two objects in all).
            positions: ``[(x, y), ...]`` base-centre positions in world units, one per object.

        The robot goes to the origin facing +x at rest with the arm at yaw 0, pitch -π/4 (the midpoints of its
        limits); the objects stand at their positions, coloured; the touch record is zeroed.
        """
        self._check_open()
        if len(objects) != len(positions):
            raise ValueError(f"got {len(objects)} objects but {len(positions)} positions")
        wanted: list[tuple[int, int]] = []
        for i, obj in enumerate(objects):
            if len(obj) != 2:
                raise ValueError(f"objects[{i}] must be (colour, shape), got {obj!r}")
            colour, shape = int(obj[0]), int(obj[1])
            if not 0 <= colour < len(COLOURS):
                raise ValueError(f"objects[{i}]: colour {colour} out of range 0..{len(COLOURS) - 1}")
            if not 0 <= shape < len(SHAPES):
                raise ValueError(f"objects[{i}]: shape {shape} out of range 0..{len(SHAPES) - 1}")
            wanted.append((colour, shape))
        for i, pos in enumerate(positions):
            if len(pos) != 2 or not all(math.isfinite(float(v)) for v in pos):
                raise ValueError(f"positions[{i}] must be two finite numbers (x, y), got {pos!r}")
        for shape in range(len(SHAPES)):
            n = sum(1 for _, s in wanted if s == shape)
            if n > _COPIES_PER_SHAPE:
                raise ValueError(f"at most {_COPIES_PER_SHAPE} objects of shape {SHAPES[shape]!r}, got {n}")

        cid = self._client
        if not self._world_is_new:  # every episode in a world of its own (see _build_world)
            self._build_world()
        self._world_is_new = False
        self._bodies = []
        self._objects = []
        self.set_robot_pose(0.0, 0.0, 0.0, arm_yaw=0.0, arm_pitch=sum(urdf.PITCH_LIMITS) / 2)
        used = [0] * len(SHAPES)
        for (colour, shape), (x, y) in zip(wanted, positions, strict=True):
            body = self._pool[shape][used[shape]]
            used[shape] += 1
            mass, inertia, _ = self._inertia[body]
            p.changeDynamics(body, -1, mass=mass, localInertiaDiagonal=inertia, physicsClientId=cid)
            self._place_object(body, float(x), float(y))
            p.changeVisualShape(body, -1, rgbaColor=list(COLOUR_RGBA[colour]), physicsClientId=cid)
            self._bodies.append(body)
            self._objects.append((colour, shape))
        self._counts = np.zeros((len(self._bodies), NUM_TOUCH_SENSORS), dtype=np.int64)
        self._vision = None

    # ------------------------------------------------------------------------------------------------ stepping
    def _base_velocity(self) -> tuple[float, float, float]:
        """(forward speed, yaw rate, heading) of the base now."""
        cid = self._client
        lin, ang = p.getBaseVelocity(self._robot, physicsClientId=cid)
        yaw = self.robot_pose()[2]
        return lin[0] * math.cos(yaw) + lin[1] * math.sin(yaw), ang[2], yaw

    def _wheel_speeds(self) -> tuple[float, float]:
        """Wheel speeds recovered from the base velocity (reference_code.rst §1.4): v ∓ (ω/angular_scaler)/2."""
        v, w, _ = self._base_velocity()
        d = w / self.angular_scaler / 2.0
        return v - d, v + d

    def step(self, action: np.ndarray) -> StepMeasurements:
        """Run one agent step of ``n_substeps`` physics substeps (reference_code.rst §1.4) and measure it (§1.10).

        Args:
            action: float array (4,) in [-1, 1]: [left wheel, right wheel, yaw speed, pitch speed].
        """
        self._check_open()
        a = validate_action(np.asarray(action, dtype=np.float64), tolerance=1e-6, dtype=np.float64)
        with self._phase("physics"):
            start_pose, start_objects = self.robot_pose(), [self._object_xy(b) for b in self._bodies]
            self._counts = self._run_substeps(a)
        self._vision = None
        return self._measure(start_pose, start_objects)

    def _run_substeps(self, a: np.ndarray) -> np.ndarray:
        """The ``n_substeps`` physics substeps of one agent step (reference_code.rst §1.4); returns the step's contact
        counts. The wheel speeds and the arm joints' planned speeds go linearly, substep by substep, from the
        measured ones to the commanded ones."""
        cid, robot = self._client, self._robot
        left0, right0 = self._wheel_speeds()
        left1, right1 = float(a[0]) * self.max_wheel_speed, float(a[1]) * self.max_wheel_speed
        joint_states = p.getJointStates(robot, self._arm_joints, physicsClientId=cid)
        qd0 = [joint_states[0][1], joint_states[1][1]]
        qd1 = [float(a[2]) * self.max_joint_speed, float(a[3]) * self.max_joint_speed]
        self._spin_wheels(left1, right1)
        n = self.n_substeps
        contacts: list[tuple] = []  # (object, substep, link, frame index, x, y, z) per contact point
        frames: list[tuple] = []  # (position, orientation) of the body then the pitch link, per substep with contacts
        for k in range(1, n + 1):
            f = k / n
            self._drive_base(left0 + (left1 - left0) * f, right0 + (right1 - right0) * f)
            if k > 1:
                joint_states = p.getJointStates(robot, self._arm_joints, physicsClientId=cid)
            self._drive_arm(joint_states, [qd0[j] + (qd1[j] - qd0[j]) * f for j in range(2)])
            p.stepSimulation(physicsClientId=cid)
            with self._phase("contacts"):
                self._record_contacts(k, contacts, frames)
        with self._phase("contacts"):
            return self._bucket_contacts(contacts, frames, len(self._bodies))

    def _spin_wheels(self, left: float, right: float) -> None:
        """Spin the wheels at the commanded speeds (cosmetic rolling: the base is kinematic)."""
        p.setJointMotorControlArray(
            self._robot,
            self._wheel_joints,
            p.VELOCITY_CONTROL,
            targetVelocities=[left / WHEEL_RADIUS, right / WHEEL_RADIUS],  # cosmetic rolling spin
            forces=[WHEEL_SPIN_FORCE, WHEEL_SPIN_FORCE],
            physicsClientId=self._client,
        )

    def _drive_base(self, left: float, right: float) -> None:
        """Reset the kinematic base's velocity from the substep's wheel speeds (reference_code.rst §1.4): forward
        speed (left + right)/2 along the heading, yaw rate (right − left)·``angular_scaler``."""
        cid, robot = self._client, self._robot
        _, orn = p.getBasePositionAndOrientation(robot, physicsClientId=cid)
        yaw = math.atan2(2.0 * (orn[3] * orn[2] + orn[0] * orn[1]), 1.0 - 2.0 * (orn[1] ** 2 + orn[2] ** 2))
        v = (left + right) / 2.0
        p.resetBaseVelocity(
            robot,
            [v * math.cos(yaw), v * math.sin(yaw), 0.0],
            [0.0, 0.0, (right - left) * self.angular_scaler],
            physicsClientId=cid,
        )

    def _drive_arm(self, joint_states: Sequence[Sequence[float]], planned: list[float]) -> None:
        """Set the arm joints' velocity-motor targets for one substep from their ``planned`` speeds
        (:func:`joint_speed_targets`, reference_code.rst §1.4), at the joints' motor force."""
        targets = joint_speed_targets(
            [joint_states[j][0] for j in range(2)],
            planned,
            (urdf.YAW_LIMITS, urdf.PITCH_LIMITS),
            vmax=self.max_joint_speed,
            dt=self.time_step,
            stop_at_limits=self.stop_at_limits,
        )
        force = float(self.physics.joint_force)
        p.setJointMotorControlArray(
            self._robot,
            self._arm_joints,
            p.VELOCITY_CONTROL,
            targetVelocities=targets,
            forces=[force, force],
            physicsClientId=self._client,
        )

    def _record_contacts(self, substep: int, contacts: list[tuple], frames: list[tuple]) -> None:
        """Append substep ``substep``'s contact points between the robot and each task object to ``contacts``
        and, when there are any, the frames of the two links that carry slabs to ``frames`` (one
        ``getContactPoints`` per object, reference_code.rst §1.8)."""
        cid, robot = self._client, self._robot
        frames_read = False
        for i, body in enumerate(self._bodies):
            points = p.getContactPoints(robot, body, physicsClientId=cid)
            if points:
                if not frames_read:  # the frames of the two links that carry slabs, after this substep
                    frames.append(p.getBasePositionAndOrientation(robot, physicsClientId=cid))
                    frames.append(p.getLinkState(robot, self._pitch_joint, physicsClientId=cid)[4:6])
                    frames_read = True
                frame = len(frames) - 2
                for pt in points:
                    contacts.append((i, substep, pt[3], frame, *pt[5]))

    @contextlib.contextmanager
    def _phase(self, name: str) -> Iterator[None]:
        """Add the seconds spent inside to ``timings[name]`` when :attr:`profile` is on, less the time of the
        phases nested inside it (so ``physics`` excludes ``contacts``); a no-op otherwise."""
        if not self.profile:
            yield
            return
        start, self._nested = self.profile_clock(), [*getattr(self, "_nested", []), 0.0]
        try:
            yield
        finally:
            elapsed = self.profile_clock() - start
            inner = self._nested.pop()
            self.timings[name] += elapsed - inner
            if self._nested:
                self._nested[-1] += elapsed

    def _bucket_contacts(self, contacts: list[tuple], frames: list[tuple], n_objects: int) -> np.ndarray:
        """Substeps in contact per (object, slab) this step: int (n_objects, 16), from the step's contact points.

        Each point's position on the robot goes into the frame of the link it lies on (the body, or the pitch link
        that carries the arm and hand) at its substep, and counts for every slab whose box (plus
        ``_SLAB_TOLERANCE``) contains it; a slab counts at most once per substep and object. Points on the joint
        cubes touch no slab, as in the reference; an edge contact can touch two slabs, as the reference's
        overlapping slabs could.
        """
        counts = np.zeros((n_objects, NUM_TOUCH_SENSORS), dtype=np.int64)
        if not contacts:
            return counts
        c = np.asarray(contacts, dtype=np.float64)
        obj, sub, link, frame = (c[:, j].astype(np.int64) for j in range(4))
        frame = frame + (link != -1)  # frames hold (body, pitch link) pairs
        origin = np.array([f[0] for f in frames], dtype=np.float64)
        rot = np.array([p.getMatrixFromQuaternion(f[1]) for f in frames], dtype=np.float64).reshape(-1, 3, 3)
        local = np.einsum("nij,ni->nj", rot[frame], c[:, 4:7] - origin[frame])  # R^T (x - origin)
        inside = np.all(np.abs(local[:, None, :] - self._slab_centre[None]) <= self._slab_half[None], axis=-1)
        inside &= link[:, None] == self._slab_link[None]
        hit_point, hit_slab = np.nonzero(inside)
        if hit_point.size:
            key = np.unique((obj[hit_point] * (self.n_substeps + 1) + sub[hit_point]) * NUM_TOUCH_SENSORS + hit_slab)
            np.add.at(counts, (key // NUM_TOUCH_SENSORS // (self.n_substeps + 1), key % NUM_TOUCH_SENSORS), 1)
        return counts

    def _measure(
        self, start_pose: tuple[float, float, float], start_objects: list[tuple[float, float]]
    ) -> StepMeasurements:
        """The rules' inputs for the step just run (reference_code.rst §1.10)."""
        cid = self._client
        x, y, yaw = self.robot_pose()
        c0, s0 = math.cos(start_pose[2]), math.sin(start_pose[2])
        touched = self._counts > 0
        objects = []
        for i, body in enumerate(self._bodies):
            ox, oy = self._object_xy(body)
            dx, dy = ox - x, oy - y
            angle = math.atan2(dy, dx) - yaw
            angle = math.atan2(math.sin(angle), math.cos(angle))
            mx, my = ox - start_objects[i][0], oy - start_objects[i][1]
            colour, shape = self._objects[i]
            objects.append(
                ObjectMeasurement(
                    colour=colour,
                    shape=shape,
                    angle=angle,
                    distance=math.hypot(dx, dy),
                    touching=bool(touched[i].any()),
                    touching_body=bool(touched[i, : self._n_body_sensors].any()),
                    movement_forward=mx * c0 + my * s0,
                    movement_left=-mx * s0 + my * c0,
                )
            )
        left, right = self._wheel_speeds()
        yaw_speed = p.getJointState(self._robot, self._yaw_joint, physicsClientId=cid)[1]
        robot = RobotMeasurement(
            hand_height=self.hand_height(), left_wheel_speed=left, right_wheel_speed=right, yaw_speed=yaw_speed
        )
        return StepMeasurements(robot=robot, objects=tuple(objects))

    # ------------------------------------------------------------------------------------------------ sensors
    def _camera_matrices(self) -> tuple[list[float], list[float], np.ndarray]:
        """View matrix of the agent's eye (centre of the body's front face), its eye position and forward axis."""
        pos, orn = p.getBasePositionAndOrientation(self._robot, physicsClientId=self._client)
        rot = np.asarray(p.getMatrixFromQuaternion(orn), dtype=np.float64).reshape(3, 3)
        forward, up = rot[:, 0], rot[:, 2]
        eye = np.asarray(pos) + float(self.camera.eye_offset) * forward
        view = p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist(), physicsClientId=self._client)
        return view, eye.tolist(), forward

    def _render(
        self, width: int, height: int, view: Sequence[float], projection: Sequence[float], figure: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Tiny-renderer RGBA (uint8) and z-buffer; ``figure`` uses stronger directional light and shadows."""
        if figure or not self.fidelity.default_light:
            light = dict(
                lightDirection=[-0.5, -0.8, 1.0] if figure else [-0.4, -0.3, 1.0],
                lightAmbientCoeff=0.45 if figure else 0.6,
                lightDiffuseCoeff=0.6 if figure else 0.45,
                lightSpecularCoeff=0.0,
            )
        else:
            light = _PYBULLET_DEFAULT_LIGHT
        _, _, rgba, depth, _ = p.getCameraImage(
            width,
            height,
            viewMatrix=view,
            projectionMatrix=projection,
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self._client,
            **light,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        depth = np.asarray(depth, dtype=np.float32).reshape(height, width)
        return rgba, depth

    def vision(self) -> np.ndarray:
        """The agent's camera: float32 (4, image_size, image_size) in [0, 1], channels R, G, B, depth (§1.7)."""
        self._check_open()
        if self._vision is not None:
            return self._vision.copy()
        with self._phase("camera"):
            self._vision = self._render_vision()
        return self._vision.copy()

    def _render_vision(self) -> np.ndarray:
        view, _, _ = self._camera_matrices()
        k, n = self.camera.supersample, self.image_size
        rgba, zbuf = self._render(n * k, n * k, view, self._projection)
        rgb = rgba[..., :3].astype(np.float32) / 255.0
        zbuf = np.nan_to_num(zbuf, nan=1.0)
        if not self.fidelity.zbuffer_depth:  # metric depth over the far plane
            near, far = self.camera_near, float(self.camera.far)
            depth = (far * near / (far - (far - near) * zbuf)) / far
        else:  # reference: raw z-buffer, per-image min-max (reference_code.rst §1.7)
            lo, hi = float(zbuf.min()), float(zbuf.max())
            depth = (zbuf - lo) / (hi - lo) if hi > lo else zbuf
        image = np.concatenate([rgb, depth[..., None].astype(np.float32)], axis=-1)  # (nk, nk, 4)
        if k > 1:
            if self.fidelity.gaussian_resize:
                image = gaussian_prefilter(image, sigma=(k - 1) / 2)
            image = image.reshape(n, k, n, k, IMAGE_CHANNELS).mean(axis=(1, 3))
        return np.ascontiguousarray(np.clip(image, 0.0, 1.0).transpose(2, 0, 1), dtype=np.float32)

    def touch(self) -> np.ndarray:
        """float32 (16,) in [0, 1]: per-sensor contact fraction of the last step, summed over objects (§1.8)."""
        self._check_open()
        raw = self._counts.sum(axis=0) / float(self.n_substeps)
        out = _touch_squash(raw) if self.touch_squash else np.minimum(raw, 1.0)
        return out.astype(np.float32)

    def touch_fractions(self) -> np.ndarray:
        """float (n_objects, 16): the last step's fraction of substeps each sensor touched each object (unsquashed)."""
        return self._counts / float(self.n_substeps)

    def proprioception(self) -> np.ndarray:
        """float32 (4,): [yaw, pitch, yaw speed, pitch speed], normalised as in reference_code.rst §1.9 (not clipped)."""
        self._check_open()
        states = p.getJointStates(self._robot, self._arm_joints, physicsClientId=self._client)
        (ylo, yhi), (plo, phi) = urdf.YAW_LIMITS, urdf.PITCH_LIMITS
        vmax = self.max_joint_speed
        return np.array(
            [
                (states[0][0] - ylo) / (yhi - ylo),
                (states[1][0] - plo) / (phi - plo),
                (states[0][1] + vmax) / (2 * vmax),
                (states[1][1] + vmax) / (2 * vmax),
            ],
            dtype=np.float32,
        )

    # ------------------------------------------------------------------------------------------------ rendering
    def render(self, view: RenderView = "shoulder", size: int = 256) -> np.ndarray:
        """An RGB picture, uint8 (size, size, 3), for videos and figures.

        Views: ``"shoulder"`` (behind and above the robot's right shoulder, looking ahead), ``"agent"`` (the
        agent's own 16×16 colour image, upscaled with nearest neighbours), ``"above"`` (top-down on the robot).
        """
        self._check_open()
        if not (isinstance(size, int) and size >= 1):
            raise ValueError(f"size must be a positive int, got {size!r}")
        if view == "agent":
            rgb = self.vision()[:3].transpose(1, 2, 0)
            rows = (np.arange(size) * self.image_size) // size
            return (rgb[rows][:, rows] * 255.0 + 0.5).astype(np.uint8)
        x, y, yaw = self.robot_pose()
        c, s = math.cos(yaw), math.sin(yaw)
        z = self._robot_rest_z
        if view == "shoulder":
            eye = (x - 7.0 * c + 9.0 * s, y - 7.0 * s - 9.0 * c, z + 6.0)
            return self.render_from(eye, (x + 3.5 * c, y + 3.5 * s, z), fov=55.0, size=size)
        if view == "above":
            return self.render_from((x, y, z + 28.0), (x, y, z), up=(c, s, 0.0), fov=50.0, size=size)
        raise ValueError(f"unknown view {view!r}; views are 'shoulder', 'agent', 'above'")

    def render_from(
        self,
        eye: Sequence[float],
        target: Sequence[float],
        up: Sequence[float] = (0.0, 0.0, 1.0),
        fov: float = 50.0,
        size: int = 256,
    ) -> np.ndarray:
        """An RGB picture, uint8 (size, size, 3), from any camera (world coordinates); for figures."""
        self._check_open()
        if not (isinstance(size, int) and size >= 1):
            raise ValueError(f"size must be a positive int, got {size!r}")
        cid = self._client
        view_m = p.computeViewMatrix(list(eye), list(target), list(up), physicsClientId=cid)
        proj = p.computeProjectionMatrixFOV(float(fov), 1.0, 0.1, 100.0, physicsClientId=cid)
        rgba, _ = self._render(size, size, view_m, proj, figure=True)
        return np.ascontiguousarray(rgba[..., :3])

    # ------------------------------------------------------------------------------------------------ state
    @property
    def client(self) -> int:
        """The PyBullet physics client id."""
        return self._client

    @property
    def robot_id(self) -> int:
        return self._robot

    @property
    def object_ids(self) -> tuple[int, ...]:
        """PyBullet body ids of the task objects, in the order given to :meth:`reset`."""
        return tuple(self._bodies)

    @property
    def objects(self) -> tuple[tuple[int, int], ...]:
        """The task objects' (colour, shape), in the order given to :meth:`reset`."""
        return tuple(self._objects)

    def robot_pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of the robot's body centre; yaw of the body x axis from world +x (radians)."""
        pos, orn = p.getBasePositionAndOrientation(self._robot, physicsClientId=self._client)
        yaw = math.atan2(2.0 * (orn[3] * orn[2] + orn[0] * orn[1]), 1.0 - 2.0 * (orn[1] ** 2 + orn[2] ** 2))
        return pos[0], pos[1], yaw

    def _object_xy(self, body: int) -> tuple[float, float]:
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self._client)
        com = self._inertia[body][2]
        if com == (0.0, 0.0, 0.0):
            return pos[0], pos[1]
        rot = p.getMatrixFromQuaternion(orn)  # base-disc centre = COM - R·offset
        return (
            pos[0] - (rot[0] * com[0] + rot[1] * com[1] + rot[2] * com[2]),
            pos[1] - (rot[3] * com[0] + rot[4] * com[1] + rot[5] * com[2]),
        )

    def object_poses(self) -> list[tuple[float, float, float]]:
        """(x, y, yaw) of every task object's base centre, in the order given to :meth:`reset`."""
        out = []
        for body in self._bodies:
            _, orn = p.getBasePositionAndOrientation(body, physicsClientId=self._client)
            yaw = p.getEulerFromQuaternion(orn)[2]
            out.append((*self._object_xy(body), yaw))
        return out

    def arm_angles(self) -> tuple[float, float]:
        """(yaw, pitch) of the arm joints in radians (pitch 0 = horizontal, -π/2 = straight up)."""
        states = p.getJointStates(self._robot, self._arm_joints, physicsClientId=self._client)
        return states[0][0], states[1][0]

    def base_velocity(self) -> tuple[float, float]:
        """(forward speed, yaw rate) of the body now, in units/s and rad/s."""
        v, w, _ = self._base_velocity()
        return v, w

    def wheel_speeds(self) -> tuple[float, float]:
        """(left, right) wheel speeds recovered from the base velocity, in the action's units (reference_code.rst §1.4)."""
        return self._wheel_speeds()

    def arm_speeds(self) -> tuple[float, float]:
        """(yaw, pitch) joint speeds in rad/s."""
        states = p.getJointStates(self._robot, self._arm_joints, physicsClientId=self._client)
        return states[0][1], states[1][1]

    def hand_height(self) -> float:
        """World z of the hand's rear touch slab centre (the rules' hand height, reference_code.rst §1.10)."""
        state = p.getLinkState(self._robot, self._pitch_joint, computeForwardKinematics=1, physicsClientId=self._client)
        rot = p.getMatrixFromQuaternion(state[5])
        off = self._hand_rear_offset
        return state[4][2] + rot[6] * off[0] + rot[7] * off[1] + rot[8] * off[2]

    def set_robot_pose(
        self, x: float, y: float, yaw: float, arm_yaw: float | None = None, arm_pitch: float | None = None
    ) -> None:
        """Teleport the robot, at rest, to (x, y) facing ``yaw``; optionally set the arm angles (at rest)."""
        self._check_open()
        values = [x, y, yaw] + [v for v in (arm_yaw, arm_pitch) if v is not None]
        if not all(math.isfinite(float(v)) for v in values):
            raise ValueError(f"pose values must be finite, got {values}")
        cid = self._client
        orn = p.getQuaternionFromEuler([0.0, 0.0, float(yaw)])
        p.resetBasePositionAndOrientation(
            self._robot, [float(x), float(y), self._robot_rest_z], orn, physicsClientId=cid
        )
        p.resetBaseVelocity(self._robot, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        if arm_yaw is not None:
            p.resetJointState(self._robot, self._yaw_joint, float(arm_yaw), 0.0, physicsClientId=cid)
        if arm_pitch is not None:
            p.resetJointState(self._robot, self._pitch_joint, float(arm_pitch), 0.0, physicsClientId=cid)
        for j in self._wheel_joints:
            p.resetJointState(self._robot, j, 0.0, 0.0, physicsClientId=cid)
        self._vision = None

    def set_object_position(self, index: int, x: float, y: float) -> None:
        """Teleport task object ``index`` upright and at rest to base-centre (x, y)."""
        self._check_open()
        if not 0 <= index < len(self._bodies):
            raise IndexError(f"object index {index} out of range (there are {len(self._bodies)} objects)")
        if not (math.isfinite(float(x)) and math.isfinite(float(y))):
            raise ValueError(f"position must be finite, got ({x!r}, {y!r})")
        self._place_object(self._bodies[index], float(x), float(y))
        self._vision = None

    # ------------------------------------------------------------------------------------------------ teardown
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this Arena is closed")

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(p.error):
                p.disconnect(physicsClientId=self._client)

    def __del__(self) -> None:
        try:  # noqa: SIM105 (contextlib may already be gone at interpreter shutdown)
            self.close()
        except Exception:
            pass
