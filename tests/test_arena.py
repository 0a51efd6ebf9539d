"""The PyBullet arena (reference_code.rst §1): sensors, touch slabs, actuation, limits, camera, determinism, independence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from torchrl_cdd.envs import urdf
from torchrl_cdd.envs.arena import Arena
from torchrl_cdd.envs.arena_settings import ArenaPhysics, CameraSettings
from torchrl_cdd.fidelity import fidelity_flags
from torchrl_cdd.language import COLOURS, SHAPES

RED, GREEN, BLUE, CYAN = 0, 1, 2, 3
PILLAR, POLE, DUMBBELL, CONE, HOURGLASS = range(5)
BODY = slice(0, 6)
ARM = slice(6, 10)
HAND = slice(10, 16)
SLOT = {name: i for i, name in enumerate(urdf.SENSOR_NAMES)}
FAR = [(-60.0, 60.0)]  # an object well out of the way


@pytest.fixture(scope="module")
def arena():
    a = Arena()
    yield a
    a.close()


@pytest.fixture(scope="module")
def improved_arena():
    a = Arena(fidelity="improved")
    yield a
    a.close()


def _step(a: Arena, action, n: int = 1):
    m = None
    for _ in range(n):
        m = a.step(np.asarray(action, dtype=np.float32))
    return m


# ------------------------------------------------------------------------------------------------ assets
def test_shipped_urdfs_match_the_generator():
    for name, text in urdf.assets().items():
        assert (urdf.ASSET_DIR / name).read_text() == text, f"{name} is stale: run python -m torchrl_cdd.envs.urdf"


def test_missing_assets_are_regenerated(tmp_path, monkeypatch):
    monkeypatch.setattr(urdf, "ASSET_DIR", tmp_path / "empty")
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    directory = urdf.asset_directory()
    assert directory.parent == tmp_path and sorted(p.name for p in directory.iterdir()) == sorted(urdf.assets())
    assert urdf.asset_directory() == directory  # generated once
    a = Arena()
    try:
        a.reset([(RED, CONE)], [(5.0, 0.0)])
        assert a.vision()[0, 7:10, 7:9].mean() > 0.5
    finally:
        a.close()


def test_visual_meshes_are_closed_low_poly_surfaces():
    text = urdf.shape_obj(CONE)
    faces = [line for line in text.splitlines() if line.startswith("f ")]
    assert len(faces) == 44 * urdf.MESH_SIDES  # 11 bands, 10 steps, 2 caps; PyBullet's own cylinders: 11 x 124
    verts = np.array([[float(v) for v in line.split()[1:]] for line in text.splitlines() if line.startswith("v ")])
    assert verts[:, 2].min() == pytest.approx(-0.125) and verts[:, 2].max() == pytest.approx(2.625)
    assert np.hypot(verts[:, 0], verts[:, 1]).max() == pytest.approx(1.5)


def test_geometry_of_the_robot_and_shapes():
    assert len(urdf.SENSOR_NAMES) == 16 and urdf.SENSOR_NAMES[:6] == urdf.BODY_SENSORS
    assert urdf.SENSOR_NAMES[6:10] == urdf.ARM_SENSORS and urdf.SENSOR_NAMES[10:] == urdf.HAND_SENSORS
    assert abs(urdf.OBJECT_HEIGHT - 2.625) < 1e-9  # reference_code.rst §1.5
    assert urdf.shape_max_radius(PILLAR) == pytest.approx(1.5)
    assert urdf.shape_max_radius(POLE, 0.2, 2.6) == pytest.approx(0.5)
    assert urdf.shape_max_radius(CONE, 2.5, 2.625) == pytest.approx((0.6 - 10 / 18) * 2.5)
    with pytest.raises(ValueError, match="shape index"):
        urdf.shape_urdf(5)


# ------------------------------------------------------------------------------------------------ sensors
def test_sensor_shapes_dtypes_and_ranges(arena):
    arena.reset([(RED, PILLAR), (GREEN, CONE)], [(5.0, 0.0), (-6.0, 1.0)])
    rng = np.random.default_rng(0)
    for t in range(12):
        if t:
            arena.step(rng.uniform(-1, 1, 4).astype(np.float32))
        v, touch, prop = arena.vision(), arena.touch(), arena.proprioception()
        assert v.shape == (4, 16, 16) and v.dtype == np.float32
        assert touch.shape == (16,) and touch.dtype == np.float32
        assert prop.shape == (4,) and prop.dtype == np.float32
        assert np.all((v >= 0) & (v <= 1)) and np.all((touch >= 0) & (touch <= 1))
        assert np.all(np.isfinite(prop)) and np.all((prop > -0.1) & (prop < 1.1))


def test_reset_pose_and_proprioception(arena):
    arena.reset([(RED, PILLAR)], [(5.0, 0.0)])
    x, y, yaw = arena.robot_pose()
    assert (x, y, yaw) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert arena.arm_angles() == pytest.approx((0.0, -math.pi / 4))  # mid-range, reference_code.rst §1.3
    np.testing.assert_allclose(arena.proprioception(), [0.5, 0.5, 0.5, 0.5], atol=1e-6)
    assert arena.object_poses()[0][:2] == pytest.approx((5.0, 0.0), abs=1e-9)
    assert arena.objects == ((RED, PILLAR),)
    # fresh touch record: the squash of zero (reference_code.rst §1.8: about 4.5e-5)
    np.testing.assert_allclose(arena.touch(), (np.tanh(-5.0) + 1) / 2, rtol=1e-5)


def test_touch_body_front_when_driving_into_an_object(improved_arena):
    arena = improved_arena
    arena.reset([(RED, PILLAR), (GREEN, POLE)], [(3.0, 0.0), *FAR])
    m = _step(arena, [0.5, 0.5, 0, 0], 3)
    frac = arena.touch_fractions()
    assert frac[0, SLOT["body_sensor_0_start"]] > 0.5
    assert frac[0, HAND].sum() == 0 and frac[0, ARM].sum() == 0 and frac[0, SLOT["body_sensor_0_stop"]] == 0
    assert frac[1].sum() == 0  # only the object that is touched
    assert arena.touch()[SLOT["body_sensor_0_start"]] > 0.9
    obj = m.objects[0]
    assert obj.touching and obj.touching_body
    assert obj.movement_forward > 0.1 and abs(obj.movement_left) < 0.05
    assert not m.objects[1].touching


def test_touch_hand_front_only_when_the_lowered_paddle_meets_an_object(arena):
    # paddle lowered (pitch 0): it spans 3.7..5.7 ahead of the yaw axis; the object's near edge starts at 6.2
    arena.reset([(BLUE, PILLAR), *[(GREEN, POLE)]], [(7.7, 0.0), *FAR])
    arena.set_robot_pose(0.0, 0.0, 0.0, arm_yaw=0.0, arm_pitch=-0.05)
    m = _step(arena, [0.3, 0.3, 0, 0], 4)
    frac = arena.touch_fractions()
    assert frac[0, SLOT["hand_sensor_0_start"]] > 0
    assert frac[0, BODY].sum() == 0
    assert m.objects[0].touching and not m.objects[0].touching_body


def test_touch_hand_side_when_sweeping_the_yaw_joint(arena):
    # arm yawed fully right and lowered; the pillar stands 0.3 beyond the paddle's left face; sweep left
    bearing, distance = -0.052, 5.28
    arena.reset([(GREEN, PILLAR), (RED, POLE)], [(distance * math.cos(bearing), distance * math.sin(bearing)), *FAR])
    arena.set_robot_pose(0.0, 0.0, 0.0, arm_yaw=-math.pi / 6, arm_pitch=-0.02)
    lefts = []
    for _ in range(4):
        m = arena.step(np.array([0, 0, 0.25, 0], dtype=np.float32))
        lefts.append(m.objects[0].movement_left)
        assert arena.touch_fractions()[0, BODY].sum() == 0 and arena.touch_fractions()[0, ARM].sum() == 0
    frac = arena.touch_fractions()
    assert frac[0, SLOT["hand_sensor_0_left"]] == 1.0
    assert frac[0, SLOT["hand_sensor_0_right"]] == 0 and frac[0, SLOT["hand_sensor_0_start"]] == 0
    assert max(lefts) > 0.2  # pushed to the robot's left by the arm (reference_code.rst §1.10 push left)
    assert m.objects[0].touching and not m.objects[0].touching_body


def test_no_touch_without_task_object_contact(arena):
    arena.reset([(RED, PILLAR)], [(9.0, 0.0)])
    _step(arena, [0, 0, 0, 0.5], 3)  # lower the arm to the floor; the floor and the robot's own parts never count
    assert arena.arm_angles()[1] > -0.05
    assert arena.touch_fractions().sum() == 0
    squash_off = Arena(touch_squash=False)
    try:
        squash_off.reset([(RED, PILLAR)], [(3.0, 0.0)])
        _step(squash_off, [0.5, 0.5, 0, 0], 3)
        touch = squash_off.touch()
        assert touch[SLOT["body_sensor_0_start"]] == pytest.approx(squash_off.touch_fractions()[0, 0])
        assert set(np.unique(touch * 20).round(6)) <= set(float(k) for k in range(21))
    finally:
        squash_off.close()


# ------------------------------------------------------------------------------------------------ actuation
def test_kinematic_base_moves_one_unit_per_step_at_full_speed(arena):
    arena.reset([(RED, PILLAR)], FAR)
    xs = [arena.robot_pose()[0]]
    for _ in range(4):
        arena.step(np.array([1, 1, 0, 0], dtype=np.float32))
        xs.append(arena.robot_pose()[0])
    steps = np.diff(xs)
    assert steps[0] == pytest.approx(0.525, abs=0.03)  # linear ramp from rest: mean of k/20, k = 1..20
    np.testing.assert_allclose(steps[1:], 1.0, atol=0.03)
    assert arena.wheel_speeds() == pytest.approx((10.0, 10.0), abs=0.3)
    # turning on the spot: (R - L) * 0.4 = 8 rad/s, i.e. 0.8 rad per step once the ramp is done
    arena.reset([(RED, PILLAR)], FAR)
    yaws = []
    for _ in range(3):
        arena.step(np.array([-1, 1, 0, 0], dtype=np.float32))
        yaws.append(arena.robot_pose()[2])
    assert yaws[2] - yaws[1] == pytest.approx(0.8, abs=0.03)
    x, y, _ = arena.robot_pose()
    assert math.hypot(x, y) < 0.05


@pytest.mark.parametrize("fidelity", ["improved", "reference"])
def test_joint_limits_hold(arena, improved_arena, fidelity):
    # improved caps each substep's target at the limit; the reference restores only once past it (~0.04 rad)
    arena = improved_arena if fidelity == "improved" else arena
    tol_yaw, tol_pitch = (0.02, 0.025) if fidelity == "improved" else (0.045, 0.045)
    arena.reset([(RED, PILLAR)], FAR)
    (ylo, yhi), (plo, phi) = urdf.YAW_LIMITS, urdf.PITCH_LIMITS
    for action, check in (
        ([0, 0, 1, -1], lambda yw, pt: yw <= yhi + tol_yaw and pt >= plo - tol_pitch),
        ([0, 0, -1, 1], lambda yw, pt: yw >= ylo - tol_yaw and pt <= phi + tol_pitch),
    ):
        for _ in range(8):
            arena.step(np.array(action, dtype=np.float32))
            assert check(*arena.arm_angles()), arena.arm_angles()
    assert arena.arm_angles() == pytest.approx((ylo, phi), abs=0.03)
    # speeds obey the ±8 rad/s clamp and proprioception stays near [0, 1]
    assert max(abs(s) for s in arena.arm_speeds()) <= 8.0 + 1e-6
    assert np.all(np.abs(arena.proprioception() - 0.5) <= 0.55)


def test_hand_height_in_raised_mid_and_lowered_poses(arena):
    arena.reset([(RED, PILLAR)], FAR)
    heights = {}
    for name, pitch in (("raised", -math.pi / 2), ("mid", -math.pi / 4), ("low", 0.0)):
        arena.set_robot_pose(0.0, 0.0, 0.0, arm_yaw=0.0, arm_pitch=pitch)
        heights[name] = arena.hand_height()
    assert heights["raised"] > 3.75 and heights["raised"] == pytest.approx(7.33, abs=0.02)
    assert heights["mid"] == pytest.approx(5.50, abs=0.02)
    assert heights["low"] == pytest.approx(2.58, abs=0.02) and heights["low"] < 3.75


def test_measurement_geometry(arena):
    arena.reset([(RED, PILLAR), (GREEN, POLE)], [(0.0, 6.0), (8.0, 0.0)])
    m = _step(arena, [0, 0, 0, 0])
    left_obj, ahead = m.objects
    assert left_obj.angle == pytest.approx(math.pi / 2, abs=1e-3) and left_obj.distance == pytest.approx(6.0, abs=1e-2)
    assert ahead.angle == pytest.approx(0.0, abs=1e-3) and ahead.distance == pytest.approx(8.0, abs=1e-2)
    assert (left_obj.colour, left_obj.shape) == (RED, PILLAR)
    assert abs(left_obj.movement_forward) < 1e-3 and abs(left_obj.movement_left) < 1e-3


# ------------------------------------------------------------------------------------------------ camera
def test_reference_camera_disc_stands_proud_of_the_front_slab(arena):
    # head on, the pillar meets the camera disc (0.02 proud of the front slab), which is no sensor: no touch
    arena.reset([(RED, PILLAR), (GREEN, POLE)], [(3.0, 0.0), *FAR])
    m = _step(arena, [0.5, 0.5, 0, 0], 3)
    assert arena.touch_fractions().sum() == 0 and not m.objects[0].touching
    assert m.objects[0].movement_forward > 0.1  # yet it is pushed
    # off the disc's axis (|y| > 0.4, within the body's half width 1), the front slab is met and lights
    arena.reset([(RED, PILLAR), (GREEN, POLE)], [(3.0, 0.7), *FAR])
    m = _step(arena, [0.5, 0.5, 0, 0], 3)
    assert arena.touch_fractions()[0, SLOT["body_sensor_0_start"]] > 0.5 and m.objects[0].touching_body


def test_reference_and_improved_robot_models():
    """The reference's robot adds colliding wheels (centre 0.6 below the body) and four camera discs."""
    import xml.etree.ElementTree as ET

    ref = ET.fromstring(urdf.robot_urdf(reference=True))
    imp = ET.fromstring(urdf.robot_urdf(reference=False))
    links = {link.get("name"): link for link in ref.iter("link")}
    assert {f"camera_{i}" for i in range(1, 5)} <= set(links)
    assert not {f"camera_{i}" for i in range(1, 5)} & {link.get("name") for link in imp.iter("link")}
    for side in ("left", "right"):
        assert links[f"{side}_wheel"].find("collision") is not None
        assert next(lk for lk in imp.iter("link") if lk.get("name") == f"{side}_wheel").find("collision") is None
        joint = next(j for j in ref.iter("joint") if j.get("name") == f"body_{side}_wheel")
        assert float(joint.find("origin").get("xyz").split()[2]) == pytest.approx(-0.6)
    radius = float(links["camera_1"].find("collision/geometry/cylinder").get("radius"))
    joint = next(j for j in ref.iter("joint") if j.get("name") == "body_camera_1")
    front = float(joint.find("origin").get("xyz").split()[0]) + 0.05
    assert radius == pytest.approx(0.4) and front == pytest.approx(1.0 + urdf.SLAB_THICKNESS / 2 + 0.02)
    with pytest.raises(TypeError, match="reference must be True or False"):
        urdf.robot_urdf("paper")  # type: ignore[arg-type]
    # the reference's floor and dark parts: a white plane, pure black links (reference_code.rst §1.2, §1.3)
    assert '<color rgba="1 1 1 1"/>' in urdf.floor_urdf(white=True)
    assert '<color rgba="1 1 1 1"/>' not in urdf.floor_urdf()
    assert '<material name="black">\n    <color rgba="0 0 0 1"/>' in urdf.robot_urdf(reference=True)


def test_reference_camera_light_does_not_depend_on_earlier_renders(arena):
    """The reference's camera has PyBullet's default light; a figure rendered before must not change it."""
    fresh = Arena()
    try:
        for a in (arena, fresh):
            a.reset([(RED, CONE), (BLUE, PILLAR)], [(4.0, 1.0), (-5.0, 0.0)])
        arena.render("shoulder", size=32)  # sets a stronger light in the renderer
        arena.set_robot_pose(0.0, 0.0, 0.0, arm_yaw=0.0, arm_pitch=-math.pi / 4)
        assert np.array_equal(arena.vision(), fresh.vision())
    finally:
        fresh.close()


def test_reference_resize_is_skimage_resize():
    """32 → 16 as ``skimage.transform.resize`` (Gaussian anti-aliasing, bilinear), the reference's (§1.7)."""
    skimage_transform = pytest.importorskip("skimage.transform")
    from torchrl_cdd.envs.arena import gaussian_prefilter

    image = np.random.default_rng(0).random((32, 32, 4))
    ours = gaussian_prefilter(image, sigma=0.5).reshape(16, 2, 16, 2, 4).mean(axis=(1, 3))
    np.testing.assert_allclose(ours, skimage_transform.resize(image, (16, 16, 4)), atol=1e-12)
    # and an arena frame is that resize of its 32 × 32 render
    a = Arena()
    try:
        a.reset([(RED, CONE), (BLUE, PILLAR)], [(4.0, 1.0), (-5.0, 0.0)])
        view, _, _ = a._camera_matrices()
        rgba, zbuf = a._render(32, 32, view, a._projection)
        depth = (zbuf - zbuf.min()) / (zbuf.max() - zbuf.min())
        full = np.concatenate([rgba[..., :3] / 255.0, depth[..., None]], axis=-1)
        expected = skimage_transform.resize(full, (16, 16, 4)).transpose(2, 0, 1)
        np.testing.assert_allclose(a.vision(), expected, atol=1e-5)
    finally:
        a.close()


def test_reference_vision_sees_a_coloured_object_in_the_centre(arena):
    arena.reset([(GREEN, PILLAR)], [(5.0, 0.0)])
    centre = arena.vision()[:3, 6:10, 6:10].reshape(3, -1).mean(axis=1)
    assert int(np.argmax(centre)) == GREEN and centre[GREEN] > 0.5  # no camera disc in the way


def test_vision_sees_a_coloured_object_when_facing_it(improved_arena):
    arena = improved_arena
    for colour in (RED, GREEN, BLUE):
        arena.reset([(colour, PILLAR)], [(5.0, 0.0)])
        v = arena.vision()
        centre = v[:3, 6:10, 6:10].reshape(3, -1).mean(axis=1)
        assert int(np.argmax(centre)) == colour and centre[colour] > 0.5
        # linear metric depth: the pillar's face is 5 - 1.5 - 0.1 (eye) = 3.4 away; depth / far = 0.38
        assert v[3, 7:9, 7:9].mean() == pytest.approx(3.4 / 9.0, abs=0.03)
    arena.reset([(RED, PILLAR)], [(-5.0, 0.0)])  # behind the robot: not seen (no red-only pixel anywhere)
    v = arena.vision()
    assert not np.any((v[0] > 0.5) & (v[1] < 0.3) & (v[2] < 0.3))


def test_no_self_occlusion_in_the_camera_centre(improved_arena):
    arena = improved_arena
    arena.reset([(RED, PILLAR)], FAR)
    v = arena.vision()
    assert np.all(v[3, 6:9, 6:10] > 0.9)  # sky or far floor (rows 6-8 are at and above the horizon)
    assert np.all(v[:3, 6:10, 6:10] > 0.7)  # bright background, no black lens, arm or hand
    # the lowered paddle is in view (paper Fig. S), dark and about 3.6 ahead of the eye
    arena.set_robot_pose(0.0, 0.0, 0.0, arm_yaw=0.0, arm_pitch=0.0)
    v = arena.vision()
    assert v[:3, 5:9, 7:9].mean() < 0.2
    assert v[3, 5:9, 7:9].mean() == pytest.approx(3.6 / 9.0, abs=0.05)


def test_reference_depth_is_min_max_normalised_per_image():
    a = Arena(fidelity=fidelity_flags("improved", zbuffer_depth=True))
    try:
        a.reset([(RED, PILLAR)], [(5.0, 0.0)])
        d = a.vision()[3]
        assert d.min() == pytest.approx(0.0, abs=0.05) and d.max() == pytest.approx(1.0, abs=1e-6)
    finally:
        a.close()


def test_previous_objects_are_parked_out_of_sight(arena):
    arena.reset([(RED, PILLAR), (GREEN, PILLAR)], [(5.0, 0.0), (-5.0, 0.0)])
    arena.reset([(BLUE, CONE)], [(0.0, 7.0)])
    v = arena.vision()
    assert v[1, 6:10, 6:10].min() > 0.7 and v[3, 6:9, 6:10].min() > 0.9  # the red pillar is gone
    assert len(arena.object_poses()) == 1


def test_render_views(arena):
    arena.reset([(RED, PILLAR), (GREEN, CONE)], [(6.0, 2.0), (7.0, -3.0)])
    for view in ("shoulder", "agent", "above"):
        img = arena.render(view, size=64)
        assert img.shape == (64, 64, 3) and img.dtype == np.uint8 and img.std() > 5
    with pytest.raises(ValueError, match="unknown view"):
        arena.render("side")


# ------------------------------------------------------------------------------------------------ determinism
def _rollout(a: Arena, seed: int = 0):
    a.reset([(RED, CONE), (BLUE, HOURGLASS)], [(3.5, 0.5), (-4.0, -0.5)])
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(15):
        m = a.step(rng.uniform(-1, 1, 4).astype(np.float32))
        out.append((a.vision(), a.touch(), a.proprioception(), m))
    return out


def test_two_identical_runs_are_bit_identical(arena):
    other = Arena()
    try:
        _rollout(arena, seed=5)  # some history first: resets must not depend on it
        first, second = _rollout(arena), _rollout(other)
        for (v1, t1, p1, m1), (v2, t2, p2, m2) in zip(first, second, strict=True):
            assert np.array_equal(v1, v2) and np.array_equal(t1, t2) and np.array_equal(p1, p2)
            assert m1 == m2
    finally:
        other.close()


def test_reset_forgets_the_previous_episode():
    # PyBullet keeps contact manifolds (and their warm-start impulses) across teleports, and more state that no
    # getter shows: in a reused world this episode drifts from the same episode on a fresh one (~1e-3 in vision),
    # so reset() builds every episode a world of its own
    used, fresh = Arena(), Arena()

    def episode(a: Arena, objects, positions, seed: int, steps: int):
        a.reset(objects, positions)
        rng = np.random.default_rng(seed)
        return [(a.step(rng.uniform(-1, 1, 4).astype(np.float32)), a.vision(), a.touch()) for _ in range(steps)]

    try:
        episode(used, [(RED, CONE), (BLUE, HOURGLASS)], [(4.5, 0.5), (-5.0, -0.5)], seed=0, steps=30)
        scene = ([(GREEN, PILLAR), (CYAN, POLE)], [(5.0, 1.0), (-5.0, -1.0)])
        for (m1, v1, t1), (m2, v2, t2) in zip(
            episode(used, *scene, 99, 15), episode(fresh, *scene, 99, 15), strict=True
        ):
            assert m1 == m2 and np.array_equal(v1, v2) and np.array_equal(t1, t2)
    finally:
        used.close()
        fresh.close()


def test_several_arenas_in_one_process_are_independent():
    a, b = Arena(), Arena()
    try:
        assert a.client != b.client
        a.reset([(RED, PILLAR)], [(5.0, 0.0)])
        b.reset([(GREEN, POLE)], [(0.0, 5.0)])
        before = (b.robot_pose(), b.object_poses(), b.vision())
        _step(a, [1, 1, 0, 0], 3)
        assert a.robot_pose()[0] > 2.0
        assert b.robot_pose() == before[0] and b.object_poses() == before[1]
        assert np.array_equal(b.vision(), before[2])
        a.close()
        _step(b, [1, 1, 0, 0])
        assert b.robot_pose()[0] > 0.4
        with pytest.raises(RuntimeError, match="closed"):
            a.step(np.zeros(4, dtype=np.float32))
    finally:
        a.close()
        b.close()


# ------------------------------------------------------------------------------------------------ bad input
def test_bad_input_raises_clear_errors(arena):
    arena.reset([(RED, PILLAR)], FAR)
    with pytest.raises(ValueError, match="shape"):
        arena.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        arena.step(np.array([0, np.nan, 0, 0]))
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        arena.step(np.array([0, 1.5, 0, 0]))
    with pytest.raises(ValueError, match="colour"):
        arena.reset([(len(COLOURS), PILLAR)], [(5.0, 0.0)])
    with pytest.raises(ValueError, match="shape"):
        arena.reset([(RED, len(SHAPES))], [(5.0, 0.0)])
    with pytest.raises(ValueError, match="positions"):
        arena.reset([(RED, PILLAR)], [])
    with pytest.raises(ValueError, match="at most 2"):
        arena.reset([(RED, POLE)] * 3, [(5.0, 0.0), (6.0, 0.0), (7.0, 0.0)])
    with pytest.raises(ValueError, match="finite"):
        arena.set_robot_pose(math.inf, 0.0, 0.0)
    with pytest.raises(IndexError):
        arena.set_object_position(3, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"CameraSettings: far must be a finite positive number, got -1\.0"):
        CameraSettings(far=-1.0)
    with pytest.raises(ValueError, match=r"CameraSettings: far \(0\.9\) must lie beyond the near plane \(0\.91\)"):
        Arena(camera=CameraSettings(far=0.9))
    with pytest.raises(ValueError, match="ArenaPhysics: n_substeps must be a positive int, got 0"):
        ArenaPhysics(n_substeps=0)
