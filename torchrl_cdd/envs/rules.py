"""The success rules of the six verbs: in-progress flags, durations, the win test, the feedback voice and the reward.

Pure Python, no PyBullet: every function takes the :class:`~torchrl_cdd.envs.measurements.StepMeasurements` the
arena reports after an agent step, so tests can build any situation by hand. The numbers and the order of the
rules follow the reference implementation's ``Arena.rewards`` (reference_code.rst §1.10-§1.12, §2.4); the paper's
"Definitions of actions" and "Constraints in Performing Actions" (Supplementary Materials) state the intent.

One step of the rules:

1. :func:`verb_conditions` evaluates each verb's condition for one object (table of reference_code.rst §1.10).
2. :func:`prioritise` applies the three constraint rules in order: the largest push among push forward / left /
   right; be near cancels watch; touch the top cancels the pushes.
3. :func:`update_durations` counts consecutive steps per object and verb (+1, or back to 0); a verb is
   *completed* while its counter is at least the verb's duration (counters are not reset after completion).
4. :func:`merge_objects` merges identical (colour, shape) objects with OR, as the reference keys objects by name.
5. :func:`judge` runs the win test on the *real* goal (reference_code.rst §1.10 "Win test").
6. :func:`feedback_goal` names what is in progress (reference_code.rst §1.11) and :func:`rewrite_feedback` applies the
   exception rules (§2.4).
7. :func:`win_reward` is 10 * 0.99^(k-1) at the 1-based step k of a win (§1.12).

:func:`rules_step` chains all of these as one pure function; :class:`RuleTracker` keeps the duration counters of
an episode and calls it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from torchrl_cdd.envs.measurements import ObjectMeasurement, RobotMeasurement, StepMeasurements
from torchrl_cdd.language import SILENCE_TOKENS, VERBS, ExceptionMap, Goal

__all__ = [
    "WATCH",
    "BE_NEAR",
    "TOUCH_THE_TOP",
    "PUSH_FORWARD",
    "PUSH_LEFT",
    "PUSH_RIGHT",
    "NUM_VERBS",
    "VerbFlags",
    "RuleThresholds",
    "ObjectStatus",
    "StepOutcome",
    "verb_conditions",
    "prioritise",
    "object_flags",
    "update_durations",
    "completed_verbs",
    "merge_objects",
    "judge",
    "feedback_goal",
    "rewrite_feedback",
    "win_reward",
    "rules_step",
    "RuleTracker",
]

#: Verb indices (the order of :data:`torchrl_cdd.language.VERBS`, which is also the feedback priority order).
WATCH, BE_NEAR, TOUCH_THE_TOP, PUSH_FORWARD, PUSH_LEFT, PUSH_RIGHT = range(6)
NUM_VERBS = len(VERBS)

#: One boolean per verb, indexed by verb index.
VerbFlags = tuple[bool, bool, bool, bool, bool, bool]
#: One consecutive-step counter per verb, indexed by verb index.
VerbCounters = tuple[int, int, int, int, int, int]

_NO_FLAGS: VerbFlags = (False,) * NUM_VERBS  # type: ignore[assignment]
_ZERO_COUNTERS: VerbCounters = (0,) * NUM_VERBS  # type: ignore[assignment]


@dataclass(frozen=True)
class RuleThresholds:
    """Thresholds of the six verbs (reference_code.rst §1.10; reference ``utils.py`` defaults).

    Angles are in radians and compared as ``|angle| <= max``; distances and heights in world units; movements in
    world units per agent step; wheel speeds in the action's units (abs(speed) <= 10); the yaw speed in rad/s. All
    comparisons are inclusive, as in the reference.

    ``watch_max_distance`` is 12, the reference value that produced the paper's figures. The paper's text says the
    robot watches "between 6 and 10 meters"; the lower bound 6 comes from *be near* pre-empting *watch*
    (:func:`prioritise`), the upper bound 10 is not what the code used.

    Attributes:
        watch_max_angle: abs(angle) <= pi/12 (15 deg, "facing the object", paper "Definitions of actions").
        watch_max_distance: distance <= 12 (reference; the paper's text says 10).
        watch_duration: 6 consecutive steps.
        be_near_max_angle: abs(angle) <= pi/6 (30 deg).
        be_near_max_distance: distance <= 6.
        be_near_duration: 5 consecutive steps.
        top_min_hand_height: hand-centre height >= 3.75 (the object tops are at about 3.745).
        top_max_angle: abs(angle) <= pi/3 (60 deg).
        top_duration: 3 consecutive steps.
        push_forward_min_movement: forward displacement >= 0.1 per step.
        push_forward_max_angle: abs(angle) <= pi/12 (the watch angle).
        push_forward_duration: 3 consecutive steps.
        push_sideways_min_movement: leftward displacement >= 0.2 (push left) or <= -0.2 (push right).
        push_sideways_max_angle: abs(angle) <= pi/3.
        push_sideways_max_wheel_speed: max(abs(left wheel), abs(right wheel)) <= 5 (the arm must do the pushing).
        push_sideways_min_yaw_speed: abs(arm yaw speed) >= 0.01 rad/s.
        push_sideways_duration: 3 consecutive steps (push left and push right).
    """

    watch_max_angle: float = math.pi / 12
    watch_max_distance: float = 12.0
    watch_duration: int = 6
    be_near_max_angle: float = math.pi / 6
    be_near_max_distance: float = 6.0
    be_near_duration: int = 5
    top_min_hand_height: float = 3.75
    top_max_angle: float = math.pi / 3
    top_duration: int = 3
    push_forward_min_movement: float = 0.1
    push_forward_max_angle: float = math.pi / 12
    push_forward_duration: int = 3
    push_sideways_min_movement: float = 0.2
    push_sideways_max_angle: float = math.pi / 3
    push_sideways_max_wheel_speed: float = 5.0
    push_sideways_min_yaw_speed: float = 0.01
    push_sideways_duration: int = 3

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if name.endswith("_duration"):
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise ValueError(f"RuleThresholds.{name} must be an int >= 1, got {value!r}")
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                    raise ValueError(f"RuleThresholds.{name} must be a finite number, got {value!r}")
                if name.endswith("_angle") and not 0 <= value <= math.pi:
                    raise ValueError(f"RuleThresholds.{name} must be an angle in [0, pi], got {value!r}")

    @property
    def durations(self) -> VerbCounters:
        """Consecutive steps needed per verb, indexed by verb index."""
        return (
            self.watch_duration,
            self.be_near_duration,
            self.top_duration,
            self.push_forward_duration,
            self.push_sideways_duration,
            self.push_sideways_duration,
        )


@dataclass(frozen=True)
class ObjectStatus:
    """The rules' view of one object (or of several identical ones, merged) after a step.

    Attributes:
        colour, shape: the object's identity.
        in_progress: the prioritised in-progress flag of each verb this step.
        completed: whether each verb's consecutive-step counter has reached its duration.
    """

    colour: int
    shape: int
    in_progress: VerbFlags
    completed: VerbFlags

    @property
    def object(self) -> tuple[int, int]:
        return (self.colour, self.shape)


@dataclass(frozen=True)
class StepOutcome:
    """What the rules decide about one agent step.

    Attributes:
        objects: one :class:`ObjectStatus` per distinct (colour, shape), in the order the objects first appear.
        win: the real goal was completed this step (reference_code.rst §1.10 "Win test").
        wrong_object: some object other than the real goal's completed exactly one verb (forces ``win=False``).
        feedback: the goal the feedback voice names after this step (``None`` for silence), exceptions applied.
    """

    objects: tuple[ObjectStatus, ...]
    win: bool
    wrong_object: bool
    feedback: Goal | None

    @property
    def feedback_tokens(self) -> tuple[int, int, int]:
        """The feedback voice as three token ids (silence is ``(0, 0, 0)``)."""
        return SILENCE_TOKENS if self.feedback is None else self.feedback.tokens


def verb_conditions(
    obj: ObjectMeasurement, robot: RobotMeasurement, thresholds: RuleThresholds = RuleThresholds()
) -> VerbFlags:
    """Each verb's condition for one object this step, *before* prioritisation (reference_code.rst §1.10 table)."""
    th = thresholds
    angle = abs(obj.angle)
    touching = bool(obj.touching)
    watching = angle <= th.watch_max_angle and not touching and obj.distance <= th.watch_max_distance
    being_near = angle <= th.be_near_max_angle and not touching and obj.distance <= th.be_near_max_distance
    topping = (
        touching and not obj.touching_body and robot.hand_height >= th.top_min_hand_height and angle <= th.top_max_angle
    )
    pushing = touching and obj.movement_forward >= th.push_forward_min_movement and angle <= th.push_forward_max_angle
    sideways_ok = (
        touching
        and angle <= th.push_sideways_max_angle
        and max(abs(robot.left_wheel_speed), abs(robot.right_wheel_speed)) <= th.push_sideways_max_wheel_speed
        and abs(robot.yaw_speed) >= th.push_sideways_min_yaw_speed
    )
    lefting = sideways_ok and obj.movement_left >= th.push_sideways_min_movement
    righting = sideways_ok and obj.movement_left <= -th.push_sideways_min_movement
    return (bool(watching), bool(being_near), bool(topping), bool(pushing), bool(lefting), bool(righting))


def prioritise(flags: Sequence[bool], obj: ObjectMeasurement) -> VerbFlags:
    """Apply the constraint rules, in the reference's order (reference_code.rst §1.10 "Prioritisation"):

    1. If more than one of push forward / push left / push right holds, keep only the one with the largest
       movement (forward displacement for push forward, abs(leftward displacement) for left and right). On an exact
       tie the earlier verb (push forward) is kept.
    2. Be near cancels watch (so a watch needs a distance in (6, 12]).
    3. Touch the top cancels the three pushes.
    """
    f = [bool(x) for x in flags]
    if len(f) != NUM_VERBS:
        raise ValueError(f"expected {NUM_VERBS} verb flags, got {len(f)}")
    pushes = [
        (v, m)
        for v, m in (
            (PUSH_FORWARD, obj.movement_forward),
            (PUSH_LEFT, obj.movement_left),
            (PUSH_RIGHT, abs(obj.movement_left)),
        )
        if f[v]
    ]
    if len(pushes) > 1:
        best = max(pushes, key=lambda vm: vm[1])[0]  # max keeps the first of equal maxima
        for v, _ in pushes:
            f[v] = v == best
    if f[BE_NEAR]:
        f[WATCH] = False
    if f[TOUCH_THE_TOP]:
        f[PUSH_FORWARD] = f[PUSH_LEFT] = f[PUSH_RIGHT] = False
    return tuple(f)  # type: ignore[return-value]


def object_flags(
    obj: ObjectMeasurement, robot: RobotMeasurement, thresholds: RuleThresholds = RuleThresholds()
) -> VerbFlags:
    """The prioritised in-progress flags of one object this step."""
    return prioritise(verb_conditions(obj, robot, thresholds), obj)


def update_durations(counters: Sequence[int], flags: Sequence[bool]) -> VerbCounters:
    """Consecutive-step counters after a step: +1 where the verb is in progress, 0 where it is not."""
    if len(counters) != NUM_VERBS or len(flags) != NUM_VERBS:
        raise ValueError(f"expected {NUM_VERBS} counters and flags, got {len(counters)} and {len(flags)}")
    return tuple(int(c) + 1 if f else 0 for c, f in zip(counters, flags, strict=True))  # type: ignore[return-value]


def completed_verbs(counters: Sequence[int], thresholds: RuleThresholds = RuleThresholds()) -> VerbFlags:
    """Whether each counter has reached its verb's duration (stays true while the verb goes on)."""
    return tuple(int(c) >= d for c, d in zip(counters, thresholds.durations, strict=True))  # type: ignore[return-value]


def merge_objects(statuses: Sequence[ObjectStatus]) -> tuple[ObjectStatus, ...]:
    """Merge statuses of identical (colour, shape) objects with OR, keeping first-appearance order.

    The reference keys objects by their names, so two identical objects act as one (reference_code.rst §1.10).
    """
    merged: dict[tuple[int, int], ObjectStatus] = {}
    for s in statuses:
        old = merged.get(s.object)
        if old is None:
            merged[s.object] = s
        else:
            merged[s.object] = ObjectStatus(
                s.colour,
                s.shape,
                tuple(a or b for a, b in zip(old.in_progress, s.in_progress, strict=True)),  # type: ignore[arg-type]
                tuple(a or b for a, b in zip(old.completed, s.completed, strict=True)),  # type: ignore[arg-type]
            )
    return tuple(merged.values())


def judge(objects: Sequence[ObjectStatus], real_goal: Goal) -> tuple[bool, bool]:
    """The win test (reference_code.rst §1.10): returns ``(win, wrong_object)``.

    Only objects with *exactly one* completed verb count:

    * the real goal's object wins if that verb is the goal's verb and none of the object's *other* in-progress
      flags is true this step;
    * any other object sets ``wrong_object``, which forces ``win = False`` (no reward; the reference's
      ``wrong_object_punishment`` is 0).

    "Other flags" are those of the goal object, as in the reference. After :func:`prioritise` one object can have
    at most one flag, so this only bites for merged identical objects or hand-built statuses.
    """
    win = wrong_object = False
    for s in objects:
        if sum(s.completed) != 1:
            continue
        if s.object == real_goal.object:
            v = real_goal.verb
            others = any(f for i, f in enumerate(s.in_progress) if i != v)
            if s.completed[v] and not others:
                win = True
        else:
            wrong_object = True
    if wrong_object:
        win = False
    return win, wrong_object


def feedback_goal(objects: Sequence[ObjectStatus]) -> Goal | None:
    """The phrase the feedback voice names, before exceptions (reference_code.rst §1.11).

    For each object with any in-progress flag, the phrase is (verb, its colour, its shape), the verb picked by
    priority watch > be near > touch the top > push forward > push left > push right (verb index order). An object
    later in the order overwrites an earlier one. ``None`` (silence) if nothing is in progress.
    """
    out: Goal | None = None
    for s in objects:
        for verb, flag in enumerate(s.in_progress):
            if flag:
                out = Goal(verb, s.colour, s.shape)
                break
    return out


def rewrite_feedback(
    feedback: Goal | None,
    commanded: Goal,
    real_goal: Goal,
    *,
    is_exception: bool,
    reference_control_feedback: bool = False,
) -> Goal | None:
    """Apply the exception rules to the feedback voice (reference_code.rst §2.4).

    For a commanded goal that the exception map rewrites (``is_exception``):

    * doing what the commanded words literally say is reported as silence;
    * performing the real goal is reported with the commanded words;
    * everything else is reported normally.

    In the pseudo-exception control the commanded goal maps to itself: performing it is reported with its own
    (normal) name. The reference checks "equals the command" first and so reports *silence* there (quirk #6);
    ``reference_control_feedback=True`` reproduces that.
    """
    if feedback is None or not is_exception:
        return feedback
    is_control = commanded == real_goal
    if feedback == commanded and (not is_control or reference_control_feedback):
        return None
    if feedback == real_goal:
        return commanded
    return feedback


def win_reward(step: int, *, reward: float = 10.0, discount: float = 0.99) -> float:
    """Extrinsic reward of a win at 1-based episode step ``step``: ``reward * discount**(step - 1)`` (§1.12)."""
    if isinstance(step, bool) or not isinstance(step, int) or step < 1:
        raise ValueError(f"step must be a 1-based int, got {step!r}")
    return float(reward) * float(discount) ** (step - 1)


def rules_step(
    measurements: StepMeasurements,
    counters: Sequence[Sequence[int]],
    *,
    commanded: Goal,
    real_goal: Goal | None = None,
    is_exception: bool = False,
    thresholds: RuleThresholds = RuleThresholds(),
    reference_control_feedback: bool = False,
) -> tuple[tuple[VerbCounters, ...], StepOutcome]:
    """One step of the rules as a pure function.

    Args:
        measurements: what the arena measured over the step.
        counters: the consecutive-step counters per object (in the order of ``measurements.objects``) before the
            step.
        commanded: the goal the command voice carries.
        real_goal: the goal the reward and win use (defaults to ``commanded``).
        is_exception: the commanded goal is in the episode's exception map (also true in the control).
        thresholds: the verbs' thresholds.
        reference_control_feedback: reproduce the reference's silence in the control (see
            :func:`rewrite_feedback`).

    Returns:
        The counters after the step and the :class:`StepOutcome`.
    """
    real = commanded if real_goal is None else real_goal
    objs = measurements.objects
    if len(counters) != len(objs):
        raise ValueError(f"got counters for {len(counters)} objects but measurements of {len(objs)}")
    new_counters: list[VerbCounters] = []
    statuses: list[ObjectStatus] = []
    for obj, c in zip(objs, counters, strict=True):
        flags = object_flags(obj, measurements.robot, thresholds)
        nc = update_durations(c, flags)
        new_counters.append(nc)
        statuses.append(ObjectStatus(obj.colour, obj.shape, flags, completed_verbs(nc, thresholds)))
    merged = merge_objects(statuses)
    win, wrong_object = judge(merged, real)
    fb = rewrite_feedback(
        feedback_goal(merged),
        commanded,
        real,
        is_exception=is_exception,
        reference_control_feedback=reference_control_feedback,
    )
    return tuple(new_counters), StepOutcome(merged, win, wrong_object, fb)


@dataclass
class RuleTracker:
    """The rules over one episode: holds the per-object, per-verb duration counters.

    Args:
        commanded: the goal the command voice carries.
        real_goal: the goal the reward and win use; ``None`` means ``commanded``.
        is_exception: the commanded goal is in the exception map (see :func:`rewrite_feedback`).
        thresholds: the verbs' thresholds.
        reference_control_feedback: reproduce the reference's silence in the control (quirk #6).

    Examples:
        >>> tracker = RuleTracker.for_goal(Goal.parse("watch red pillar"))
        >>> tracker.counters  # set on the first step, one row per object
        ()
    """

    commanded: Goal
    real_goal: Goal | None = None
    is_exception: bool = False
    thresholds: RuleThresholds = field(default_factory=RuleThresholds)
    reference_control_feedback: bool = False
    counters: tuple[VerbCounters, ...] = ()

    def __post_init__(self) -> None:
        if self.real_goal is None:
            self.real_goal = self.commanded

    @classmethod
    def for_goal(
        cls,
        commanded: Goal,
        exceptions: ExceptionMap | None = None,
        *,
        thresholds: RuleThresholds | None = None,
        reference_control_feedback: bool = False,
    ) -> RuleTracker:
        """A tracker for a commanded goal under an exception map (``None``: no exceptions)."""
        real = commanded if exceptions is None else exceptions.real_goal(commanded)
        return cls(
            commanded,
            real,
            is_exception=exceptions is not None and exceptions.is_exception(commanded),
            thresholds=thresholds if thresholds is not None else RuleThresholds(),
            reference_control_feedback=reference_control_feedback,
        )

    def reset(self) -> None:
        """Zero the counters (they are re-created on the next step)."""
        self.counters = ()

    def step(self, measurements: StepMeasurements) -> StepOutcome:
        """Apply the rules to one step's measurements and advance the counters."""
        counters = self.counters or (_ZERO_COUNTERS,) * len(measurements.objects)
        self.counters, outcome = rules_step(
            measurements,
            counters,
            commanded=self.commanded,
            real_goal=self.real_goal,
            is_exception=self.is_exception,
            thresholds=self.thresholds,
            reference_control_feedback=self.reference_control_feedback,
        )
        return outcome
