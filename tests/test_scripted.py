"""Scripted oracles (privileged poses) succeed at every verb under the real rules (issue 2 §6)."""

from __future__ import annotations

import numpy as np
import pytest

from torchrl_cdd.envs.arena import Arena
from torchrl_cdd.envs.cdd_env import CDDEnv
from torchrl_cdd.envs.scripted import OracleController, oracle_success_table, run_oracle_episode
from torchrl_cdd.language import VERBS, Goal, vocabulary

RED, GREEN, BLUE, CYAN, MAGENTA, YELLOW = range(6)
PILLAR, POLE, DUMBBELL, CONE, HOURGLASS = range(5)


@pytest.fixture(scope="module")
def env():
    e = CDDEnv(split="all", seed=0)
    yield e
    e.close()


@pytest.mark.parametrize("verb", range(len(VERBS)), ids=[v.replace(" ", "_") for v in VERBS])
def test_oracle_wins_each_verb(env, verb):
    goals = vocabulary(3).goals("all", verb=verb)
    for k, shape in enumerate((POLE, HOURGLASS)):  # a thin and a waisted shape
        goal = next(g for g in goals if g.shape == shape)
        result = run_oracle_episode(env, goal, seed=100 + 10 * verb + k)
        assert result.success, f"oracle failed {goal} (seed {100 + 10 * verb + k}) after {result.steps} steps"
        assert result.goal == goal and 1 <= result.steps <= 30
        assert result.reward == pytest.approx(10 * 0.99 ** (result.steps - 1))  # reference_code.rst §1.12


def test_oracle_follows_the_real_goal_of_an_exception():
    e = CDDEnv(split="all", exceptions="exceptions", seed=0)
    try:
        commanded = Goal(0, MAGENTA, PILLAR)  # "watch magenta pillar" means "be near green pole" (§2.4)
        result = run_oracle_episode(e, commanded, seed=3)
        assert e.real_goal == Goal(1, GREEN, POLE)
        assert result.success and result.goal == Goal(1, GREEN, POLE)
    finally:
        e.close()


def test_oracle_drives_a_bare_arena():
    arena = Arena()
    try:
        arena.reset([(RED, PILLAR), (BLUE, CONE)], [(-5.0, 0.5), (6.0, -0.5)])
        oracle = OracleController(arena)
        goal = Goal(3, RED, PILLAR)  # push forward the red pillar, which starts behind the robot
        moved = []
        for _ in range(15):
            action = oracle.act(goal)
            assert action.shape == (4,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
            m = arena.step(action)
            moved.append(m.objects[0].movement_forward if m.objects[0].touching else 0.0)
        assert sum(f >= 0.1 for f in moved) >= 3  # pushed forward on at least three steps
        with pytest.raises(ValueError, match="no goal"):
            oracle.act()
        with pytest.raises(ValueError, match="object"):
            oracle.act(Goal(3, GREEN, POLE))
    finally:
        arena.close()


def test_oracle_rejects_a_source_without_an_arena():
    with pytest.raises(TypeError, match="Arena"):
        OracleController(object())


@pytest.mark.slow
def test_oracle_success_table_reaches_the_bar():
    """30 seeded episodes per verb, goals from all 180; every verb must reach >= 90 % (issue 2 §6)."""
    table = oracle_success_table(30, seed=0)
    assert set(table) == set(range(len(VERBS)))
    for verb, results in table.items():
        rate = np.mean([r.success for r in results])
        assert rate >= 0.9, f"{VERBS[verb]}: {rate:.0%}"
