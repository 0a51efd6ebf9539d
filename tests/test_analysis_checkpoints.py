"""Analyses that run a trained agent: loading from a checkpoint, composition data (PCA input), mental planning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from torchrl_cdd import keys
from torchrl_cdd.analysis import CommandLatents, imagined_vision_error, load_planning_arrays
from torchrl_cdd.analysis.acting import goal_reset, play_episode
from torchrl_cdd.analysis.cli import main
from torchrl_cdd.analysis.composition import collect_command_latents
from torchrl_cdd.analysis.planning import mental_plan
from torchrl_cdd.envs import CDDEnv
from torchrl_cdd.language import Goal, LanguageError
from torchrl_cdd.trainers import CDDTrainingRun, CheckpointError, load_checkpoint, make_agent, save_checkpoint
from torchrl_cdd.trainers.trained_agent import ACTOR_PREFIX, LoadedAgent, load_agent


@pytest.fixture(autouse=True)
def one_thread():
    """Single-step model calls are fastest on one thread (and leave the other core to the physics)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _short_run(path: Path, *, epochs: int, batch_size: int, **settings) -> None:
    """A real training run on vocabulary set 1 whose only output is its final checkpoint."""
    CDDTrainingRun(
        path,
        epochs=epochs,
        vocabulary=1,
        batch_size=batch_size,
        test_every=0,
        sweep_every=0,
        strip_every=0,
        progress_bar=False,
        checkpoint_every=epochs,
        keep_every=0,
        logger=None,
        **settings,
    ).train()


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory) -> Path:
    """A real two-epoch training run on vocabulary set 1 with its checkpoint."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        path = tmp_path_factory.mktemp("analysis_run")
        _short_run(path, epochs=2, batch_size=4)
    finally:
        torch.set_num_threads(threads)
    assert (path / "checkpoints" / "last.pt").is_file()
    return path


@pytest.fixture(scope="session")
def checkpoint(run_dir) -> Path:
    return run_dir / "checkpoints" / "last.pt"


@pytest.fixture(scope="session")
def loaded(checkpoint) -> LoadedAgent:
    return load_agent(checkpoint)


@pytest.fixture(scope="session")
def small_checkpoint(checkpoint, tmp_path_factory) -> tuple[Path, dict]:
    """The same checkpoint without the replay buffer and optimisers (fast to rewrite with small changes)."""
    payload = load_checkpoint(checkpoint)
    state = {k: payload["state"][k] for k in ("world_model", "sac")}
    path = tmp_path_factory.mktemp("small") / "small.pt"
    save_checkpoint(path, epoch=payload["epoch"], state=state, fingerprint=payload["fingerprint"])
    return path, {"epoch": payload["epoch"], "state": state, "fingerprint": payload["fingerprint"]}


def _set1_goal() -> Goal:
    return Goal.parse("watch red pole")  # a training goal of set 1


# ------------------------------------------------------------------------------------------------ loading
def test_an_improved_run_is_loaded_in_its_own_fidelity(tmp_path, loaded):
    """An ``improved`` checkpoint plays with the improved agent and arena: TorchRL's exact tanh density, the
    world model over valid frames, the improved camera and depth; a ``reference`` one with the reference's."""
    from torchrl.modules import TanhNormal

    from torchrl_cdd.fidelity import fidelity_flags
    from torchrl_cdd.modules.distributions import ReferenceTanhNormal

    _short_run(tmp_path, epochs=1, batch_size=2, fidelity="improved")
    improved = load_agent(tmp_path)
    assert improved.fidelity == fidelity_flags("improved") == improved.world_model.fidelity
    assert improved.actor.module[-1].distribution_class is TanhNormal
    env = improved.make_env(seed=0)
    try:
        assert env.arena.fidelity == fidelity_flags("improved")
    finally:
        env.close()
    # the session's reference-mode run, loaded in its own mode
    assert loaded.fidelity == fidelity_flags("reference") == loaded.world_model.fidelity
    assert loaded.actor.module[-1].distribution_class is ReferenceTanhNormal


def test_load_agent_reproduces_saved_weights(loaded, checkpoint, run_dir):
    payload = load_checkpoint(checkpoint)
    saved_wm = payload["state"]["world_model"]
    got_wm = loaded.world_model.state_dict()
    assert got_wm.keys() == saved_wm.keys()
    for k, v in saved_wm.items():
        assert torch.equal(got_wm[k], v), k
    saved_actor = {k[len(ACTOR_PREFIX) :]: v for k, v in payload["state"]["sac"].items() if k.startswith(ACTOR_PREFIX)}
    got_actor = loaded.actor.state_dict()
    assert got_actor.keys() == saved_actor.keys() and saved_actor
    for k, v in saved_actor.items():
        assert torch.equal(got_actor[k], v), k
    # the loaded weights are not what a fresh agent starts with
    torch.manual_seed(123)
    fresh = make_agent()
    assert not all(torch.equal(fresh.world_model.state_dict()[k], v) for k, v in saved_wm.items())
    # the acting policy uses the loaded modules, in eval mode, and the run's settings come along
    assert not loaded.world_model.training and not loaded.policy.training
    assert loaded.epoch == 2 and loaded.vocabulary.name == "set1" and loaded.max_steps == 30
    assert loaded.exceptions.name == "none"
    assert load_agent(run_dir).path == checkpoint  # a run directory resolves to checkpoints/last.pt


def test_loaded_policy_acts_like_the_saved_actor(loaded):
    """The policy's action distribution on a belief is the saved actor's (the actor is wired into the policy)."""
    env = loaded.make_env(seed=3)
    try:
        ep = play_episode(env, loaded.policy, _set1_goal(), hidden_size=256, max_steps=2, deterministic=True)
    finally:
        env.close()
    hidden = ep.get(keys.HIDDEN)
    loc, _ = loaded.actor.module[0].module(hidden)
    assert torch.allclose(ep.get(keys.ACTION), torch.tanh(loc), atol=1e-6)


def test_bad_checkpoints_raise_clear_errors(small_checkpoint, tmp_path):
    path, payload = small_checkpoint
    assert load_agent(path).epoch == payload["epoch"]  # the reduced file itself is fine

    with pytest.raises(CheckpointError, match="does not exist"):
        load_agent(tmp_path / "missing.pt")
    with pytest.raises(CheckpointError, match="without checkpoints/last.pt"):
        load_agent(tmp_path)

    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:4096])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_agent(truncated)
    text = tmp_path / "README.md"
    text.write_text("# a text file, not a checkpoint\n")
    with pytest.raises(CheckpointError, match="is not a checkpoint"):
        load_agent(text)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": 1}, foreign)
    with pytest.raises(CheckpointError, match="not a torchrl-cdd checkpoint"):
        load_agent(foreign)

    def rewrite(name: str, *, fingerprint: dict | None = None, state: dict | None = None) -> Path:
        out = tmp_path / name
        save_checkpoint(
            out,
            epoch=payload["epoch"],
            state=payload["state"] if state is None else state,
            fingerprint=payload["fingerprint"] if fingerprint is None else fingerprint,
        )
        return out

    fp = dict(payload["fingerprint"])
    with pytest.raises(CheckpointError, match="world model weights do not fit"):
        load_agent(rewrite("hidden.pt", fingerprint={**fp, "hidden_size": 128}))
    with pytest.raises(CheckpointError, match="world model weights do not fit"):
        load_agent(rewrite("voice.pt", fingerprint={**fp, "agent_voice": True}))
    with pytest.raises(CheckpointError, match=r"lacks \['hidden_size'\]"):
        load_agent(rewrite("nofp.pt", fingerprint={k: v for k, v in fp.items() if k != "hidden_size"}))
    with pytest.raises(CheckpointError, match="'sac_gru' agent"):
        load_agent(rewrite("gru.pt", fingerprint={**fp, "architecture": "sac_gru"}))
    with pytest.raises(
        CheckpointError, match="fidelity is invalid: fidelity must be one of reference, improved, got 'exact'"
    ):
        load_agent(rewrite("fidelity.pt", fingerprint={**fp, "fidelity": "exact"}))
    with pytest.raises(CheckpointError, match="fidelity is invalid: unknown fidelity flag.s. done_handling"):
        load_agent(rewrite("flags.pt", fingerprint={**fp, "fidelity_flags": {"done_handling": False}}))
    with pytest.raises(CheckpointError, match="not one of the paper's sets"):
        load_agent(rewrite("vocab.pt", fingerprint={**fp, "vocabulary": "my_words"}))
    sac = dict(payload["state"]["sac"])
    key = next(k for k in sac if k.startswith(ACTOR_PREFIX) and k.endswith("loc.weight"))
    sac[key] = sac[key][:, :-1]
    with pytest.raises(CheckpointError, match="actor weights do not fit"):
        load_agent(rewrite("actor.pt", state={**payload["state"], "sac": sac}))
    no_actor = {k: v for k, v in payload["state"]["sac"].items() if not k.startswith(ACTOR_PREFIX)}
    with pytest.raises(CheckpointError, match="no actor parameters"):
        load_agent(rewrite("noactor.pt", state={**payload["state"], "sac": no_actor}))
    with pytest.raises(CheckpointError, match="holds no 'world_model' state"):
        load_agent(rewrite("nowm.pt", state={"sac": payload["state"]["sac"]}))


# ------------------------------------------------------------------------------------------------ acting
def test_play_episode_runs_the_commanded_goal_from_a_fresh_belief(loaded):
    env = loaded.make_env(seed=5)
    try:
        goal = Goal.parse("push left blue pole")  # a test goal of set 1
        ep = play_episode(env, loaded.policy, goal, hidden_size=256, max_steps=4)
        assert env.goal == goal
        assert ep.batch_size == torch.Size([4])
        assert (ep.get(keys.COMMAND) == torch.tensor(goal.tokens)).all()
        assert (ep.get(keys.BELIEF)[0] == 0).all() and (ep.get(keys.PREV_ACTION)[0] == 0).all()
        assert ep.get(keys.IS_INIT).squeeze(-1).tolist() == [True, False, False, False]
        # the belief and the previous action carry from step to step
        assert torch.equal(ep.get(keys.BELIEF)[1:], ep.get(("next", keys.BELIEF))[:-1])
        assert torch.equal(ep.get(keys.PREV_ACTION)[1:], ep.get(keys.ACTION)[:-1])
        assert torch.equal(ep.get(keys.VISION)[1:], ep.get(("next", keys.VISION))[:-1])
        # a second episode starts again from zero
        ep2 = play_episode(env, loaded.policy, goal, hidden_size=256, max_steps=2)
        assert (ep2.get(keys.BELIEF)[0] == 0).all() and bool(ep2.get(keys.IS_INIT)[0])
        with pytest.raises(LanguageError):
            goal_reset(env, Goal.parse("touch the top yellow pillar"))  # not a word of set 1
    finally:
        env.close()


# ------------------------------------------------------------------------------------------------ composition
def test_collect_command_latents_every_goal_distinct_objects(loaded, tmp_path):
    data = collect_command_latents(loaded, episodes_per_goal=1, max_steps=2, seed=0)
    goals = loaded.vocabulary.goals("all")
    lat = data.latents
    assert lat.points.shape == (int((data.steps + 1).sum()), 16)
    assert lat.epoch == 2
    assert data.goals.shape == (len(goals), 3) and data.objects.shape == (len(goals), 2, 2)
    assert {tuple(g) for g in data.goals} == {(g.verb, g.colour, g.shape) for g in goals}
    assert {(int(v), int(c), int(s)) for v, c, s in zip(lat.verb, lat.colour, lat.shape, strict=True)} == {
        (g.verb, g.colour, g.shape) for g in goals
    }
    # two distinct objects in every episode, the goal's object first
    assert np.all(np.any(data.objects[:, 0] != data.objects[:, 1], axis=1))
    assert np.array_equal(data.objects[:, 0], data.goals[:, 1:])
    # each point carries its episode's labels; frames 0..T per episode
    for e in range(len(data.goals)):
        rows = data.episode == e
        assert rows.sum() == data.steps[e] + 1
        assert np.array_equal(data.step[rows], np.arange(data.steps[e] + 1))
        assert np.all(np.stack([lat.verb[rows], lat.colour[rows], lat.shape[rows]], 1) == data.goals[e])
    # the command posterior sees the command alone: one mean per goal, samples spread around it
    for e in range(len(data.goals)):
        rows = data.episode == e
        assert np.allclose(data.loc[rows], data.loc[rows][0])
        assert not np.allclose(lat.points[rows], data.loc[rows])
    path = data.save(tmp_path / "latents.npz")
    back = CommandLatents.load(path)
    assert np.array_equal(back.points, lat.points) and np.array_equal(back.shape, lat.shape) and back.epoch == 2


def test_collect_command_latents_episodes_per_goal_and_seed(loaded):
    goals = [Goal.parse("watch red pole"), Goal.parse("push right cyan pole")]
    a = collect_command_latents(loaded, episodes_per_goal=3, max_steps=2, seed=1, goals=goals)
    b = collect_command_latents(loaded, episodes_per_goal=3, max_steps=2, seed=1, goals=goals)
    c = collect_command_latents(loaded, episodes_per_goal=3, max_steps=2, seed=2, goals=goals)
    assert a.goals.tolist() == [[0, 0, 1]] * 3 + [[5, 3, 1]] * 3
    assert np.array_equal(a.latents.points, b.latents.points) and np.array_equal(a.objects, b.objects)
    assert not np.array_equal(a.latents.points, c.latents.points)
    with pytest.raises(ValueError, match="episodes_per_goal"):
        collect_command_latents(loaded, episodes_per_goal=0)
    with pytest.raises(LanguageError):
        collect_command_latents(loaded, goals=[Goal.parse("touch the top yellow pillar")])


# ------------------------------------------------------------------------------------------------ planning
def test_mental_plan_shapes_and_error_against_the_real_episode(loaded):
    goal = _set1_goal()
    plan = mental_plan(loaded, goal, seed=0, max_steps=5, view_size=32)
    t = plan.steps
    assert 1 <= t <= 5
    assert plan.shoulder_views.shape == (t + 1, 32, 32, 3) and plan.shoulder_views.dtype == np.uint8
    assert plan.real_vision.shape == plan.imagined_vision.shape == (t + 1, 4, 16, 16)
    assert plan.actions.shape == (t, 4) and plan.error.shape == (t + 1,)
    assert plan.imagined_feedback.shape == (t + 1, 3) and plan.imagined_touch.shape == (t + 1, 16)
    # frame 0 is the real first observation, so its error is exactly zero; the error is the by-hand MSE
    assert np.array_equal(plan.imagined_vision[0], plan.real_vision[0]) and plan.error[0] == 0.0
    by_hand = ((plan.imagined_vision.astype(np.float64) - plan.real_vision) ** 2).mean(axis=(1, 2, 3))
    assert np.allclose(plan.error, by_hand) and np.allclose(
        plan.error, imagined_vision_error(plan.imagined_vision, plan.real_vision)
    )
    assert np.all(plan.error[1:] > 0)
    assert plan.imagined_vision.min() >= 0 and plan.imagined_vision.max() <= 1
    assert plan.imagined_feedback.min() >= 0 and plan.imagined_feedback.max() < 18

    # the "real vision" is what the executed actions really produce: replay them in a fresh env with the same seed
    env = loaded.make_env(seed=0)
    try:
        obs = goal_reset(env, goal)
        replay = [obs.get(keys.VISION).numpy()]
        for a in plan.actions:
            out = env.step(obs.set(keys.ACTION, torch.as_tensor(a)))
            replay.append(out.get(("next", keys.VISION)).numpy())
    finally:
        env.close()
    assert np.array_equal(np.stack(replay), plan.real_vision)

    # the same seed gives the same plan
    again = mental_plan(loaded, goal, seed=0, max_steps=5, view_size=32)
    assert np.array_equal(again.imagined_vision, plan.imagined_vision) and np.array_equal(again.actions, plan.actions)


class _ObjectsMoveAway(CDDEnv):
    """After the first step both objects are far away: the real observations change, an imagination does not."""

    def _step(self, tensordict):
        if self.step_count == 0:
            self.arena.set_object_position(0, 40.0, 40.0)
            self.arena.set_object_position(1, -40.0, 40.0)
        return super()._step(tensordict)


def test_imagination_is_closed_loop_and_real_feed_is_ordinary_acting(loaded, monkeypatch):
    goal = _set1_goal()
    plain = mental_plan(loaded, goal, seed=4, max_steps=4, view_size=32)
    real_feed = mental_plan(loaded, goal, seed=4, max_steps=4, view_size=32, feed="real")

    # feed="real" is exactly the acting policy on real observations (same seeds)
    env = loaded.make_env(seed=4)
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(4)
            ep = play_episode(env, loaded.policy, goal, hidden_size=256, max_steps=4)
    finally:
        env.close()
    assert np.array_equal(ep.get(keys.ACTION).numpy(), real_feed.actions)
    assert np.array_equal(ep.get(("next", keys.VISION)).numpy(), real_feed.real_vision[1:])
    # its predictions are the one-step ones: after frame 0 they differ from the closed-loop imagination
    assert np.array_equal(real_feed.imagined_vision[:2], plain.imagined_vision[:2])
    assert not np.array_equal(real_feed.imagined_vision[2:], plain.imagined_vision[2:])

    # change the world after the first step: the real frames change, the imagination and its actions do not
    def moved_env(*, split="all", seed=None, max_steps=None):
        return _ObjectsMoveAway(vocabulary=loaded.vocabulary, split=split, seed=seed, max_steps=max_steps or 30)

    monkeypatch.setattr(loaded, "make_env", moved_env)
    moved = mental_plan(loaded, goal, seed=4, max_steps=4, view_size=32)
    moved_real_feed = mental_plan(loaded, goal, seed=4, max_steps=4, view_size=32, feed="real")
    assert np.array_equal(moved.real_vision[0], plain.real_vision[0])
    assert not np.array_equal(moved.real_vision[1:], plain.real_vision[1:])
    assert np.array_equal(moved.imagined_vision, plain.imagined_vision)
    assert np.array_equal(moved.actions, plain.actions)
    assert not np.array_equal(moved_real_feed.actions, real_feed.actions)  # real inputs do steer ordinary acting


def test_mental_plan_bad_input(loaded):
    with pytest.raises(ValueError, match="feed"):
        mental_plan(loaded, _set1_goal(), feed="dream")
    with pytest.raises(LanguageError, match="outside vocabulary"):
        mental_plan(loaded, "touch the top yellow pillar")
    with pytest.raises(LanguageError):
        mental_plan(loaded, "touch the yellow")


# ------------------------------------------------------------------------------------------------ command line
def test_cli_collect_latents_then_pca(checkpoint, tmp_path, capsys):
    out = tmp_path / "latents.npz"
    rc = main(
        ["collect-latents", "--checkpoint", str(checkpoint), "--out", str(out), "--episodes-per-goal", "1"]
        + ["--max-steps", "1", "--seed", "3", "--threads", "1"]
    )
    text = capsys.readouterr().out
    assert rc == 0 and out.is_file()
    assert "48 goals x 1 episodes" in text and "two distinct objects in every episode: True" in text
    latents = CommandLatents.load(out)
    assert len(latents) == 96 and latents.epoch == 2  # 48 episodes of one step: frames 0 and 1
    rc = main(["pca", "--latents", str(out), "--out", str(tmp_path / "fig"), "--formats", "png"])
    assert rc == 0 and (tmp_path / "fig" / "command_pca.png").is_file()
    printed = capsys.readouterr().out
    assert "verb order within each colour, PC1: mean Spearman" in printed and "PC2: mean Spearman" in printed


def test_cli_plan_writes_arrays_and_figure(checkpoint, tmp_path, capsys):
    out = tmp_path / "plan"
    rc = main(
        ["plan", "--checkpoint", str(checkpoint), "--goal", "watch red pole", "--out", str(out)]
        + ["--max-steps", "3", "--view-size", "32", "--formats", "png", "--threads", "1"]
    )
    text = capsys.readouterr().out
    assert rc == 0
    arrays = load_planning_arrays(out / "mental_planning.npz")
    assert (out / "mental_planning.png").is_file()
    steps = arrays["truth"].shape[0]
    assert arrays["imagined"].shape == arrays["truth"].shape and arrays["real_views"].shape == (steps, 32, 32, 3)
    error = imagined_vision_error(arrays["imagined"], arrays["truth"])
    for t, e in enumerate(error):
        assert f"{t:4d}  {e:.5f}" in text
    assert '"watch red pole", epoch 2' in arrays["title"]


def test_cli_model_commands_report_bad_input(checkpoint, tmp_path, capsys):
    assert main(["plan", "--checkpoint", str(tmp_path / "x.pt"), "--goal", "watch red pole", "--out", "o"]) == 2
    assert "does not exist" in capsys.readouterr().err
    rc = main(["plan", "--checkpoint", str(checkpoint), "--goal", "touch the top yellow pillar", "--out", "o"])
    assert rc == 2 and "outside vocabulary" in capsys.readouterr().err
