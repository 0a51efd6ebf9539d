"""The success rules (reference_code.rst §1.10-§1.12, §2.4), driven by hand-built measurements: no PyBullet."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from torchrl_cdd.envs.measurements import ObjectMeasurement, RobotMeasurement, StepMeasurements
from torchrl_cdd.envs.rules import (
    BE_NEAR,
    PUSH_FORWARD,
    PUSH_LEFT,
    PUSH_RIGHT,
    TOUCH_THE_TOP,
    WATCH,
    ObjectStatus,
    RuleThresholds,
    RuleTracker,
    feedback_goal,
    judge,
    object_flags,
    rewrite_feedback,
    rules_step,
    update_durations,
    verb_conditions,
    win_reward,
)
from torchrl_cdd.language import Goal, paper_exceptions, pseudo_exceptions

DEG = math.pi / 180
RED, GREEN, BLUE, CYAN, MAGENTA, YELLOW = range(6)
PILLAR, POLE, DUMBBELL, CONE, HOURGLASS = range(5)


def obj(
    colour: int = RED,
    shape: int = PILLAR,
    *,
    angle: float = 0.0,
    distance: float = 8.0,
    touching: bool = False,
    touching_body: bool = False,
    forward: float = 0.0,
    left: float = 0.0,
) -> ObjectMeasurement:
    return ObjectMeasurement(colour, shape, angle, distance, touching, touching_body, forward, left)


def robot(hand_height: float = 2.55, left_wheel: float = 0.0, right_wheel: float = 0.0, yaw_speed: float = 0.0):
    return RobotMeasurement(hand_height, left_wheel, right_wheel, yaw_speed)


def meas(*objects: ObjectMeasurement, rob: RobotMeasurement | None = None) -> StepMeasurements:
    return StepMeasurements(rob if rob is not None else robot(), tuple(objects))


def flags(o: ObjectMeasurement, rob: RobotMeasurement | None = None) -> set[int]:
    """The set of verbs in progress (after prioritisation)."""
    return {v for v, f in enumerate(object_flags(o, rob if rob is not None else robot())) if f}


# Situations in which exactly one verb is in progress on a red pillar.
TOPPING = (obj(distance=4.0, touching=True), robot(hand_height=4.2))
PUSHING = (obj(distance=4.0, touching=True, forward=0.3), robot())
LEFTING = (obj(distance=4.0, angle=20 * DEG, touching=True, left=0.3), robot(left_wheel=2, right_wheel=2, yaw_speed=2))
RIGHTING = (
    obj(distance=4.0, angle=-20 * DEG, touching=True, left=-0.3),
    robot(left_wheel=-1, right_wheel=3, yaw_speed=-2),
)


def run(tracker: RuleTracker, steps: int, *objects: ObjectMeasurement, rob: RobotMeasurement | None = None):
    return [tracker.step(meas(*objects, rob=rob)) for _ in range(steps)]


def first_win(outcomes) -> int | None:
    return next((k + 1 for k, o in enumerate(outcomes) if o.win), None)


# ----------------------------------------------------------------------------------------------------- defaults


def test_default_thresholds_are_the_reference_values():
    th = RuleThresholds()
    assert (th.watch_max_angle, th.watch_max_distance, th.watch_duration) == (math.pi / 12, 12.0, 6)
    assert (th.be_near_max_angle, th.be_near_max_distance, th.be_near_duration) == (math.pi / 6, 6.0, 5)
    assert (th.top_min_hand_height, th.top_max_angle, th.top_duration) == (3.75, math.pi / 3, 3)
    assert (th.push_forward_min_movement, th.push_forward_max_angle, th.push_forward_duration) == (0.1, math.pi / 12, 3)
    assert (th.push_sideways_min_movement, th.push_sideways_max_angle) == (0.2, math.pi / 3)
    assert (th.push_sideways_max_wheel_speed, th.push_sideways_min_yaw_speed, th.push_sideways_duration) == (5, 0.01, 3)
    assert th.durations == (6, 5, 3, 3, 3, 3)


@pytest.mark.parametrize(
    "kwargs",
    [{"watch_duration": 0}, {"top_duration": 2.5}, {"watch_max_angle": -0.1}, {"be_near_max_distance": math.nan}],
)
def test_bad_thresholds_raise(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        RuleThresholds(**kwargs)


# -------------------------------------------------------------------------------------------------------- watch


def test_watch_needs_6_consecutive_steps_at_distance_6_to_12_within_15_degrees():
    goal = Goal(WATCH, RED, PILLAR)
    outcomes = run(RuleTracker(goal), 6, obj(distance=8.0, angle=14 * DEG))
    assert [o.win for o in outcomes] == [False] * 5 + [True]
    assert first_win(run(RuleTracker(goal), 6, obj(distance=12.0))) == 6
    assert first_win(run(RuleTracker(goal), 6, obj(distance=6.01, angle=-15 * DEG))) == 6


@pytest.mark.parametrize(
    "o",
    [
        obj(distance=12.01),  # too far
        obj(angle=15.5 * DEG),  # not facing it
        obj(angle=-16 * DEG),
        obj(touching=True),  # touching
        obj(distance=5.9),  # inside 6: being near pre-empts watching
        obj(distance=6.0),
    ],
)
def test_watch_negative(o):
    assert WATCH not in flags(o)
    assert first_win(run(RuleTracker(Goal(WATCH, RED, PILLAR)), 10, o)) is None


def test_watch_counter_resets_when_interrupted():
    tracker = RuleTracker(Goal(WATCH, RED, PILLAR))
    good, bad = obj(distance=8.0), obj(distance=8.0, angle=40 * DEG)
    outcomes = run(tracker, 5, good) + run(tracker, 1, bad) + run(tracker, 6, good)
    assert first_win(outcomes) == 12  # 5 + 1 interruption + 6 fresh steps
    assert tracker.counters[0][WATCH] == 6


# ------------------------------------------------------------------------------------------------------ be near


def test_be_near_needs_5_steps_within_distance_6_and_30_degrees():
    goal = Goal(BE_NEAR, RED, PILLAR)
    assert first_win(run(RuleTracker(goal), 5, obj(distance=5.0, angle=29 * DEG))) == 5
    assert first_win(run(RuleTracker(goal), 5, obj(distance=6.0, angle=-30 * DEG))) == 5
    assert first_win(run(RuleTracker(goal), 4, obj(distance=5.0))) is None


@pytest.mark.parametrize("o", [obj(distance=6.01), obj(distance=3.0, angle=31 * DEG), obj(distance=3.0, touching=True)])
def test_be_near_negative(o):
    assert BE_NEAR not in flags(o)
    assert first_win(run(RuleTracker(Goal(BE_NEAR, RED, PILLAR)), 10, o)) is None


def test_be_near_pre_empts_watch():
    o = obj(distance=5.0, angle=5 * DEG)
    raw = verb_conditions(o, robot())
    assert raw[WATCH] and raw[BE_NEAR]  # both conditions hold ...
    assert flags(o) == {BE_NEAR}  # ... but only being near is in progress
    assert first_win(run(RuleTracker(Goal(WATCH, RED, PILLAR)), 10, o)) is None
    # Between 15 and 30 degrees and inside 6 only being near holds anyway; beyond 6 only watching.
    assert flags(obj(distance=7.0, angle=5 * DEG)) == {WATCH}


# ------------------------------------------------------------------------------------------------ touch the top


def test_touch_the_top_needs_3_steps_hand_high_touching_not_with_the_body():
    o, rob = TOPPING
    assert flags(o, rob) == {TOUCH_THE_TOP}
    assert first_win(run(RuleTracker(Goal(TOUCH_THE_TOP, RED, PILLAR)), 3, o, rob=rob)) == 3
    assert first_win(run(RuleTracker(Goal(TOUCH_THE_TOP, RED, PILLAR)), 2, o, rob=rob)) is None
    assert flags(replace(o, angle=-60 * DEG), robot(hand_height=3.75)) == {TOUCH_THE_TOP}


@pytest.mark.parametrize(
    "o, rob",
    [
        (obj(distance=4.0, touching=True), robot(hand_height=3.74)),  # hand too low
        (obj(distance=4.0, touching=True, touching_body=True), robot(hand_height=4.5)),  # touched with the body
        (obj(distance=4.0, touching=False), robot(hand_height=4.5)),  # not touching
        (obj(distance=4.0, touching=True, angle=61 * DEG), robot(hand_height=4.5)),  # off to the side
    ],
)
def test_touch_the_top_negative(o, rob):
    assert TOUCH_THE_TOP not in flags(o, rob)


def test_touch_the_top_pre_empts_the_pushes():
    for forward, left, rob in [
        (0.5, 0.0, robot(hand_height=4.0)),
        (0.0, 0.5, robot(hand_height=4.0, yaw_speed=1.0)),
        (0.0, -0.5, robot(hand_height=4.0, yaw_speed=1.0)),
    ]:
        o = obj(distance=4.0, touching=True, forward=forward, left=left)
        raw = verb_conditions(o, rob)
        assert raw[TOUCH_THE_TOP] and any(raw[PUSH_FORWARD:])
        assert flags(o, rob) == {TOUCH_THE_TOP}
    o, rob = obj(distance=4.0, touching=True, forward=0.5), robot(hand_height=4.0)
    assert first_win(run(RuleTracker(Goal(PUSH_FORWARD, RED, PILLAR)), 10, o, rob=rob)) is None
    assert first_win(run(RuleTracker(Goal(TOUCH_THE_TOP, RED, PILLAR)), 10, o, rob=rob)) == 3


# ------------------------------------------------------------------------------------------------ push forward


def test_push_forward_needs_3_steps_of_at_least_0_1_within_15_degrees():
    o, rob = PUSHING
    assert flags(o, rob) == {PUSH_FORWARD}
    assert first_win(run(RuleTracker(Goal(PUSH_FORWARD, RED, PILLAR)), 3, o, rob=rob)) == 3
    assert flags(obj(touching=True, forward=0.1, angle=15 * DEG), rob) == {PUSH_FORWARD}


@pytest.mark.parametrize(
    "o",
    [
        obj(distance=4.0, touching=True, forward=0.09),  # not far enough
        obj(distance=4.0, touching=False, forward=0.5),  # moved without touching
        obj(distance=4.0, touching=True, forward=0.5, angle=16 * DEG),  # not in front
        obj(distance=4.0, touching=True, forward=-0.5),  # pulled back
    ],
)
def test_push_forward_negative(o):
    assert PUSH_FORWARD not in flags(o)


# ------------------------------------------------------------------------------------------- push left / right


def test_push_left_and_right_need_3_steps_with_the_arm():
    for verb, (o, rob) in ((PUSH_LEFT, LEFTING), (PUSH_RIGHT, RIGHTING)):
        assert flags(o, rob) == {verb}
        assert first_win(run(RuleTracker(Goal(verb, RED, PILLAR)), 3, o, rob=rob)) == 3
        assert first_win(run(RuleTracker(Goal(verb, RED, PILLAR)), 2, o, rob=rob)) is None
    # Thresholds are inclusive.
    edge = obj(touching=True, left=0.2, angle=60 * DEG)
    assert flags(edge, robot(left_wheel=-5, right_wheel=5, yaw_speed=0.01)) == {PUSH_LEFT}


@pytest.mark.parametrize(
    "o, rob",
    [
        (obj(touching=True, left=0.19), robot(yaw_speed=1)),  # not far enough
        (obj(touching=True, left=0.5), robot(left_wheel=5.01, yaw_speed=1)),  # driven by the wheels
        (obj(touching=True, left=0.5), robot(right_wheel=-6, yaw_speed=1)),
        (obj(touching=True, left=0.5), robot(yaw_speed=0.009)),  # the arm did not swing
        (obj(touching=True, left=0.5, angle=61 * DEG), robot(yaw_speed=1)),  # off to the side
        (obj(touching=False, left=0.5), robot(yaw_speed=1)),  # not touching
    ],
)
def test_push_left_negative(o, rob):
    assert PUSH_LEFT not in flags(o, rob)
    mirrored = replace(o, movement_left=-o.movement_left, angle=-o.angle)
    assert PUSH_RIGHT not in flags(mirrored, rob)


def test_largest_push_wins():
    rob = robot(yaw_speed=1.0)
    assert flags(obj(touching=True, forward=0.5, left=0.3), rob) == {PUSH_FORWARD}
    assert flags(obj(touching=True, forward=0.15, left=0.3), rob) == {PUSH_LEFT}
    assert flags(obj(touching=True, forward=0.15, left=-0.3), rob) == {PUSH_RIGHT}
    assert flags(obj(touching=True, forward=0.3, left=-0.3), rob) == {PUSH_FORWARD}  # tie: the earlier verb
    # The loser's counter is reset, so the push left of the second case never completes while forward dominates.
    tracker = RuleTracker(Goal(PUSH_LEFT, RED, PILLAR))
    outcomes = [tracker.step(meas(obj(touching=True, forward=f, left=0.3), rob=rob)) for f in (0.1, 0.5, 0.1, 0.1)]
    assert first_win(outcomes) is None
    assert tracker.step(meas(obj(touching=True, forward=0.1, left=0.3), rob=rob)).win


# ---------------------------------------------------------------------------------------- counters and winning


def test_counters_count_up_reset_and_keep_counting_after_completion():
    assert update_durations((0, 2, 5, 0, 0, 1), (True, False, True, False, False, False)) == (1, 0, 6, 0, 0, 0)
    # A watch completed on the distractor does not end anything: its counter keeps counting.
    tracker = RuleTracker(Goal(BE_NEAR, RED, PILLAR))
    outcomes = run(tracker, 8, obj(RED, PILLAR, distance=20.0), obj(BLUE, POLE, distance=8.0))
    assert [o.wrong_object for o in outcomes] == [False] * 5 + [True] * 3
    assert tracker.counters[1][WATCH] == 8 and tracker.counters[0] == (0,) * 6


def test_pushing_the_wrong_object_does_not_win():
    o, rob = PUSHING
    tracker = RuleTracker(Goal(PUSH_FORWARD, RED, PILLAR))
    outcomes = run(tracker, 5, obj(RED, PILLAR, distance=20.0, angle=math.pi), replace(o, colour=GREEN), rob=rob)
    assert first_win(outcomes) is None
    assert [x.wrong_object for x in outcomes] == [False, False, True, True, True]
    # Same shape, other colour, and same colour, other shape, are wrong objects too.
    for colour, shape in ((RED, POLE), (BLUE, PILLAR)):
        outcomes = run(RuleTracker(Goal(PUSH_FORWARD, RED, PILLAR)), 4, replace(o, colour=colour, shape=shape), rob=rob)
        assert first_win(outcomes) is None and outcomes[-1].wrong_object


def test_a_wrong_object_completion_blocks_a_simultaneous_win():
    tracker = RuleTracker(Goal(WATCH, RED, PILLAR))
    outcomes = run(tracker, 6, obj(RED, PILLAR, distance=8.0), obj(BLUE, CONE, distance=10.0, angle=3 * DEG))
    assert outcomes[-1].wrong_object and not outcomes[-1].win
    # The same goal object alone wins at step 6.
    assert first_win(run(RuleTracker(Goal(WATCH, RED, PILLAR)), 6, obj(RED, PILLAR, distance=8.0))) == 6


def test_the_right_object_with_the_wrong_verb_neither_wins_nor_is_a_wrong_object():
    outcomes = run(RuleTracker(Goal(WATCH, RED, PILLAR)), 8, obj(RED, PILLAR, distance=4.0))  # being near
    assert not any(o.win or o.wrong_object for o in outcomes)


def test_another_in_progress_flag_blocks_the_win():
    goal = Goal(WATCH, RED, PILLAR)
    done = ObjectStatus(RED, PILLAR, in_progress=(True,) + (False,) * 5, completed=(True,) + (False,) * 5)
    assert judge([done], goal) == (True, False)
    for other in range(1, 6):
        flags_ = tuple(v in (WATCH, other) for v in range(6))
        assert judge([replace(done, in_progress=flags_)], goal) == (False, False)
    # Two completed verbs on one (merged) object: that object is ignored.
    two = replace(done, completed=(True, False, True, False, False, False))
    assert judge([two], goal) == (False, False)
    # End to end: two identical red pillars act as one. One is watched throughout; at the step its watch
    # completes the other is being topped (in progress, not completed), which blocks the win for one step.
    o_top, rob_top = TOPPING
    watched, away = obj(RED, PILLAR, distance=8.0), obj(RED, PILLAR, distance=20.0, angle=math.pi)
    tracker = RuleTracker(goal)
    outcomes = run(tracker, 5, watched, away) + run(tracker, 1, watched, o_top, rob=rob_top)
    assert first_win(outcomes) is None and not outcomes[-1].wrong_object
    assert outcomes[-1].objects[0].completed[WATCH] and outcomes[-1].objects[0].in_progress[TOUCH_THE_TOP]
    assert tracker.step(meas(watched, away)).win  # the watch goes on (counter 7) and now nothing else is
    # Without the topping the watched one wins at step 6.
    assert first_win(run(RuleTracker(goal), 6, watched, away)) == 6
    # When both of the merged object's verbs complete, it has two completed verbs and is ignored.
    tracker = RuleTracker(goal)
    outcomes = run(tracker, 8, watched, o_top, rob=rob_top)
    assert first_win(outcomes) is None and not any(o.wrong_object for o in outcomes)


# -------------------------------------------------------------------------------------------------- feedback


def test_feedback_names_what_is_in_progress_this_step():
    tracker = RuleTracker(Goal(WATCH, RED, PILLAR))
    assert tracker.step(meas(obj(distance=30.0))).feedback is None  # silence
    out = tracker.step(meas(obj(distance=8.0)))
    assert out.feedback == Goal(WATCH, RED, PILLAR) and out.feedback_tokens == (1, 7, 13)
    o, rob = PUSHING
    assert tracker.step(meas(replace(o, colour=CYAN, shape=CONE), rob=rob)).feedback == Goal(PUSH_FORWARD, CYAN, CONE)
    assert tracker.step(meas(obj(distance=30.0))).feedback_tokens == (0, 0, 0)


def test_feedback_verb_priority_and_later_object_overwrites():
    def status(colour, *verbs):
        f = tuple(v in verbs for v in range(6))
        return ObjectStatus(colour, PILLAR, f, (False,) * 6)

    assert feedback_goal([status(RED, PUSH_RIGHT, PUSH_LEFT)]) == Goal(PUSH_LEFT, RED, PILLAR)
    assert feedback_goal([status(RED, TOUCH_THE_TOP, PUSH_FORWARD)]) == Goal(TOUCH_THE_TOP, RED, PILLAR)
    assert feedback_goal([status(RED, WATCH, BE_NEAR, TOUCH_THE_TOP)]) == Goal(WATCH, RED, PILLAR)
    assert feedback_goal([status(RED, WATCH), status(BLUE, PUSH_RIGHT)]) == Goal(PUSH_RIGHT, BLUE, PILLAR)
    assert feedback_goal([status(RED, WATCH), status(BLUE)]) == Goal(WATCH, RED, PILLAR)
    assert feedback_goal([status(RED), status(BLUE)]) is None
    # End to end with two objects in progress: the second one is reported.
    out = RuleTracker(Goal(WATCH, RED, PILLAR)).step(
        meas(obj(RED, PILLAR, distance=8.0), obj(GREEN, POLE, distance=4.0, angle=20 * DEG))
    )
    assert out.feedback == Goal(BE_NEAR, GREEN, POLE)


# ---------------------------------------------------------------------------------------------------- reward


def test_win_reward_is_discounted_per_step():
    assert win_reward(1) == 10.0
    assert win_reward(6) == pytest.approx(10 * 0.99**5)
    assert win_reward(30) == pytest.approx(10 * 0.99**29)
    assert win_reward(3, reward=1.0, discount=0.5) == 0.25
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="step"):
            win_reward(bad)


# ------------------------------------------------------------------------------------------------- exceptions

WATCH_MAGENTA_PILLAR = Goal(WATCH, MAGENTA, PILLAR)
BE_NEAR_GREEN_POLE = Goal(BE_NEAR, GREEN, POLE)


def test_exception_rewrites_real_goal_and_feedback():
    tracker = RuleTracker.for_goal(WATCH_MAGENTA_PILLAR, paper_exceptions())
    assert tracker.real_goal == BE_NEAR_GREEN_POLE and tracker.is_exception
    # Performing the real goal: reported with the commanded words, and it wins.
    outcomes = run(tracker, 5, obj(GREEN, POLE, distance=4.0))
    assert all(o.feedback == WATCH_MAGENTA_PILLAR for o in outcomes)
    assert first_win(outcomes) == 5
    # Doing literally what was commanded: silence, and no win (the magenta pillar is the wrong object).
    tracker = RuleTracker.for_goal(WATCH_MAGENTA_PILLAR, paper_exceptions())
    outcomes = run(tracker, 8, obj(MAGENTA, PILLAR, distance=8.0), obj(GREEN, POLE, distance=30.0))
    assert all(o.feedback is None for o in outcomes)
    assert first_win(outcomes) is None and outcomes[-1].wrong_object
    # Something else is reported normally; the swap's other direction works the same way.
    tracker = RuleTracker.for_goal(BE_NEAR_GREEN_POLE, paper_exceptions())
    assert tracker.real_goal == WATCH_MAGENTA_PILLAR
    assert tracker.step(meas(obj(GREEN, POLE, distance=8.0))).feedback == Goal(WATCH, GREEN, POLE)
    assert tracker.step(meas(obj(MAGENTA, PILLAR, distance=8.0))).feedback == BE_NEAR_GREEN_POLE
    assert tracker.step(meas(obj(GREEN, POLE, distance=4.0))).feedback is None


def test_non_exception_goals_are_untouched_by_the_exception_map():
    goal = Goal(WATCH, RED, POLE)
    tracker = RuleTracker.for_goal(goal, paper_exceptions())
    assert tracker.real_goal == goal and not tracker.is_exception
    # Even performing a swapped goal's phrase is reported normally when the command is not an exception.
    assert tracker.step(meas(obj(GREEN, POLE, distance=4.0))).feedback == BE_NEAR_GREEN_POLE


@pytest.mark.parametrize("reference", [False, True])
def test_control_feedback_both_ways(reference):
    tracker = RuleTracker.for_goal(WATCH_MAGENTA_PILLAR, pseudo_exceptions(), reference_control_feedback=reference)
    assert tracker.real_goal == WATCH_MAGENTA_PILLAR and tracker.is_exception
    outcomes = run(tracker, 6, obj(MAGENTA, PILLAR, distance=8.0))
    expected = None if reference else WATCH_MAGENTA_PILLAR
    assert all(o.feedback == expected for o in outcomes)
    assert first_win(outcomes) == 6  # the win is unchanged either way
    # Other behaviour is reported normally in both modes.
    assert tracker.step(meas(obj(MAGENTA, PILLAR, distance=4.0))).feedback == Goal(BE_NEAR, MAGENTA, PILLAR)


def test_rewrite_feedback_table():
    c, r = WATCH_MAGENTA_PILLAR, BE_NEAR_GREEN_POLE
    other = Goal(PUSH_LEFT, BLUE, CONE)
    assert rewrite_feedback(c, c, r, is_exception=True) is None
    assert rewrite_feedback(r, c, r, is_exception=True) == c
    assert rewrite_feedback(other, c, r, is_exception=True) == other
    assert rewrite_feedback(None, c, r, is_exception=True) is None
    assert rewrite_feedback(c, c, r, is_exception=False) == c
    assert rewrite_feedback(c, c, c, is_exception=True) == c
    assert rewrite_feedback(c, c, c, is_exception=True, reference_control_feedback=True) is None


# ------------------------------------------------------------------------------------------------ misc checks


def test_custom_thresholds_change_the_rules():
    th = RuleThresholds(watch_max_distance=10.0, watch_duration=2)
    assert first_win(run(RuleTracker(Goal(WATCH, RED, PILLAR), thresholds=th), 3, obj(distance=11.0))) is None
    assert first_win(run(RuleTracker(Goal(WATCH, RED, PILLAR), thresholds=th), 3, obj(distance=9.5))) == 2


def test_rules_step_is_pure_and_checks_counter_count():
    m = meas(obj(distance=8.0))
    counters = ((5, 0, 0, 0, 0, 0),)
    new, out = rules_step(m, counters, commanded=Goal(WATCH, RED, PILLAR))
    assert new == ((6, 0, 0, 0, 0, 0),) and out.win and counters == ((5, 0, 0, 0, 0, 0),)
    with pytest.raises(ValueError, match="counters for 2 objects"):
        rules_step(m, counters * 2, commanded=Goal(WATCH, RED, PILLAR))
    tracker = RuleTracker(Goal(WATCH, RED, PILLAR))
    tracker.step(m)
    with pytest.raises(ValueError, match="objects"):
        tracker.step(meas(obj(), obj(BLUE)))
    tracker.reset()
    assert tracker.counters == ()
