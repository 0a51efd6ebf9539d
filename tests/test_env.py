"""CDDEnv (TorchRL) and CDDGymEnv (gymnasium): specs, sampling, timing, determinism, bad input, batching.

Several tests place the robot and the objects with the arena's ``set_robot_pose`` / ``set_object_position`` and
run real PyBullet steps, so the rules fire end to end.
"""

from __future__ import annotations

import math
import os
import warnings
from collections import Counter

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from torchrl_cdd import keys
from torchrl_cdd.envs.task import sample_distractor, sample_goal, sample_positions, sample_task
from torchrl_cdd.language import (
    Goal,
    LanguageError,
    Vocabulary,
    no_exceptions,
    paper_exceptions,
    pseudo_exceptions,
    vocabulary_set_1,
    vocabulary_set_3,
)

WATCH_MAGENTA_PILLAR = Goal.parse("watch magenta pillar")
BE_NEAR_GREEN_POLE = Goal.parse("be near green pole")
ZERO = torch.zeros(4)


@pytest.fixture(scope="module")
def env():
    from torchrl_cdd.envs import CDDEnv

    e = CDDEnv(seed=0)
    yield e
    e.close()


def _place(env, goal_xy: tuple[float, float], distractor_xy: tuple[float, float] = (-9.0, 0.0)) -> None:
    """Robot at the origin facing +x, arm at rest; the goal object and the distractor where asked."""
    env.arena.set_robot_pose(0.0, 0.0, 0.0)
    env.arena.set_object_position(0, *goal_xy)
    env.arena.set_object_position(1, *distractor_xy)


def _step(env, td, action=ZERO):
    td = td.clone()
    td[keys.ACTION] = action
    out = env.step(td)
    return out, out["next"]


def _fixed_actions(n: int, seed: int = 1) -> torch.Tensor:
    return torch.rand(n, 4, generator=torch.Generator().manual_seed(seed)) * 2 - 1


# ------------------------------------------------------------------------------------------- task sampling


def test_goal_sampling_respects_the_split_and_is_uniform_over_verbs():
    rng = np.random.default_rng(0)
    v1 = vocabulary_set_1()
    for split in ("train", "test", "all"):
        goals = [sample_goal(rng, v1, split) for _ in range(800)]
        assert set(goals) <= set(v1.goals(split))
        verbs = Counter(g.verb for g in goals)
        assert set(verbs) == set(v1.verbs)
        assert all(150 <= n <= 250 for n in verbs.values()), verbs  # 200 expected per verb
    goals = [sample_goal(rng, vocabulary_set_3(), "train") for _ in range(3000)]
    assert len(set(goals)) == 60  # every training goal shows up


def test_distractor_comes_from_the_same_verbs_objects_in_the_same_split():
    rng = np.random.default_rng(1)
    v = vocabulary_set_3()
    shares = Counter()
    for split in ("train", "test"):
        for _ in range(400):
            task = sample_task(rng, v, split, no_exceptions())
            goal, distractor = task.commanded, task.objects[1]
            assert task.objects[0] == goal.object and distractor != goal.object
            assert Goal(goal.verb, *distractor) in v.goals(split, verb=goal.verb)
            assert task.split == split
            shares["colour"] += distractor[0] == goal.colour
            shares["shape"] += distractor[1] == goal.shape
    assert shares["colour"] > 0 and shares["shape"] > 0  # it may share either


def test_distractor_falls_back_to_any_other_allowed_object():
    v = Vocabulary.custom(["watch red pillar", "push left blue pole"], colours=[0, 2], shapes=[0, 1])
    rng = np.random.default_rng(2)
    objs = {sample_distractor(rng, v, "train", Goal.parse("watch red pillar")) for _ in range(100)}
    assert objs == {(0, 1), (2, 0), (2, 1)}
    single = Vocabulary.custom(["watch red pillar"])
    with pytest.raises(ValueError, match="no object other than"):
        sample_distractor(rng, single, "train", Goal.parse("watch red pillar"))


def test_positions_are_4_to_8_away_on_opposite_sides_and_shuffled():
    rng = np.random.default_rng(3)
    first_angles = []
    for _ in range(300):
        (x1, y1), (x2, y2) = sample_positions(rng)
        d1, d2 = math.hypot(x1, y1), math.hypot(x2, y2)
        assert 4 <= d1 <= 8 and 4 <= d2 <= 8
        assert (x1 * x2 + y1 * y2) / (d1 * d2) == pytest.approx(-1.0)
        first_angles.append(math.atan2(y1, x1))
    hist = np.histogram(first_angles, bins=4, range=(-math.pi, math.pi))[0]
    assert hist.min() > 40  # uniform angles, both orders


def test_task_sampling_is_seeded_and_exceptions_swap_the_goal_object():
    v = vocabulary_set_3()
    a = [sample_task(np.random.default_rng(7), v, "train", paper_exceptions()) for _ in range(3)]
    b = [sample_task(np.random.default_rng(7), v, "train", paper_exceptions()) for _ in range(3)]
    assert a == b
    rng = np.random.default_rng(4)
    for _ in range(50):
        task = sample_task(rng, v, "train", paper_exceptions(), goal=WATCH_MAGENTA_PILLAR)
        assert task.is_exception and task.real_goal == BE_NEAR_GREEN_POLE
        assert task.objects[0] == BE_NEAR_GREEN_POLE.object
        assert task.objects[1] not in (WATCH_MAGENTA_PILLAR.object, BE_NEAR_GREEN_POLE.object)
        assert Goal(0, *task.objects[1]) in v.goals("train", verb=0)
    with pytest.raises(ValueError, match="split"):
        sample_task(rng, v, "validation", no_exceptions())  # type: ignore[arg-type]
    with pytest.raises(LanguageError, match="outside vocabulary"):
        sample_task(rng, vocabulary_set_1(), "train", no_exceptions(), goal=Goal.parse("be near red pillar"))


# ------------------------------------------------------------------------------------------------- TorchRL env


def test_check_env_specs(env):
    from torchrl.envs.utils import check_env_specs

    check_env_specs(env, seed=0, break_when_any_done="both")
    spec = env.observation_spec
    assert spec[keys.VISION].shape == (4, 16, 16) and spec[keys.COMMAND].shape == (3,)
    assert spec[keys.COMMAND].dtype == torch.int64 and spec[keys.PROPRIOCEPTION].shape == (4,)
    assert set(env.full_done_spec.keys()) == {keys.DONE, keys.TERMINATED, keys.TRUNCATED, keys.SUCCESS}
    # the observation is the five modalities: nothing an "every observation" pipeline reads gives the answer away
    assert set(env.observation_keys) == set(keys.MODALITIES)
    assert not hasattr(env, "frame_skip") and type(env).__name__ == "CDDEnv"


def test_reset_observation(env):
    td = env.reset()
    assert td[keys.FEEDBACK].tolist() == [0, 0, 0]  # silence at reset
    assert td[keys.COMMAND].tolist() == list(env.goal.tokens)
    assert keys.GOAL not in td and keys.GOAL_IS_TRAIN not in td
    assert env.goal_is_train and not td[keys.SUCCESS].item()
    assert td[keys.VISION].dtype == torch.float32 and 0 <= td[keys.VISION].min() <= td[keys.VISION].max() <= 1
    assert env.step_count == 0 and env.last_outcome is None


class _Replay:
    """A policy that replays a fixed action sequence (so rollouts differ only through the env)."""

    def __init__(self, actions: torch.Tensor) -> None:
        self.actions, self.i = actions, 0

    def __call__(self, td):
        td.set(keys.ACTION, self.actions[self.i % len(self.actions)])
        self.i += 1
        return td


def _replay_rollout(env, actions: torch.Tensor):
    return env.rollout(len(actions), _Replay(actions), break_when_any_done=False)


def test_seeded_rollouts_are_bit_identical():
    from torchrl_cdd.envs import CDDEnv

    actions = _fixed_actions(45)
    e1, e2, e3 = CDDEnv(seed=123), CDDEnv(seed=123), CDDEnv(seed=124)
    r1, r2, r3 = (_replay_rollout(e, actions) for e in (e1, e2, e3))
    assert r1["next", keys.DONE].any()  # crosses an episode boundary (auto-reset)
    assert (r1 == r2).all()
    assert not (r3[keys.COMMAND] == r1[keys.COMMAND]).all() or not (r3[keys.VISION] == r1[keys.VISION]).all()
    for e in (e1, e2, e3):
        e.close()


def test_reseeding_the_same_env_reproduces_its_rollout():
    from torchrl_cdd.envs import CDDEnv

    actions = _fixed_actions(45)
    env = CDDEnv(seed=123)
    r1 = _replay_rollout(env, actions)
    env.set_seed(123)
    r2 = _replay_rollout(env, actions)
    env.close()
    assert (r1[keys.COMMAND] == r2[keys.COMMAND]).all()  # the same goals and scenes are drawn ...
    assert (r1 == r2).all()  # ... and the physics replays exactly


def test_rng_state_round_trip_and_rewind():
    from torchrl_cdd.envs import CDDEnv

    e = CDDEnv(seed=21)
    e.reset()
    state = e.rng_state()
    tasks = [(e.reset(), e.task)[1] for _ in range(3)]
    e.set_rng_state(state)
    assert [(e.reset(), e.task)[1] for _ in range(3)] == tasks  # same draws after restoring
    state = e.rng_state()  # also records the generator just before the last reset (which drew tasks[2])
    e.set_rng_state(state, rewind_to_last_reset=True)
    e.reset()
    assert e.task == tasks[2]
    e.close()


def test_feedback_in_next_observation_names_the_step_in_progress(env):
    goal = Goal.parse("watch red pillar")
    td = env.reset(TensorDict({keys.GOAL: torch.tensor([goal.verb, goal.colour, goal.shape])}, []))
    assert env.goal == goal and td[keys.COMMAND].tolist() == list(goal.tokens)
    _place(env, (30.0, 0.0), (-30.0, 0.0))  # nothing in progress
    td, nxt = _step(env, td)
    assert nxt[keys.FEEDBACK].tolist() == [0, 0, 0]
    _place(env, (8.0, 0.0))  # now watching the red pillar
    td, nxt = _step(env, nxt)
    assert td[keys.FEEDBACK].tolist() == [0, 0, 0]  # o_t: what happened before this step
    assert nxt[keys.FEEDBACK].tolist() == list(goal.tokens)  # o_{t+1}: what was in progress during step t
    assert env.last_outcome.feedback == goal


def test_watch_win_after_6_steps_standing_still(env):
    goal = Goal.parse("watch red pillar")
    td = env.reset(TensorDict({keys.GOAL: torch.tensor([0, 0, 0])}, []))
    assert env.goal == goal
    _place(env, (8.0, 0.0))
    rewards, dones = [], []
    for _ in range(6):
        td, nxt = _step(env, td)
        rewards.append(nxt[keys.REWARD].item())
        dones.append(nxt[keys.DONE].item())
        td = nxt
    assert dones == [False] * 5 + [True]
    assert rewards[:5] == [0.0] * 5 and rewards[5] == pytest.approx(10 * 0.99**5)
    assert nxt[keys.TERMINATED].item() and not nxt[keys.TRUNCATED].item() and nxt[keys.SUCCESS].item()
    with pytest.raises(RuntimeError, match="reset"):
        _step(env, td)


def test_be_near_the_wrong_object_does_not_win(env):
    td = env.reset(TensorDict({keys.GOAL: torch.tensor([1, 0, 0])}, []))  # be near red pillar
    _place(env, (-20.0, 0.0), (5.0, 0.0))  # the distractor is the one right in front
    for _ in range(8):
        td, nxt = _step(env, td)
        assert not nxt[keys.SUCCESS].item()
        td = nxt
    assert env.last_outcome.wrong_object
    assert nxt[keys.FEEDBACK].tolist() == list(Goal(1, *env.task.objects[1]).tokens)


def test_truncation_at_max_steps(env):
    td = env.reset()
    _place(env, (30.0, 0.0), (-30.0, 0.0))
    for k in range(1, 31):
        td, nxt = _step(env, td)
        assert nxt[keys.TRUNCATED].item() == (k == 30) and nxt[keys.DONE].item() == (k == 30)
        assert not nxt[keys.TERMINATED].item() and nxt[keys.REWARD].item() == 0.0
        td = nxt
    assert env.step_count == 30
    with pytest.raises(RuntimeError, match="reset"):
        _step(env, td)


@pytest.mark.parametrize(
    "action, message",
    [
        (torch.tensor([0.0, float("nan"), 0.0, 0.0]), "non-finite"),
        (torch.tensor([0.0, 0.0, float("inf"), 0.0]), "non-finite"),
        (torch.zeros(3), "shape"),
        (torch.zeros(1, 4), "shape"),
        (torch.zeros(4, dtype=torch.int64), "dtype"),
        (torch.tensor([0.0, 1.5, 0.0, 0.0]), "outside"),
        (torch.tensor([-1.01, 0.0, 0.0, 0.0]), "outside"),
    ],
)
def test_bad_actions_raise_naming_the_problem(env, action, message):
    td = env.reset()
    td.set(keys.ACTION, action)
    with pytest.raises(ValueError, match=message):
        env.step(td)


def test_clip_actions_option():
    from torchrl_cdd.envs import CDDEnv

    e1, e2 = CDDEnv(seed=5, clip_actions=True), CDDEnv(seed=5)
    t1, t2 = e1.reset(), e2.reset()
    n1 = _step(e1, t1, torch.tensor([3.0, -2.0, 1.5, 0.5]))[1]
    n2 = _step(e2, t2, torch.tensor([1.0, -1.0, 1.0, 0.5]))[1]
    assert (n1 == n2).all()
    e1.close()
    e2.close()


def test_bad_constructor_arguments_raise():
    from torchrl_cdd.envs import CDDEnv

    with pytest.raises(ValueError, match="split"):
        CDDEnv(split="validation")
    with pytest.raises(ValueError, match="max_steps"):
        CDDEnv(max_steps=0)
    with pytest.raises(LanguageError, match="exceptions"):
        CDDEnv(exceptions="swap")
    with pytest.raises(LanguageError, match="scale"):
        CDDEnv(vocabulary=7)


def test_reset_with_bad_goal_raises(env):
    with pytest.raises(LanguageError):
        env.reset(TensorDict({keys.GOAL: torch.tensor([6, 0, 0])}, []))
    with pytest.raises(LanguageError, match="indices"):
        env.reset(TensorDict({keys.GOAL: torch.tensor([0.0, 0.0, 0.0])}, []))


def test_test_split_samples_test_goals_and_distractors():
    from torchrl_cdd.envs import CDDEnv

    e = CDDEnv(split="test", seed=9, vocabulary=2)
    v = e.vocabulary
    for _ in range(15):
        e.reset()
        assert not e.goal_is_train
        assert e.goal in v.goals("test") and Goal(e.goal.verb, *e.task.objects[1]) in v.goals("test")
    # A training goal can still be commanded explicitly (the evaluation sweep).
    g = v.goals("train")[0]
    e.reset(TensorDict({keys.GOAL: torch.tensor([g.verb, g.colour, g.shape])}, []))
    assert e.goal_is_train and e.goal == g
    e.close()


def test_exceptions_change_the_real_goal_end_to_end():
    from torchrl_cdd.envs import CDDEnv

    e = CDDEnv(exceptions="exceptions", seed=11)
    g = WATCH_MAGENTA_PILLAR
    td = e.reset(TensorDict({keys.GOAL: torch.tensor([g.verb, g.colour, g.shape])}, []))
    assert e.goal == g and e.real_goal == BE_NEAR_GREEN_POLE
    assert td[keys.COMMAND].tolist() == list(g.tokens)  # the command keeps the literal words
    assert e.task.objects[0] == BE_NEAR_GREEN_POLE.object
    _place(e, (5.0, 0.0))  # be near the green pole
    for k in range(1, 6):
        td, nxt = _step(e, td)
        assert nxt[keys.FEEDBACK].tolist() == list(g.tokens)  # reported with the commanded words
        assert nxt[keys.SUCCESS].item() == (k == 5)
        td = nxt
    assert nxt[keys.REWARD].item() == pytest.approx(10 * 0.99**4)
    e.close()


@pytest.mark.parametrize("reference", [False, True])
def test_control_feedback_end_to_end(reference):
    from torchrl_cdd.envs import CDDEnv

    e = CDDEnv(exceptions="pseudo_exceptions", seed=12, reference_control_feedback=reference)
    g = BE_NEAR_GREEN_POLE
    td = e.reset(TensorDict({keys.GOAL: torch.tensor([g.verb, g.colour, g.shape])}, []))
    assert e.real_goal == g and e.exceptions == pseudo_exceptions()
    _place(e, (5.0, 0.0))
    for _ in range(5):
        td, nxt = _step(e, td)
        td = nxt
    assert nxt[keys.SUCCESS].item()
    assert nxt[keys.FEEDBACK].tolist() == ([0, 0, 0] if reference else list(g.tokens))
    e.close()


def test_render_views(env):
    env.reset()
    for view in ("shoulder", "agent"):
        img = env.render(view=view, size=64)
        assert img.shape == (64, 64, 3) and img.dtype == np.uint8 and img.std() > 0


# -------------------------------------------------------------------------------------- batched and collectors


def _make_env(seed: int = 0):
    from torchrl_cdd.envs import CDDEnv

    return CDDEnv(seed=seed)


def test_serial_env():
    from torchrl.envs import SerialEnv

    benv = SerialEnv(2, [lambda: _make_env(1), lambda: _make_env(2)])
    benv.set_seed(3)
    td = benv.rollout(35, break_when_any_done=False)
    assert td.batch_size == (2, 35)
    assert td["next", keys.DONE].any()  # an episode ended and the env auto-reset
    assert (td[keys.COMMAND] > 0).all()
    # A batched reset can command a goal per worker (the evaluation sweep).
    td = benv.reset(TensorDict({keys.GOAL: torch.tensor([[0, 0, 0], [5, 1, 1]])}, [2]))
    assert td[keys.COMMAND].tolist() == [[1, 7, 13], [6, 8, 14]]
    benv.close()


def test_parallel_env():
    from torchrl.envs import ParallelEnv

    # "fork" starts the workers in well under a second; "spawn" (TorchRL's default) re-imports torch in each worker
    # (about 7 s on 2 cores) and is covered by the slow MultiSyncCollector test.
    benv = ParallelEnv(2, _make_env, mp_start_method="fork")
    benv.set_seed(4)
    td = benv.rollout(10)
    assert td.batch_size[0] == 2 and td["next", keys.VISION].shape[-3:] == (4, 16, 16)
    vision, command = td[keys.VISION][:, 0], td[keys.COMMAND][:, 0]
    assert not (vision[0] == vision[1]).all() or not (command[0] == command[1]).all()  # different worker seeds
    benv.close()


def test_collector_yields_padded_episodes():
    """The training layout: one whole episode per batch, padded to 30 steps, with ("collector", "mask")."""
    from torchrl.collectors import Collector

    collector = Collector(
        _make_env, policy=None, frames_per_batch=30, total_frames=-1, trajs_per_batch=1, traj_format="padded"
    )
    collector.set_seed(6)
    it = iter(collector)
    for _ in range(2):
        batch = next(it)
        assert batch.batch_size == (1, 30)
        mask = batch[keys.MASK]
        n = int(mask.sum())
        assert mask[0, :n].all() and batch["next", keys.DONE][0, n - 1].item()
        assert (batch[keys.COMMAND][0, :n] == batch[keys.COMMAND][0, 0]).all()  # one command per episode
        assert batch[keys.FEEDBACK][0, 0].tolist() == [0, 0, 0]  # silence at the episode start
    collector.shutdown()


@pytest.mark.slow
def test_multi_sync_collector():
    """Two spawned worker processes (about 18 s on 2 cores, most of it importing torch in the workers)."""
    from torchrl.collectors import MultiSyncCollector

    collector = MultiSyncCollector(
        [_make_env, _make_env], policy=None, frames_per_batch=40, total_frames=80, cat_results="stack"
    )
    collector.set_seed(5)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    for b in batches:
        assert b.numel() == 40 and b["next", keys.FEEDBACK].dtype == torch.int64


# ---------------------------------------------------------------------------------------------------- gymnasium


def test_import_torchrl_cdd_registers_the_gymnasium_id_without_loading_the_arena():
    """``gymnasium.make("torchrl_cdd/CDD-v0")`` after ``import torchrl_cdd`` alone (a fresh interpreter): the id is
    registered by name, so neither PyBullet nor TorchRL is imported until the env is made; its step limit is the
    env's."""
    import subprocess
    import sys

    code = (
        "import sys, gymnasium, torchrl_cdd\n"
        "from torchrl_cdd.registration import GYM_ID\n"
        "assert GYM_ID in gymnasium.registry, 'not registered'\n"
        "assert 'pybullet' not in sys.modules and 'torchrl' not in sys.modules, 'the arena was loaded'\n"
        "env = gymnasium.make(GYM_ID, disable_env_checker=True)\n"
        "from torchrl_cdd.envs.core import MAX_STEPS\n"
        "assert env.spec.max_episode_steps == MAX_STEPS, env.spec.max_episode_steps\n"
        "env.close()\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr


def test_gymnasium_env_passes_check_env():
    import gymnasium
    from gymnasium.utils.env_checker import check_env, env_render_passive_checker

    from torchrl_cdd.envs.gym import GYM_ID, CDDGymEnv

    env = gymnasium.make(GYM_ID, render_mode="rgb_array", disable_env_checker=True)
    assert isinstance(env.unwrapped, CDDGymEnv)
    assert env.spec.max_episode_steps == 30 == env.unwrapped._core.max_steps
    # gymnasium's render check makes the env in every declared mode; headless, "human" (a window) is not declared
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        assert env.unwrapped.metadata["render_modes"] == ["rgb_array"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning either: proprioception's bounds are finite (float32's range)
        check_env(env.unwrapped)
    env_render_passive_checker(env.unwrapped)
    proprioception = env.observation_space[keys.PROPRIOCEPTION]
    assert proprioception.contains(np.array([1.7, -0.2, 3.0, 0.5], dtype=np.float32))  # past a limit: not clipped
    assert not proprioception.contains(np.array([np.nan, 0.0, 0.0, 0.0], dtype=np.float32))
    obs, info = env.reset(seed=0, options={"goal": "push left red cone"})
    assert env.unwrapped.goal == Goal.parse("push left red cone") and info["command_text"] == "push left red cone"
    assert obs[keys.FEEDBACK].tolist() == [0, 0, 0] and info[keys.SUCCESS] is False
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and reward == 0.0 and not terminated and not truncated
    assert env.render().shape == (256, 256, 3)
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([np.nan, 0, 0, 0], dtype=np.float32))
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['gaol'\]"):
        env.reset(options={"gaol": "push left red cone"})
    env.close()


def test_gymnasium_and_torchrl_envs_agree():
    from torchrl_cdd.envs import CDDEnv
    from torchrl_cdd.envs.gym import CDDGymEnv

    g = Goal.parse("touch the top cyan cone")
    tenv, genv = CDDEnv(seed=0), CDDGymEnv()
    td = tenv.reset(TensorDict({keys.GOAL: torch.tensor([g.verb, g.colour, g.shape])}, []))
    obs, _ = genv.reset(seed=0, options={"goal": g})
    # Same generator seed and the same core: the same scene.
    assert tenv.task == genv._core.task
    for m in keys.MODALITIES:
        assert np.array_equal(td[m].numpy(), obs[m])
    for a in _fixed_actions(5, seed=3):
        td, nxt = _step(tenv, td, a)
        obs, reward, *_ = genv.step(a.numpy())
        for m in keys.MODALITIES:
            assert np.array_equal(nxt[m].numpy(), obs[m])
        td = nxt
    tenv.close()
    genv.close()


def test_the_documented_gymnasium_id_works_in_a_fresh_interpreter() -> None:
    """``gymnasium.make("torchrl_cdd.envs:torchrl_cdd/CDD-v0")`` imports and registers the env itself."""
    import subprocess
    import sys

    code = (
        "import gymnasium; env = gymnasium.make('torchrl_cdd.envs:torchrl_cdd/CDD-v0', vocabulary=1); "
        "obs, info = env.reset(seed=0); print(sorted(obs)); env.close()"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "'vision'" in out.stdout


def test_pybullet_loads_without_its_banner() -> None:
    """PyBullet's C module prints 'pybullet build time: ...' when it loads; the package imports it quietly, so a
    command's output starts with its own first line."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", "import torchrl_cdd.envs, pybullet; print('loaded', pybullet.isConnected())"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "pybullet build time" not in done.stdout + done.stderr
    assert done.stdout == "loaded 0\n"
