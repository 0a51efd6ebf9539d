"""Hindsight from the feedback voice (``replay.hindsight``) and the other training levers of the ``fast`` presets."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp

from torchrl_cdd import keys
from torchrl_cdd.envs.cdd_env import CDDEnv
from torchrl_cdd.envs.rules import RuleThresholds, win_reward
from torchrl_cdd.envs.scripted import OracleController
from torchrl_cdd.language import Goal, Vocabulary, paper_exceptions, vocabulary
from torchrl_cdd.trainers.config import ConfigError, TrainConfig
from torchrl_cdd.trainers.hindsight import FeedbackHindsight, completed_feedback
from torchrl_cdd.trainers.replay import make_replay_buffer

DURATIONS = torch.tensor(RuleThresholds().durations)


def _episode(env: CDDEnv, goal: Goal, seed: int, oracle: bool, rng: np.random.Generator) -> TensorDict:
    """One episode of ``env`` commanded ``goal``, acted by the oracle or uniformly at random, padded to 30 steps."""
    env.set_seed(seed)
    td = env.reset(TensorDict({keys.GOAL: torch.tensor([goal.verb, goal.colour, goal.shape])}, batch_size=[]))
    controller = OracleController(env)
    controller.reset()
    steps = []
    for _ in range(30):
        action = controller.act() if oracle else rng.uniform(-1, 1, 4)
        td[keys.ACTION] = torch.as_tensor(action, dtype=torch.float32)
        td = env.step(td)
        steps.append(td.exclude(keys.GOAL).clone())
        if bool(td["next", keys.DONE].any()):
            break
        td = step_mdp(td)
    episode = torch.stack(steps)
    episode.set(keys.MASK, torch.ones(episode.shape, dtype=torch.bool))
    return episode


def test_the_feedback_completes_the_commanded_goal_exactly_where_the_arena_declares_the_win() -> None:
    """The relabelling rule (a phrase heard for its verb's duration) against the arena's own win test, on oracle
    episodes (wins of every verb) and random ones (mostly failures)."""
    env = CDDEnv(split="all", seed=0)
    rng = np.random.default_rng(0)
    wins = failures = 0
    try:
        for k in range(36):
            goals = env.vocabulary.goals("all", verb=k % 6)
            goal = goals[int(rng.integers(len(goals)))]
            episode = _episode(env, goal, seed=500 + k, oracle=k % 3 != 2, rng=rng)
            completed, _ = completed_feedback(
                episode.get(("next", keys.FEEDBACK)).unsqueeze(0), episode.get(keys.MASK).unsqueeze(0), DURATIONS
            )
            commanded = (episode.get(("next", keys.FEEDBACK)) == torch.tensor(goal.tokens)).all(-1)
            heard = (completed[0] & commanded).nonzero().flatten().tolist()
            success = episode.get(("next", keys.SUCCESS)).flatten().nonzero().flatten().tolist()
            assert heard[:1] == success[:1], (goal.text, heard, success)
            wins += bool(success)
            failures += not success
    finally:
        env.close()
    assert wins >= 10 and failures >= 5  # both kinds were checked


def _replay_with(episodes: list[TensorDict]):
    replay = make_replay_buffer(capacity=len(episodes), batch_size=len(episodes), seed=0)
    for episode in episodes:
        length = episode.shape[0]
        padded = (
            torch.cat([episode, torch.zeros_like(episode[:1]).expand(30 - length).clone()]) if length < 30 else episode
        )
        replay.extend(padded.unsqueeze(0))
    return replay


def _scripted_feedback(length: int, phrases: dict[tuple[int, int], Goal], command: Goal, won: bool = False):
    """A [1, 30] episode whose feedback says ``phrase`` over each step range, commanded ``command``."""
    feedback = torch.zeros(30, 3, dtype=torch.long)
    for (start, stop), goal in phrases.items():
        feedback[start:stop] = torch.tensor(goal.tokens)
    mask = torch.arange(30) < length
    success = torch.zeros(30, 1, dtype=torch.bool)
    if won:
        success[length - 1] = True
    done = success.clone()
    done[length - 1] = True
    g = torch.Generator().manual_seed(0)
    td = TensorDict(
        {
            keys.COMMAND: torch.tensor(command.tokens).expand(30, 3).clone(),
            keys.FEEDBACK: torch.cat([torch.zeros(1, 3, dtype=torch.long), feedback[:-1]]),
            keys.VISION: torch.rand(30, 4, 16, 16, generator=g),
            keys.ACTION: torch.rand(30, 4, generator=g),
            keys.MASK: mask,
            "next": {
                keys.COMMAND: torch.tensor(command.tokens).expand(30, 3).clone(),
                keys.FEEDBACK: feedback,
                keys.VISION: torch.rand(30, 4, 16, 16, generator=g),
                keys.REWARD: torch.where(success, 10.0, 0.0),
                keys.DONE: done,
                keys.TERMINATED: done.clone(),
                keys.TRUNCATED: torch.zeros(30, 1, dtype=torch.bool),
                keys.SUCCESS: success,
            },
        },
        [30],
    )
    return torch.where(mask, td, torch.zeros_like(td)).set(keys.MASK, mask)


VOCAB = Vocabulary.custom(["watch red pillar", "be near green pole", "push left red pole"], name="hindsight_test")


def test_a_relabelled_episode_is_commanded_what_it_did_and_ends_there_with_the_win_reward() -> None:
    watch = Goal.parse("watch red pillar")
    command = Goal.parse("be near green pole")
    episode = _scripted_feedback(25, {(3, 12): watch}, command)  # watch heard on steps 3-11: completed at step 8
    hindsight = FeedbackHindsight(VOCAB, probability=1.0)
    out = hindsight(episode.unsqueeze(0))[0]
    mask = out.get(keys.MASK)
    assert mask.sum() == 9 and mask[:9].all()
    assert (out.get(keys.COMMAND)[:9] == torch.tensor(watch.tokens)).all()
    assert (out.get(("next", keys.COMMAND))[:9] == torch.tensor(watch.tokens)).all()
    reward = out.get(("next", keys.REWARD)).flatten()
    assert reward[8] == pytest.approx(win_reward(9)) and reward[:8].eq(0).all() and reward[9:].eq(0).all()
    for key in (keys.DONE, keys.TERMINATED, keys.SUCCESS):
        assert out.get(("next", key)).flatten().nonzero().flatten().tolist() == [8]
    assert torch.equal(out.get(keys.VISION)[:9], episode.get(keys.VISION)[:9])  # what the robot saw is kept
    assert out.get(keys.VISION)[9:].eq(0).all() and out.get(("next", keys.FEEDBACK))[9:].eq(0).all()


@pytest.mark.parametrize(
    "phrases, command, won, why",
    [
        ({(3, 7): Goal.parse("watch red pillar")}, Goal.parse("be near green pole"), False, "heard 4 of 6 steps"),
        ({(0, 9): Goal.parse("watch blue pillar")}, Goal.parse("be near green pole"), False, "an unlearned goal"),
        ({(0, 9): Goal.parse("watch red pillar")}, Goal.parse("be near green pole"), True, "the episode was won"),
        (
            {(0, 2): Goal.parse("push left red pole"), (3, 5): Goal.parse("push left red pole")},
            Goal.parse("be near green pole"),
            False,
            "a 3-step verb heard twice for 2 steps",
        ),
        ({(0, 9): Goal.parse("be near green pole")}, Goal.parse("be near green pole"), False, "its own command"),
    ],
)
def test_episodes_that_did_not_complete_a_new_learned_goal_are_left_alone(phrases, command, won, why) -> None:
    episode = _scripted_feedback(20, phrases, command, won=won)
    out = FeedbackHindsight(VOCAB, probability=1.0)(episode.unsqueeze(0))[0]
    assert (out == episode).all(), why


def test_a_push_heard_for_three_steps_completes_it_and_the_probability_is_a_per_episode_draw() -> None:
    push = Goal.parse("push left red pole")
    episodes = torch.stack([_scripted_feedback(20, {(5, 8): push}, Goal.parse("watch red pillar"))] * 400)
    eligible, step = FeedbackHindsight(VOCAB, probability=1.0).relabel_targets(episodes)
    assert eligible.all() and (step == 7).all()
    torch.manual_seed(3)
    out = FeedbackHindsight(VOCAB, probability=0.25)(episodes)
    relabelled = out.get(keys.MASK).sum(-1) == 8
    assert 0.18 < relabelled.float().mean() < 0.32
    torch.manual_seed(3)
    again = FeedbackHindsight(VOCAB, probability=0.25)(episodes)
    assert (again == out).all()  # seeded by torch's generator, which the run seeds and checkpoints


def test_the_replay_applies_it_to_sampled_episodes_and_keeps_what_it_stores() -> None:
    watch = Goal.parse("watch red pillar")
    stored = [_scripted_feedback(25, {(0, 6): watch}, Goal.parse("be near green pole")) for _ in range(3)]
    replay = _replay_with(stored)
    replay.append_transform(FeedbackHindsight(VOCAB, probability=1.0))
    sample = replay.sample()
    assert (sample.get(keys.MASK).sum(-1) == 6).all()
    assert (replay.storage[:3].get(keys.MASK).sum(-1) == 25).all()


def test_bad_settings_are_refused_naming_them() -> None:
    with pytest.raises(ValueError, match="probability must be a number in \\[0, 1\\]"):
        FeedbackHindsight(VOCAB, probability=1.5)
    with pytest.raises(ValueError, match="without exceptions"):
        FeedbackHindsight(vocabulary(3), probability=0.5, exceptions=paper_exceptions())
    with pytest.raises(ValueError, match="expects \\[B, T\\] episodes"):
        FeedbackHindsight(VOCAB, probability=0.5)(_scripted_feedback(5, {}, Goal.parse("watch red pillar")))
    with pytest.raises(ConfigError, match="replay.hindsight=2"):
        TrainConfig().replace(hindsight=2)
    with pytest.raises(
        ConfigError, match="replay.hindsight=0.5 is invalid: hindsight relabelling needs env.exceptions"
    ):
        TrainConfig().replace(hindsight=0.5, exceptions="exceptions")
    with pytest.raises(ConfigError, match="optim.alpha_lr=0"):
        TrainConfig().replace(alpha_lr=0)
    with pytest.raises(ConfigError, match="loss.sac_updates=0"):
        TrainConfig().replace(sac_updates=0)
    with pytest.raises(
        ConfigError, match="loss.td_lambda=0 is invalid: expected null \\(TD\\(0\\)\\) or a number in \\(0, 1\\]"
    ):
        TrainConfig().replace(td_lambda=0)


# ------------------------------------------------------------------------------ SAC steps per update, α's rate
def _stepper(sac_updates: int = 1, alpha_lr: float | None = None):
    from torchrl_cdd.trainers import CDDOptimizationStepper, make_agent, make_losses, make_optimizers

    torch.manual_seed(0)
    losses = make_losses(make_agent(fidelity="improved"), fidelity="improved")
    optimizers = make_optimizers(losses, alpha_lr=alpha_lr)
    stepper = CDDOptimizationStepper(losses, optimizers, fidelity="improved", sac_updates=sac_updates)
    return losses, optimizers, stepper


def test_sac_updates_repeat_the_sac_steps_and_step_the_actor_on_every_second_one() -> None:
    from _episodes import padded_episodes

    losses, optimizers, stepper = _stepper(sac_updates=3)
    calls = {"critic": 0, "actor": 0, "alpha": 0, "world_model": 0}
    for name, optimizer in optimizers.items():
        optimizer.register_step_post_hook(lambda *_, name=name: calls.__setitem__(name, calls[name] + 1))
    for _ in range(2):
        stepper.update(padded_episodes())
    # 2 updates x 3 SAC steps: the world model steps twice, critics and α six times, the actor on SAC steps 2, 4, 6
    assert calls == {"world_model": 2, "critic": 6, "alpha": 6, "actor": 3}
    with pytest.raises(ValueError, match="sac_updates must be a positive int"):
        _stepper(sac_updates=0)


def test_alpha_lr_sets_the_temperatures_rate_only() -> None:
    _, optimizers, _ = _stepper(alpha_lr=3e-3)
    assert optimizers["alpha"].param_groups[0]["lr"] == 3e-3
    assert {optimizers[n].param_groups[0]["lr"] for n in ("world_model", "critic", "actor")} == {3e-4}
