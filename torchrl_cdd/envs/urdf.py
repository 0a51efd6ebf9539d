"""URDF generator for the arena's truck-crane robot, its five shapes and the floor (reference_code.rst §1.2, §1.3, §1.5, §1.8).

The files are written in world units, i.e. with the reference's ``globalScaling`` already applied (robot ×2, shapes
×2.5), so they load with ``globalScaling = 1`` and their masses and inertias are consistent with their sizes.
The generated files ship in ``torchrl_cdd/envs/assets/``; ``python -m torchrl_cdd.envs.urdf`` rewrites them and
``tests/test_arena.py`` checks that the shipped files match this generator. Round parts are drawn with low-poly
OBJ meshes (16 sides, :func:`revolution_obj`) of exactly the collision cylinders' profile: PyBullet would turn each
URDF cylinder into ~124 triangles and the tiny renderer's cost grows with the triangle count (a cone drops from
1364 to 704 triangles). :func:`asset_directory` regenerates the files into a temporary directory if an install
lacks some of them.

Robot (reference_code.rst §1.3; every length below is after the ×2 scaling):

* ``body`` (base link): a 2×2×2 grey box, mass 1000, with a black camera lens drawn on its front face (visual only).
* ``left_wheel`` / ``right_wheel``: black cylinders r 0.4, width 0.2, on continuous joints at (0, ±1, -0.63), with
  white spokes. Visual only (no collision), so an object at the robot's side touches the body's side slab.
* ``joint_1`` (yaw, revolute about z, ±π/6): a 0.4 cube on top of the body (joint at z = +1.2 from the body centre).
* ``joint_2`` (pitch, revolute about y, [-π/2, 0], 0 = horizontal, negative raises): a 0.4 cube 0.4 above joint_1.
* ``arm``: a 3.5×0.4×0.4 black beam fixed 1.95 ahead of joint_2.
* ``hand``: a 2×1.2×2.5 black paddle fixed at (2.75, 0, -1.05) from the arm; its top is flush with the arm's top.
* 16 touch slabs (reference_code.rst §1.8), 0.06 thick, each covering one face of its parent and centred on it (so they
  stand 0.03 proud of the face): ``body_sensor_0_{start, stop, top, bottom, left, right}``,
  ``arm_sensor_0_{top, bottom, left, right}``, ``hand_sensor_0_{start, stop, top, bottom, left, right}``
  (start = +x, stop = -x, left = +y). They collide but have no visual, so they are invisible.

Shapes (reference_code.rst §1.5, ×2.5): one rigid link per object whose collision geometry is a stack of cylinders on a
base disc (r 1.5, 0.25 thick, mass 100), drawn by one mesh of the same profile; the stack (total mass 10, split by
volume) starts at the base's top. The link origin is the base disc's centre; every object is 2.625 tall above it.
"""

from __future__ import annotations

import hashlib
import math
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "ASSET_DIR",
    "BODY_SIZE",
    "OBJECT_SIZE",
    "SHAPE_FILES",
    "SHAPE_PROFILES",
    "SENSOR_NAMES",
    "BODY_SENSORS",
    "HAND_REAR_SENSOR",
    "YAW_LIMITS",
    "PITCH_LIMITS",
    "JOINT_MAX_SPEED",
    "PITCH_PIVOT_HEIGHT",
    "SLAB_THICKNESS",
    "HAND_REAR_OFFSET",
    "HAND_CENTRE_OFFSET",
    "HAND_EXTENT",
    "OBJECT_BASE_RADIUS",
    "OBJECT_BASE_HALF_HEIGHT",
    "OBJECT_HEIGHT",
    "shape_max_radius",
    "robot_urdf",
    "ROBOT_FILES",
    "FLOOR_FILES",
    "shape_urdf",
    "floor_urdf",
    "write_assets",
    "asset_directory",
    "revolution_obj",
    "shape_obj",
    "sensor_slabs",
    "SensorSlab",
    "MESH_SIDES",
]

ASSET_DIR = Path(__file__).resolve().parent / "assets"

#: Reference ``globalScaling`` of the robot (``--body_size 2``) and of the shapes (``object_size = 2.5``), §1.3/§1.5.
BODY_SIZE = 2.0
OBJECT_SIZE = 2.5

#: Software joint limits (reference_code.rst §1.3): yaw ±π/6, pitch [-π/2, 0] (0 = horizontal, -π/2 = straight up).
YAW_LIMITS = (-math.pi / 6.0, math.pi / 6.0)
PITCH_LIMITS = (-math.pi / 2.0, 0.0)
#: The reference URDF's own yaw limit (±π/4, reference_code.rst §1.3); the arena enforces the software limit ±π/6 (PyBullet
#: does not enforce URDF limits under velocity control).
REFERENCE_URDF_YAW_LIMITS = (-math.pi / 4.0, math.pi / 4.0)
#: ``max_joint_speed`` (reference_code.rst §1.4), rad/s.
JOINT_MAX_SPEED = 8.0

#: Touch slab thickness after scaling (0.03 URDF units × 2, reference_code.rst §1.8).
SLAB_THICKNESS = 0.06

# --- robot geometry, world units (URDF value × BODY_SIZE), reference_code.rst §1.3 -------------------------------------------
_S = BODY_SIZE
_BODY_HALF = 0.5 * _S  # the body is a 2×2×2 cube
_WHEEL_RADIUS = 0.2 * _S
_WHEEL_WIDTH = 0.1 * _S
_WHEEL_Y = 0.5 * _S
_WHEEL_Z = -_BODY_HALF - SLAB_THICKNESS / 2 + _WHEEL_RADIUS  # wheels stand on the floor with the bottom slab
_JOINT_CUBE = 0.2 * _S
_JOINT_1_Z = 0.6 * _S
_JOINT_2_Z = 0.2 * _S
_ARM_LENGTH, _ARM_WIDTH = 1.75 * _S, 0.2 * _S
_ARM_X = 0.975 * _S
_HAND_X, _HAND_Z = 1.375 * _S, -0.525 * _S
_HAND_SIZE = (0.5 * _S * 2, 0.3 * _S * 2, 0.625 * _S * 2)  # 2 × 1.2 × 2.5

#: Height of the pitch pivot above the body centre (joint_1 + joint_2 offsets).
PITCH_PIVOT_HEIGHT = _JOINT_1_Z + _JOINT_2_Z
#: Hand centre and hand rear-face centre in the pitch (joint_2) frame, and the hand's half extents.
HAND_CENTRE_OFFSET = (_ARM_X + _HAND_X, 0.0, _HAND_Z)
HAND_REAR_OFFSET = (_ARM_X + _HAND_X - _HAND_SIZE[0] / 2, 0.0, _HAND_Z)
HAND_EXTENT = tuple(s / 2 for s in _HAND_SIZE)

#: Touch-vector order (reference_code.rst §1.8): body 6, arm 4, hand 6.
_BODY_FACES = ("start", "stop", "top", "bottom", "left", "right")
_ARM_FACES = ("top", "bottom", "left", "right")
_HAND_FACES = ("start", "stop", "top", "bottom", "left", "right")
BODY_SENSORS = tuple(f"body_sensor_0_{f}" for f in _BODY_FACES)
ARM_SENSORS = tuple(f"arm_sensor_0_{f}" for f in _ARM_FACES)
HAND_SENSORS = tuple(f"hand_sensor_0_{f}" for f in _HAND_FACES)
SENSOR_NAMES: tuple[str, ...] = BODY_SENSORS + ARM_SENSORS + HAND_SENSORS
#: The slab whose centre height is the rules' "hand height" (reference_code.rst §1.10).
HAND_REAR_SENSOR = "hand_sensor_0_stop"

# --- shapes, reference_code.rst §1.5 (URDF units, scaled by OBJECT_SIZE when written) ---------------------------------------
_BASE_RADIUS, _BASE_LENGTH, _BASE_MASS = 0.6, 0.1, 100.0
_STACK_MASS = 10.0
OBJECT_BASE_RADIUS = _BASE_RADIUS * OBJECT_SIZE
OBJECT_BASE_HALF_HEIGHT = _BASE_LENGTH * OBJECT_SIZE / 2
#: Height of an object's top above its base centre (0.05 + 1.0 stack, × 2.5).
OBJECT_HEIGHT = (_BASE_LENGTH / 2 + 1.0) * OBJECT_SIZE

#: Stack of (radius, length) cylinders above the base disc, bottom first, per shape (unscaled URDF units).
SHAPE_PROFILES: tuple[tuple[tuple[float, float], ...], ...] = (
    ((0.6, 1.0),),  # 0 pillar
    ((0.2, 1.0),),  # 1 pole
    ((0.2, 0.9), (0.6, 0.1)),  # 2 dumbbell
    tuple((0.6 - i / 18.0, 0.1) for i in range(1, 11)),  # 3 cone
    tuple((r, 0.1) for r in (0.509, 0.418, 0.327, 0.236, 0.145, 0.236, 0.327, 0.418, 0.509, 0.6)),  # 4 hourglass
)
SHAPE_FILES: tuple[str, ...] = ("pillar.urdf", "pole.urdf", "dumbbell.urdf", "cone.urdf", "hourglass.urdf")


def shape_max_radius(shape: int, z_low: float = -math.inf, z_high: float = math.inf) -> float:
    """Largest radius (world units) of ``shape``'s cylinders overlapping heights [z_low, z_high] above its base centre.

    Includes the base disc. Scripted controllers use it to plan contacts.
    """
    best = 0.0
    if z_high >= -OBJECT_BASE_HALF_HEIGHT and z_low <= OBJECT_BASE_HALF_HEIGHT:
        best = OBJECT_BASE_RADIUS
    z = OBJECT_BASE_HALF_HEIGHT
    for radius, length in SHAPE_PROFILES[shape]:
        top = z + length * OBJECT_SIZE
        if z <= z_high and top >= z_low:
            best = max(best, radius * OBJECT_SIZE)
        z = top
    return best


# --- small URDF writer -------------------------------------------------------------------------------------------------
_HEADER = '<?xml version="1.0"?>\n<!-- Generated by torchrl_cdd.envs.urdf (python -m torchrl_cdd.envs.urdf); do not edit. -->\n'


def _f(v: float) -> str:
    s = f"{v:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _xyz(v: Sequence[float]) -> str:
    return " ".join(_f(x) for x in v)


#: Sides of the low-poly visual meshes of round parts (PyBullet tessellates a URDF cylinder into 32 sides, about
#: 124 triangles, and the tiny renderer's cost grows with the triangle count).
MESH_SIDES = 16


def _merge_bands(bands: Sequence[tuple[float, float, float]]) -> list[list[float]]:
    """``bands`` = [(radius, bottom, top), ...] with touching bands of equal radius fused into one."""
    merged: list[list[float]] = []
    for r, z0, z1 in bands:  # fuse touching bands of equal radius
        if merged and abs(merged[-1][0] - r) < 1e-12 and abs(merged[-1][2] - z0) < 1e-12:
            merged[-1][2] = z1
        else:
            merged.append([r, z0, z1])
    return merged


def _obj_text(
    verts: Sequence[tuple[float, float, float]],
    norms: Sequence[tuple[float, float, float]],
    faces: Sequence[tuple[tuple[int, int], ...]],
) -> str:
    """A Wavefront OBJ file: its vertices, vertex normals and faces of (vertex, normal) 1-based index pairs."""
    lines = ["# Generated by torchrl_cdd.envs.urdf (python -m torchrl_cdd.envs.urdf); do not edit."]
    lines += [f"v {_xyz(v)}" for v in verts]
    lines += [f"vn {_xyz(n)}" for n in norms]
    lines += ["f " + " ".join(f"{v}//{n}" for v, n in face) for face in faces]
    return "\n".join(lines) + "\n"


def revolution_obj(bands: Sequence[tuple[float, float, float]], sides: int = MESH_SIDES, axis: str = "z") -> str:
    """A Wavefront OBJ of stacked coaxial cylinders: ``bands`` = [(radius, bottom, top), ...] along ``axis``.

    Adjacent bands must touch (each bottom equals the previous top). Sides get radial normals (smooth shading);
    the caps and the steps between bands are flat rings. Faces wind counter-clockwise seen from outside.
    """
    merged = _merge_bands(bands)
    shift = {"x": 1, "y": 2, "z": 0}[axis]  # cyclic permutation: local z goes to the axis, orientation kept

    def place(v: tuple[float, float, float]) -> tuple[float, float, float]:
        out = [0.0, 0.0, 0.0]
        for i in range(3):
            out[(i + shift) % 3] = v[i]
        return out[0], out[1], out[2]

    verts: list[tuple[float, float, float]] = []
    norms: list[tuple[float, float, float]] = []
    faces: list[tuple[tuple[int, int], ...]] = []
    angles = [2 * math.pi * k / sides for k in range(sides)]

    def vertex(v: tuple[float, float, float], n: tuple[float, float, float]) -> tuple[int, int]:
        verts.append(place(v))
        norms.append(place(n))
        return len(verts), len(norms)

    def ring(z: float, r_in: float, r_out: float, up: bool) -> None:
        n = (0.0, 0.0, 1.0 if up else -1.0)
        if r_in <= 0.0:
            c = vertex((0.0, 0.0, z), n)
            outer = [vertex((r_out * math.cos(a), r_out * math.sin(a), z), n) for a in angles]
            for k in range(sides):
                a, b = outer[k], outer[(k + 1) % sides]
                faces.append((c, a, b) if up else (c, b, a))
            return
        inner = [vertex((r_in * math.cos(a), r_in * math.sin(a), z), n) for a in angles]
        outer = [vertex((r_out * math.cos(a), r_out * math.sin(a), z), n) for a in angles]
        for k in range(sides):
            i0, i1, o0, o1 = inner[k], inner[(k + 1) % sides], outer[k], outer[(k + 1) % sides]
            faces.extend([(i0, o0, o1), (i0, o1, i1)] if up else [(i0, o1, o0), (i0, i1, o1)])

    for r, z0, z1 in merged:
        bottom = [vertex((r * math.cos(a), r * math.sin(a), z0), (math.cos(a), math.sin(a), 0.0)) for a in angles]
        top = [vertex((r * math.cos(a), r * math.sin(a), z1), (math.cos(a), math.sin(a), 0.0)) for a in angles]
        for k in range(sides):
            b0, b1, t0, t1 = bottom[k], bottom[(k + 1) % sides], top[k], top[(k + 1) % sides]
            faces.extend([(b0, b1, t1), (b0, t1, t0)])
    ring(merged[0][1], 0.0, merged[0][0], up=False)
    for (r_lo, _, z), (r_hi, _, _) in zip(merged, merged[1:], strict=False):
        if r_lo > r_hi:
            ring(z, r_hi, r_lo, up=True)
        elif r_hi > r_lo:
            ring(z, r_lo, r_hi, up=False)
    ring(merged[-1][2], 0.0, merged[-1][0], up=True)
    return _obj_text(verts, norms, faces)


@dataclass(frozen=True)
class _Solid:
    """A box (size) or a cylinder (radius, length, axis) with a mass, at ``xyz`` in its link frame."""

    kind: str  # "box" | "cylinder" | "mesh" (visual only)
    xyz: tuple[float, float, float]
    mass: float
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0
    axis: str = "z"  # cylinder axis
    mesh: str = ""  # mesh file name, next to the URDF

    def geometry(self) -> str:
        if self.kind == "mesh":
            return f'<mesh filename="{self.mesh}" scale="1 1 1"/>'
        if self.kind == "box":
            return f'<box size="{_xyz(self.size)}"/>'
        return f'<cylinder radius="{_f(self.radius)}" length="{_f(self.length)}"/>'

    def rpy(self) -> tuple[float, float, float]:
        if self.kind == "cylinder" and self.axis == "x":
            return (0.0, math.pi / 2, 0.0)
        if self.kind == "cylinder" and self.axis == "y":
            return (math.pi / 2, 0.0, 0.0)
        return (0.0, 0.0, 0.0)

    def inertia_diag(self) -> tuple[float, float, float]:
        """Principal moments about the solid's own centre, in the link's axes."""
        m = self.mass
        if self.kind == "box":
            x, y, z = self.size
            return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)
        r, h = self.radius, self.length
        axial, lateral = m * r * r / 2, m * (3 * r * r + h * h) / 12
        if self.axis == "x":
            return (axial, lateral, lateral)
        if self.axis == "y":
            return (lateral, axial, lateral)
        return (lateral, lateral, axial)


def _inertial(solids: Sequence[_Solid]) -> str:
    """Compound mass, centre of mass and (diagonal, parallel-axis) inertia of ``solids``."""
    mass = sum(s.mass for s in solids)
    if mass == 0.0:  # static link
        return '    <inertial>\n      <mass value="0"/>\n      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n    </inertial>\n'
    com = [sum(s.mass * s.xyz[i] for s in solids) / mass for i in range(3)]
    ixx = iyy = izz = 0.0
    for s in solids:
        d = [s.xyz[i] - com[i] for i in range(3)]
        a, b, c = s.inertia_diag()
        ixx += a + s.mass * (d[1] ** 2 + d[2] ** 2)
        iyy += b + s.mass * (d[0] ** 2 + d[2] ** 2)
        izz += c + s.mass * (d[0] ** 2 + d[1] ** 2)
    return (
        f'    <inertial>\n      <origin xyz="{_xyz(com)}"/>\n      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n    </inertial>\n'
    )


def _element(tag: str, s: _Solid, material: str | None = None, name: str | None = None) -> str:
    mat = f'\n      <material name="{material}"/>' if material else ""
    named = f' name="{name}"' if name else ""
    return (
        f'    <{tag}{named}>\n      <origin xyz="{_xyz(s.xyz)}" rpy="{_xyz(s.rpy())}"/>\n'
        f"      <geometry>{s.geometry()}</geometry>{mat}\n    </{tag}>\n"
    )


def _link(
    name: str,
    inertial: Sequence[_Solid],
    collision: Sequence[_Solid] = (),
    visual: Sequence[tuple[_Solid, str]] = (),
    named_collision: Sequence[tuple[str, _Solid]] = (),
) -> str:
    body = _inertial(inertial)
    body += "".join(_element("visual", s, m) for s, m in visual)
    body += "".join(_element("collision", s) for s in collision)
    body += "".join(_element("collision", s, name=n) for n, s in named_collision)
    return f'  <link name="{name}">\n{body}  </link>\n'


def _joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: Sequence[float],
    axis: Sequence[float] = (0.0, 0.0, 1.0),
    limits: tuple[float, float] | None = None,
) -> str:
    extra = ""
    if kind in ("revolute", "continuous"):
        extra += f'    <axis xyz="{_xyz(axis)}"/>\n'
    if limits is not None:
        extra += (
            f'    <limit lower="{_f(limits[0])}" upper="{_f(limits[1])}" effort="30000" '
            f'velocity="{_f(JOINT_MAX_SPEED)}"/>\n'
        )
    return (
        f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f'    <origin xyz="{_xyz(xyz)}"/>\n{extra}  </joint>\n'
    )


def _materials(colours: dict[str, tuple[float, float, float, float]]) -> str:
    return "".join(
        f'  <material name="{n}">\n    <color rgba="{_xyz(c)}"/>\n  </material>\n' for n, c in colours.items()
    )


def _box_slabs(
    prefix: str, centre: Sequence[float], size: Sequence[float], faces: Sequence[str]
) -> list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]:
    """(name, slab centre, slab size) for the named faces of a box (start/stop = ±x, left/right = ±y, top/bottom = ±z)."""
    axis_of = {"start": (0, 1), "stop": (0, -1), "left": (1, 1), "right": (1, -1), "top": (2, 1), "bottom": (2, -1)}
    out = []
    for face in faces:
        axis, sign = axis_of[face]
        c = list(centre)
        c[axis] += sign * size[axis] / 2
        s = list(size)
        s[axis] = SLAB_THICKNESS
        out.append((f"{prefix}_sensor_0_{face}", (c[0], c[1], c[2]), (s[0], s[1], s[2])))
    return out


def _outline(box: _Solid, width: float = 0.03) -> list[_Solid]:
    """Thin visual bars along the 12 edges of ``box`` (the reference's white outlines, cosmetic)."""
    (cx, cy, cz), (sx, sy, sz) = box.xyz, box.size
    bars = []
    for axis in range(3):
        size = [width, width, width]
        size[axis] = (sx, sy, sz)[axis] + width
        others = [a for a in range(3) if a != axis]
        for u in (-1, 1):
            for v in (-1, 1):
                c = [cx, cy, cz]
                c[others[0]] += u * (sx, sy, sz)[others[0]] / 2
                c[others[1]] += v * (sx, sy, sz)[others[1]] / 2
                bars.append(_Solid("box", (c[0], c[1], c[2]), 0.0, size=(size[0], size[1], size[2])))
    return bars


_BODY_BOX = (2 * _BODY_HALF,) * 3
#: The reference's wheel centre, 0.3 URDF units (0.6) below the body centre (reference_code.rst §1.3).
_REFERENCE_WHEEL_Z = -0.3 * _S
#: The reference's camera discs (reference_code.rst §1.3, §1.7): (radius, centre ahead of the body centre, material).
_CAMERA_DISCS = (
    (0.2 * _S, 0.5 * _S, "black"),
    (0.175 * _S, 0.501 * _S, "glass_3"),
    (0.1 * _S, 0.502 * _S, "glass_1"),
    (0.025 * _S, 0.503 * _S, "black"),
)
_CAMERA_DISC_LENGTH = 0.05 * _S
#: The robot's URDF by the fidelity flag ``reference_robot`` (:func:`robot_urdf`).
ROBOT_FILES = {False: "robot.urdf", True: "robot_reference.urdf"}
#: The floor's URDF by the fidelity flag ``white_floor`` (:func:`floor_urdf`).
FLOOR_FILES = {False: "floor.urdf", True: "floor_reference.urdf"}
_ARM_BOX = (_ARM_LENGTH, _ARM_WIDTH, _ARM_WIDTH)  # 3.5 × 0.4 × 0.4: x = 0.2 … 3.7 ahead of the pitch axis
_ARM_CENTRE = (_ARM_X, 0.0, 0.0)  # in the pitch (joint_2) frame
_HAND_CENTRE = HAND_CENTRE_OFFSET


@dataclass(frozen=True)
class SensorSlab:
    """One touch slab (reference_code.rst §1.8): a box on a face of its parent, in the frame of the link that carries it.

    ``link`` is ``"body"`` (the base) or ``"joint_2"`` (the pitch link, which also carries the arm and the hand).
    """

    name: str
    link: str
    centre: tuple[float, float, float]
    size: tuple[float, float, float]


def sensor_slabs() -> tuple[SensorSlab, ...]:
    """The 16 touch slabs in touch-vector order (body 6, arm 4, hand 6), with their boxes in their link's frame."""
    slabs = [SensorSlab(n, "body", c, z) for n, c, z in _box_slabs("body", (0, 0, 0), _BODY_BOX, _BODY_FACES)]
    slabs += [SensorSlab(n, "joint_2", c, z) for n, c, z in _box_slabs("arm", _ARM_CENTRE, _ARM_BOX, _ARM_FACES)]
    slabs += [SensorSlab(n, "joint_2", c, z) for n, c, z in _box_slabs("hand", _HAND_CENTRE, _HAND_SIZE, _HAND_FACES)]
    assert tuple(s.name for s in slabs) == SENSOR_NAMES
    return tuple(slabs)


def robot_urdf(reference: bool = False) -> str:
    """The truck-crane robot (reference_code.rst §1.3, §1.8), in world units.

    Fixed parts are written into the link that moves them (the reference's fixed-joint links merged), which
    makes the multibody 5 links instead of 22 and the physics about twice as fast: the body carries its six touch
    slabs; ``joint_2`` carries its cube, the arm, the hand and their ten slabs. Each slab is a named ``collision``
    element, so the arena attributes a contact point to the slab whose box holds it.

    ``reference=False`` (``robot.urdf``): the wheels are visual only and the camera lens is drawn on the front
    face, so nothing opaque stands in front of the eye, and the arm is dark grey. ``reference=True``
    (``robot_reference.urdf``, the fidelity flag ``reference_robot``), as the
    authors' robot: the yaw joint's URDF limit is ±π/4 (the software limit ±π/6 is the arena's), the wheels collide (cylinders r 0.4, width 0.2, centre 0.6 below the body centre), and the four
    camera discs (r 0.4, 0.35, 0.2, 0.05, 0.1 long, centred 1.0, 1.002, 1.004 and 1.006 ahead of the body centre;
    black, white at alpha 0.3, white at alpha 0.1, black) are links of their own, every dark part is pure black, that collide, the first standing
    0.02 proud of the front slab; neither wheels nor discs are touch sensors, so a contact there lights none.
    """
    if not isinstance(reference, bool):
        raise TypeError(f"robot_urdf: reference must be True or False, got {reference!r}")
    parts = [_robot_wheels(reference), _robot_arm(reference)]
    if reference:
        parts.insert(0, _reference_camera_discs())
    links = [_robot_body(reference)] + [link for part_links, _ in parts for link in part_links]
    joints = [joint for _, part_joints in parts for joint in part_joints]
    return (
        _HEADER
        + '<robot name="truck_crane">\n'
        + _materials(_robot_colours(reference))
        + "".join(links)
        + "".join(joints)
        + "</robot>\n"
    )


def _slab_solids(link: str) -> list[tuple[str, _Solid]]:
    """The touch slabs that ``link`` carries (reference_code.rst §1.8), as named massless collision boxes."""
    return [(s.name, _Solid("box", s.centre, 0.0, size=s.size)) for s in sensor_slabs() if s.link == link]


def _robot_body(reference: bool) -> str:
    """The body link (reference_code.rst §1.3): its box, white outline and six touch slabs; unless ``reference``,
    the camera lens drawn on its front face."""
    body_box = _Solid("box", (0.0, 0.0, 0.0), 1000.0, size=_BODY_BOX)
    lens = _Solid("mesh", (_BODY_HALF - 0.01, 0.0, 0.0), 0.0, mesh="lens.obj")
    lens_ring = _Solid("mesh", (_BODY_HALF - 0.025, 0.0, 0.0), 0.0, mesh="lens_ring.obj")
    lens_visuals = [] if reference else [(lens_ring, "white"), (lens, "black")]
    return _link(
        "body",
        [body_box],
        [body_box],
        [(body_box, "grey"), *lens_visuals] + [(b, "white") for b in _outline(body_box)],
        named_collision=_slab_solids("body"),
    )


def _reference_camera_discs() -> tuple[list[str], list[str]]:
    """The reference robot's four camera discs (reference_code.rst §1.3): links fixed to the body, that collide."""
    links, joints = [], []
    for i, (radius, x, colour) in enumerate(_CAMERA_DISCS, start=1):
        disc = _Solid("cylinder", (0.0, 0.0, 0.0), 0.0, radius=radius, length=_CAMERA_DISC_LENGTH, axis="x")
        links.append(_link(f"camera_{i}", [disc], [disc], [(disc, colour)]))
        joints.append(_joint(f"body_camera_{i}", "fixed", "body", f"camera_{i}", (x, 0.0, 0.0)))
    return links, joints


def _robot_wheels(reference: bool) -> tuple[list[str], list[str]]:
    """The two wheels on continuous joints (reference_code.rst §1.3): visual only, or colliding with ``reference``."""
    links, joints = [], []
    wheel_z = _REFERENCE_WHEEL_Z if reference else _WHEEL_Z
    for side, y in (("left", _WHEEL_Y), ("right", -_WHEEL_Y)):
        wheel = _Solid("cylinder", (0.0, 0.0, 0.0), 0.1, radius=_WHEEL_RADIUS, length=_WHEEL_WIDTH, axis="y")
        sy = math.copysign(_WHEEL_WIDTH / 2 + 0.005, y)
        spokes = [
            (_Solid("box", (0.0, sy, 0.0), 0.0, size=(1.5 * _WHEEL_RADIUS, 0.01, 0.08)), "white"),
            (_Solid("box", (0.0, sy, 0.0), 0.0, size=(0.08, 0.01, 1.5 * _WHEEL_RADIUS)), "white"),
        ]
        wheel_mesh = _Solid("mesh", (0.0, 0.0, 0.0), 0.0, mesh="wheel.obj")
        links.append(_link(f"{side}_wheel", [wheel], [wheel] if reference else [], [(wheel_mesh, "black"), *spokes]))
        joints.append(_joint(f"body_{side}_wheel", "continuous", "body", f"{side}_wheel", (0.0, y, wheel_z), (0, 1, 0)))
    return links, joints


def _robot_arm(reference: bool) -> tuple[list[str], list[str]]:
    """The yaw joint's cube (``joint_1``) and the pitch link (``joint_2``) carrying its cube, the arm, the hand and
    their ten touch slabs (reference_code.rst §1.3, §1.8), on their revolute joints."""
    cube = _Solid("box", (0.0, 0.0, 0.0), 2.0, size=(_JOINT_CUBE,) * 3)
    yaw_limits = REFERENCE_URDF_YAW_LIMITS if reference else YAW_LIMITS
    arm = _Solid("box", _ARM_CENTRE, 2.0, size=_ARM_BOX)
    hand = _Solid("box", _HAND_CENTRE, 2.0, size=_HAND_SIZE)
    links = [
        _link("joint_1", [cube], [cube], [(cube, "black")]),
        _link(
            "joint_2",
            [cube, arm, hand],
            [cube, arm, hand],
            [(cube, "black"), (arm, "black" if reference else "dark"), (hand, "black")]
            + [(b, "white") for b in _outline(arm) + _outline(hand)],
            named_collision=_slab_solids("joint_2"),
        ),
    ]
    joints = [
        _joint("body_joint_1", "revolute", "body", "joint_1", (0, 0, _JOINT_1_Z), (0, 0, 1), yaw_limits),
        _joint("joint_1_joint_2", "revolute", "joint_1", "joint_2", (0, 0, _JOINT_2_Z), (0, 1, 0), PITCH_LIMITS),
    ]
    return links, joints


def _robot_colours(reference: bool) -> dict[str, tuple[float, float, float, float]]:
    """The robot's materials; with ``reference`` the reference's colours (reference_code.rst §1.3): pure black
    links and see-through camera discs."""
    colours = {
        "grey": (0.5, 0.5, 0.5, 1.0),
        "dark": (0.2, 0.2, 0.2, 1.0),
        "black": (0.05, 0.05, 0.05, 1.0),
        "white": (1.0, 1.0, 1.0, 1.0),
    }
    if reference:  # the reference's colours (reference_code.rst §1.3): pure black links, see-through camera discs
        colours.update(
            {"black": (0.0, 0.0, 0.0, 1.0), "glass_3": (1.0, 1.0, 1.0, 0.3), "glass_1": (1.0, 1.0, 1.0, 0.1)}
        )
    return colours


def shape_urdf(shape: int) -> str:
    """One of the five shapes (reference_code.rst §1.5), white (recoloured by the arena), in world units."""
    if not 0 <= shape < len(SHAPE_PROFILES):
        raise ValueError(f"shape index {shape} out of range 0..{len(SHAPE_PROFILES) - 1}")
    k = OBJECT_SIZE
    base = _Solid("cylinder", (0.0, 0.0, 0.0), _BASE_MASS, radius=_BASE_RADIUS * k, length=_BASE_LENGTH * k)
    profile = SHAPE_PROFILES[shape]
    volumes = [r * r * h for r, h in profile]
    solids = [base]
    z = _BASE_LENGTH * k / 2
    for (r, h), v in zip(profile, volumes, strict=True):
        solids.append(
            _Solid("cylinder", (0.0, 0.0, z + h * k / 2), _STACK_MASS * v / sum(volumes), radius=r * k, length=h * k)
        )
        z += h * k
    name = SHAPE_FILES[shape].removesuffix(".urdf")
    visual = _Solid("mesh", (0.0, 0.0, 0.0), 0.0, mesh=f"{name}.obj")
    return (
        _HEADER
        + f'<robot name="{name}">\n'
        + _materials({"white": (1.0, 1.0, 1.0, 1.0)})
        + _link(name, solids, solids, [(visual, "white")])
        + "</robot>\n"
    )


def shape_obj(shape: int) -> str:
    """The low-poly visual mesh of a shape: the same stack of cylinders as its collision geometry."""
    k = OBJECT_SIZE
    z = _BASE_LENGTH * k / 2
    bands = [(_BASE_RADIUS * k, -z, z)]
    for r, h in SHAPE_PROFILES[shape]:
        bands.append((r * k, z, z + h * k))
        z += h * k
    return revolution_obj(bands)


def floor_urdf(size: float = 200.0, thickness: float = 1.0, white: bool = False) -> str:
    """A static slab ``size`` × ``size`` × ``thickness`` whose top face is at the link origin (reference_code.rst §1.2).

    ``white=True`` (``floor_reference.urdf``, the fidelity flag ``white_floor``): white, as the reference's plane;
    ``False``: a light warm grey, so that the floor and the sky differ in the agent's image.
    """
    if not isinstance(white, bool):
        raise TypeError(f"floor_urdf: white must be True or False, got {white!r}")
    colour = (1.0, 1.0, 1.0, 1.0) if white else (0.86, 0.86, 0.82, 1.0)
    slab = _Solid("box", (0.0, 0.0, -thickness / 2), 0.0, size=(size, size, thickness))
    return (
        _HEADER
        + '<robot name="floor">\n'
        + _materials({"floor": colour})
        + _link("floor", [slab], [slab], [(slab, "floor")])
        + "</robot>\n"
    )


def assets() -> dict[str, str]:
    """File name -> text of every shipped asset (URDFs and their OBJ visual meshes)."""
    files = {
        **{ROBOT_FILES[reference]: robot_urdf(reference) for reference in (False, True)},
        **{FLOOR_FILES[white]: floor_urdf(white=white) for white in (False, True)},
        "wheel.obj": revolution_obj([(_WHEEL_RADIUS, -_WHEEL_WIDTH / 2, _WHEEL_WIDTH / 2)], axis="y"),
        "lens.obj": revolution_obj([(0.35, -0.01, 0.01)], axis="x"),
        "lens_ring.obj": revolution_obj([(0.5, -0.01, 0.01)], axis="x"),
    }
    for shape, name in enumerate(SHAPE_FILES):
        files[name] = shape_urdf(shape)
        files[name.replace(".urdf", ".obj")] = shape_obj(shape)
    return files


def asset_directory() -> Path:
    """A directory holding every asset: the package's own, or (if some file is missing there, e.g. an install
    that shipped only the URDFs) a copy generated once into the temporary directory."""
    files = assets()
    if all((ASSET_DIR / name).is_file() for name in files):
        return ASSET_DIR
    digest = hashlib.sha1("".join(files[k] for k in sorted(files)).encode()).hexdigest()[:12]
    target = Path(tempfile.gettempdir()) / f"torchrl_cdd_assets_{digest}"
    if not all((target / name).is_file() for name in files):
        staging = Path(tempfile.mkdtemp(prefix="torchrl_cdd_assets_"))
        write_assets(staging)
        try:
            staging.replace(target)
        except OSError:  # another process got there first
            shutil.rmtree(staging, ignore_errors=True)
    return target


def write_assets(directory: str | Path = ASSET_DIR) -> list[Path]:
    """Write every asset into ``directory`` (created if needed); returns the paths written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in assets().items():
        path = directory / name
        path.write_text(text)
        paths.append(path)
    return paths


if __name__ == "__main__":
    for written in write_assets():
        print(written)
