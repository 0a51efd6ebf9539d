"""Scripted oracle controllers for the six verbs: they read privileged state (poses) from the arena.

They show that every verb can be done under the real rules (:mod:`torchrl_cdd.envs.rules`), give demos and test
fixtures, and bound the success rate a learner can reach. They are *not* the paper's agent, which sees only its
sensors.

How each verb is done (thresholds from reference_code.rst §1.10):

* **watch**: turn to face the goal object and keep it between about 7 and 11 away (watch needs (6, 12]; inside 6 it
  would count as *be near*), backing away if it started too close. Arm in its mid pose, clear of everything.
* **be near**: face it and stop about 4.3 away (near needs <= 6 and no touching).
* **touch the top**: back off so that the object is out of the hand's reach, set the arm to pitch -0.45 (hand-centre
  height about 4.3 >= 3.75, and the paddle's lower rear edge about 0.6 below the object tops at 3.745), then creep
  forward so that the paddle meets the object's top edge and keeps touching it, the body well clear.
* **push forward**: face it and drive into it with the body at 0.7 units per step (>= 0.1 per step needed),
  steering at its centre; the hand stays above the object tops.
* **push left / push right**: park so that the lowered paddle, yawed fully to the right (left), stands just beside
  the object, lower it, stop the wheels (<= 5 needed) and sweep the yaw joint across, commanding 3 rad/s: the
  paddle pushes the object along an arc, typically 0.35 units per step sideways (>= 0.2 needed). (With one solver
  iteration, reference_code.rst §1.1, the 110-mass object holds the light arm back to about a quarter of its commanded
  speed.)

The controllers are proportional: they command end speeds that would close about 60 % of the remaining distance
or angle error within one step. The arena ramps every speed linearly from the measured one to the commanded one
over the substeps (reference_code.rst §1.4), which adds a lag of about half a step; at that gain the loop settles without
ringing.

Entry points: :class:`OracleController` (``act()`` gives the next action), :func:`run_oracle_episode` (one episode
in a :class:`~torchrl_cdd.envs.cdd_env.CDDEnv`) and :func:`oracle_success_table`; ``python -m
torchrl_cdd.envs.scripted --episodes 30`` prints the per-verb success table.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from torchrl_cdd.envs import urdf
from torchrl_cdd.envs.arena import Arena
from torchrl_cdd.language import VERBS, Goal

if TYPE_CHECKING:
    from torchrl_cdd.envs.cdd_env import CDDEnv

__all__ = [
    "OracleController",
    "OracleEpisode",
    "run_oracle_episode",
    "oracle_success_table",
    "main",
]

WATCH, BE_NEAR, TOUCH_THE_TOP, PUSH_FORWARD, PUSH_LEFT, PUSH_RIGHT = range(6)

_MID_PITCH = sum(urdf.PITCH_LIMITS) / 2
_TOP_PITCH = -0.45
_SWEEP_PITCH = -0.02  # lowered, the paddle's bottom ~0.3 above the floor and above the 0.25-thick base discs
_SWEEP_SPEED = 3.0  # rad/s commanded; the pushed object holds the paddle back to about 0.7 rad/s
_SWEEP_GAP = 0.35  # clearance between the lowered paddle's side face and the object before the sweep
_HAND_RADIUS = 4.7  # radial distance of the paddle's centre from the yaw axis (reference_code.rst §1.3)


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


@dataclass
class _Plan:
    goal: Goal
    target: int
    phase: str = "start"
    steps: int = 0
    sweep_bearing: float = 0.0
    sweep_distance: float = 0.0


class OracleController:
    """A privileged-state controller that carries out the real goal's verb on the real goal's object.

    Args:
        source: an :class:`~torchrl_cdd.envs.arena.Arena`, or an environment with an ``arena`` attribute (and
            ``real_goal``), such as :class:`~torchrl_cdd.envs.cdd_env.CDDEnv` or its ``CDDCore``.

    Call :meth:`reset` at each episode start (``act`` also restarts its plan when the goal changes), then
    :meth:`act` once per step; it returns a float32 action (4,) in [-1, 1].
    """

    def __init__(self, source: object) -> None:
        if isinstance(source, Arena):
            self.arena, self._env = source, None
        elif isinstance(getattr(source, "arena", None), Arena):
            self.arena, self._env = source.arena, source
        else:
            raise TypeError(f"source must be an Arena or have an Arena at .arena, got {type(source).__name__}")
        self._plan: _Plan | None = None

    # ---------------------------------------------------------------------------------------------- public
    def reset(self, goal: Goal | None = None) -> None:
        """Start a new plan for ``goal`` (default: the environment's real goal)."""
        goal = self._resolve_goal(goal)
        self._plan = _Plan(goal=goal, target=self._target_index(goal))

    def act(self, goal: Goal | None = None) -> np.ndarray:
        """The next action (float32 (4,) in [-1, 1]) for ``goal`` (default: the environment's real goal)."""
        goal = self._resolve_goal(goal)
        if self._plan is None or self._plan.goal != goal:
            self.reset(goal)
        plan = self._plan
        assert plan is not None
        verb = goal.verb
        if verb == WATCH:
            action = self._watch(plan)
        elif verb == BE_NEAR:
            action = self._be_near(plan)
        elif verb == TOUCH_THE_TOP:
            action = self._touch_top(plan)
        elif verb == PUSH_FORWARD:
            action = self._push_forward(plan)
        else:
            action = self._push_sideways(plan, left=verb == PUSH_LEFT)
        plan.steps += 1
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)

    # ---------------------------------------------------------------------------------------------- state
    def _resolve_goal(self, goal: Goal | None) -> Goal:
        if goal is not None:
            return goal
        if self._env is None:
            raise ValueError("an Arena has no goal: pass goal= to act()/reset()")
        return self._env.real_goal

    def _target_index(self, goal: Goal) -> int:
        matches = [i for i, obj in enumerate(self.arena.objects) if obj == (goal.colour, goal.shape)]
        if not matches:
            raise ValueError(f"no {goal.colour, goal.shape} (colour, shape) object in the arena for goal {goal}")
        if len(matches) == 1:
            return matches[0]
        x, y, _ = self.arena.robot_pose()
        poses = self.arena.object_poses()
        return min(matches, key=lambda i: math.hypot(poses[i][0] - x, poses[i][1] - y))

    def _relative(self, plan: _Plan) -> tuple[float, float]:
        """(distance, bearing) of the target from the robot; bearing > 0 means to the robot's left."""
        x, y, yaw = self.arena.robot_pose()
        ox, oy, _ = self.arena.object_poses()[plan.target]
        return math.hypot(ox - x, oy - y), _wrap(math.atan2(oy - y, ox - x) - yaw)

    # ---------------------------------------------------------------------------------------------- low level
    @property
    def _step_time(self) -> float:
        return self.arena.n_substeps * self.arena.time_step

    def _wheels(self, forward: float, turn: float, max_speed: float | None = None) -> tuple[float, float]:
        """Wheel actions whose end speeds would move ``forward`` units and turn ``turn`` radians per step.

        A proportional speed command: the arena ramps the speeds linearly over the substeps (reference_code.rst §1.4), so
        callers pass a fraction (about 0.6) of the remaining error, which settles without ringing.
        """
        v1, w1 = forward / self._step_time, turn / self._step_time
        half = w1 / (2 * self.arena.angular_scaler)
        left, right = v1 - half, v1 + half
        cap = self.arena.max_wheel_speed if max_speed is None else max_speed
        big = max(abs(left), abs(right))
        if big > cap:
            left, right = left * cap / big, right * cap / big
        return left / self.arena.max_wheel_speed, right / self.arena.max_wheel_speed

    def _arm(self, yaw: float, pitch: float, gain: float = 0.6) -> tuple[float, float]:
        """Joint actions: end speeds that would close ``gain`` of the angle errors in one step."""
        q = self.arena.arm_angles()
        vmax = self.arena.max_joint_speed
        out = []
        for target, angle in zip((yaw, pitch), q, strict=True):
            end = gain * (target - angle) / self._step_time
            out.append(max(-vmax, min(vmax, end)) / vmax)
        return out[0], out[1]

    def _face(self, bearing: float, gain: float = 0.6) -> float:
        return gain * bearing

    # ---------------------------------------------------------------------------------------------- verbs
    def _watch(self, plan: _Plan) -> Sequence[float]:
        d, phi = self._relative(plan)
        forward = 0.0
        if abs(phi) < math.pi / 2:  # only move along the heading while roughly facing the object
            if d < 7.2:
                forward = -min(0.8, 0.6 * (7.8 - d)) * math.cos(phi)
            elif d > 11.0:
                forward = min(0.8, 0.6 * (d - 9.0)) * math.cos(phi)
        left, right = self._wheels(forward, self._face(phi))
        return (left, right, *self._arm(0.0, _MID_PITCH))

    def _be_near(self, plan: _Plan) -> Sequence[float]:
        d, phi = self._relative(plan)
        forward = 0.0
        if abs(phi) < math.pi / 3:
            forward = float(np.clip(0.6 * (d - 4.3), -0.8, 0.8)) * math.cos(phi)
        left, right = self._wheels(forward, self._face(phi))
        return (left, right, *self._arm(0.0, _MID_PITCH))

    def _touch_top(self, plan: _Plan) -> Sequence[float]:
        d, phi = self._relative(plan)
        shape = self.arena.objects[plan.target][1]
        top_radius = urdf.shape_max_radius(shape, urdf.OBJECT_HEIGHT - 0.6, urdf.OBJECT_HEIGHT)
        clear = top_radius + 5.9  # object centre distance at which the lowered paddle cannot reach it
        if plan.phase == "start":
            plan.phase = "back off" if d < clear else "creep"
        forward, pitch = 0.0, _MID_PITCH
        if plan.phase == "back off":
            if abs(phi) < math.pi / 2:
                forward = -min(0.8, 0.6 * (clear + 0.4 - d)) * math.cos(phi)
            if d >= clear and abs(phi) < 0.2:
                plan.phase = "creep"
        if plan.phase == "creep":
            pitch = _TOP_PITCH
            if abs(self.arena.arm_angles()[1] - _TOP_PITCH) < 0.1 and abs(phi) < 0.3:
                forward = 0.3
        left, right = self._wheels(forward, self._face(phi))
        return (left, right, *self._arm(0.0, pitch))

    def _push_forward(self, plan: _Plan) -> Sequence[float]:
        d, phi = self._relative(plan)
        forward = 0.0
        if abs(phi) < 0.15:
            forward = 0.7
        elif abs(phi) < math.pi / 4:
            forward = 0.2
        left, right = self._wheels(forward, self._face(phi))
        return (left, right, *self._arm(0.0, _MID_PITCH))

    def _sweep_start(self, shape: int, left: bool) -> tuple[float, float, float]:
        """(arm yaw, object bearing, object distance) at which the lowered paddle stands beside the object."""
        yaw_lo, yaw_hi = urdf.YAW_LIMITS
        start_yaw = yaw_lo if left else yaw_hi  # pushing left starts from the right and sweeps leftward
        # the lowered paddle's bottom, as a height above the object's base centre (both stand on the floor)
        body_centre = 1.0 + urdf.SLAB_THICKNESS / 2
        hand_low = body_centre + urdf.PITCH_PIVOT_HEIGHT + urdf.HAND_CENTRE_OFFSET[2] - urdf.HAND_EXTENT[2]
        radius = urdf.shape_max_radius(shape, hand_low - urdf.OBJECT_BASE_HALF_HEIGHT, urdf.OBJECT_HEIGHT)
        side = urdf.HAND_EXTENT[1] + radius + _SWEEP_GAP
        u, v = _HAND_RADIUS, side if left else -side
        bearing = start_yaw + math.atan2(v, u)
        return start_yaw, bearing, math.hypot(u, v)

    def _push_sideways(self, plan: _Plan, left: bool) -> Sequence[float]:
        d, phi = self._relative(plan)
        shape = self.arena.objects[plan.target][1]
        start_yaw, bearing, distance = self._sweep_start(shape, left)
        yaw_now, pitch_now = self.arena.arm_angles()
        if plan.phase == "start":
            plan.phase = "align"
        if plan.phase == "align":
            # face the object, then fix the distance, then turn so that it sits at the sweep's start bearing
            err_d = d - distance
            turn_to = phi if abs(err_d) > 0.25 else phi - bearing
            forward = 0.0
            if abs(phi) < math.pi / 3:
                forward = float(np.clip(0.6 * err_d, -0.8, 0.8)) * math.cos(phi)
            lw, rw = self._wheels(forward, self._face(turn_to))
            v, w = self.arena.base_velocity()
            aligned = abs(err_d) < 0.25 and abs(phi - bearing) < 0.04 and abs(yaw_now - start_yaw) < 0.05
            if aligned and abs(v) < 0.5 and abs(w) < 0.3:
                plan.phase = "lower"
            return (lw, rw, *self._arm(start_yaw, _MID_PITCH))
        if plan.phase == "lower":
            lw, rw = self._wheels(0.0, 0.0)
            if abs(pitch_now - _SWEEP_PITCH) < 0.08:
                plan.phase = "sweep"
            else:
                return (lw, rw, *self._arm(start_yaw, _SWEEP_PITCH, gain=0.8))
        # sweep: wheels stopped, yaw at constant speed toward the other limit, pitch held low
        lw, rw = self._wheels(0.0, 0.0, max_speed=4.0)
        direction = 1.0 if left else -1.0
        _, pitch_action = self._arm(yaw_now, _SWEEP_PITCH)
        return (lw, rw, direction * _SWEEP_SPEED / self.arena.max_joint_speed, pitch_action)


@dataclass(frozen=True)
class OracleEpisode:
    """The outcome of one oracle episode."""

    goal: Goal
    seed: int
    success: bool
    steps: int
    reward: float


def run_oracle_episode(env: CDDEnv, goal: Goal | Sequence[int] | None = None, seed: int | None = None) -> OracleEpisode:
    """Run one episode of ``env`` (a :class:`~torchrl_cdd.envs.cdd_env.CDDEnv`) with the oracle.

    Args:
        env: the environment (TorchRL ``EnvBase`` with ``arena`` and ``real_goal``).
        goal: the *commanded* goal (a :class:`~torchrl_cdd.language.Goal` or (verb, colour, shape)); sampled by
            the environment when ``None``.
        seed: reseeds the environment first (object placement and, without ``goal``, the goal).
    """
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import step_mdp

    from torchrl_cdd import keys

    if seed is not None:
        env.set_seed(int(seed))
    if goal is None:
        td = env.reset()
    else:
        g = goal if isinstance(goal, Goal) else Goal(*[int(v) for v in goal])
        td = env.reset(TensorDict({keys.GOAL: torch.tensor([g.verb, g.colour, g.shape])}, batch_size=[]))
    oracle = OracleController(env)
    oracle.reset()
    real = env.real_goal
    steps, reward, success = 0, 0.0, False
    while True:
        td[keys.ACTION] = torch.as_tensor(oracle.act(), dtype=torch.float32)
        td = env.step(td)
        nxt = td["next"]
        steps += 1
        reward += float(nxt[keys.REWARD].sum())
        success = success or bool(nxt[keys.SUCCESS].any())
        if bool(nxt[keys.DONE].any()):
            break
        td = step_mdp(td)
    return OracleEpisode(goal=real, seed=-1 if seed is None else int(seed), success=success, steps=steps, reward=reward)


def oracle_success_table(
    episodes: int = 30, *, seed: int = 0, split: str = "all", env_kwargs: dict[str, Any] | None = None
) -> dict[int, list[OracleEpisode]]:
    """Run ``episodes`` seeded oracle episodes per verb; returns verb index -> episodes.

    Goals are drawn per verb from the vocabulary's ``split`` (default all 180 goals of set 3), objects by the env.
    """
    from torchrl_cdd.envs.cdd_env import CDDEnv

    env = CDDEnv(**{"split": split, **(env_kwargs or {})})
    rng = np.random.default_rng(seed)
    table: dict[int, list[OracleEpisode]] = {}
    try:
        for verb in range(len(VERBS)):
            goals = env.vocabulary.goals(split, verb=verb)
            if not goals:
                continue
            table[verb] = [
                run_oracle_episode(env, goals[int(rng.integers(len(goals)))], seed=seed * 100003 + verb * 1009 + k)
                for k in range(episodes)
            ]
    finally:
        env.close()
    return table


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m torchrl_cdd.envs.scripted --episodes 30``: print the per-verb oracle success table."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--episodes", type=int, default=30, help="episodes per verb")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--split", default="all", choices=("train", "test", "all"))
    args = parser.parse_args(argv)
    table = oracle_success_table(args.episodes, seed=args.seed, split=args.split)
    print(f"{'verb':<15} {'success':>9} {'rate':>6} {'mean steps':>11}")
    for verb, results in table.items():
        wins = sum(r.success for r in results)
        steps = np.mean([r.steps for r in results if r.success]) if wins else float("nan")
        print(f"{VERBS[verb]:<15} {wins:>4}/{len(results):<4} {wins / len(results):>6.0%} {steps:>11.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
