"""The SAC-GRU baseline: size, updates, gradient isolation, recurrent acting in a collector, training and resume."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch
from _episodes import padded_episodes
from torchrl.collectors import Collector

from torchrl_cdd import keys
from torchrl_cdd.baselines import (
    SACGRUOptimizationStepper,
    make_sac_gru_agent,
    make_sac_gru_losses,
    make_sac_gru_optimizers,
    sac_gru_parameter_counts,
)
from torchrl_cdd.baselines.sac_gru import parameter_groups
from torchrl_cdd.language import LanguageError, restrict_verbs, vocabulary
from torchrl_cdd.trainers import CDDTrainingRun, CheckpointError, make_collector, make_env, save_checkpoint

#: Paper Supplementary "Experiment 1": "the number of learning parameters was set as 2,874,013".
PAPER_BASELINE_PARAMETERS = 2_874_013


def _setup(actor_delay: int = 2, seed: int = 0):
    torch.manual_seed(seed)
    agent = make_sac_gru_agent()
    losses = make_sac_gru_losses(agent)
    optimizers = make_sac_gru_optimizers(agent, losses)
    return agent, losses, SACGRUOptimizationStepper(agent, losses, optimizers, actor_delay=actor_delay)


def _snapshot(module: torch.nn.Module | list[torch.Tensor]) -> list[torch.Tensor]:
    params = module.parameters() if isinstance(module, torch.nn.Module) else module
    return [p.detach().clone() for p in params]


def _changed(before: list[torch.Tensor], after: list[torch.Tensor]) -> bool:
    return any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))


# ---------------------------------------------------------------------------------------------------- size
def test_parameter_count_is_the_papers_within_ten_percent() -> None:
    agent, losses, _ = _setup()
    counts = sac_gru_parameter_counts(agent)
    assert abs(counts["total"] - PAPER_BASELINE_PARAMETERS) / PAPER_BASELINE_PARAMETERS < 0.10
    assert counts["total"] == 2_958_390  # the figure documented in docs/reproducing.rst
    assert counts["actor_encoder.gru"] == counts["critic_encoder.gru"] == 3 * 384 * (672 + 384 + 2)
    # the counts are exactly what the optimisers train (α aside)
    groups = parameter_groups(agent, losses)
    assert sum(p.numel() for p in groups["critic"] + groups["actor"]) == counts["total"]
    assert {id(p) for p in groups["critic"]}.isdisjoint({id(p) for p in groups["actor"]})


# ---------------------------------------------------------------------------------------------------- updates
def test_updates_change_each_network_on_the_paper_schedule() -> None:
    agent, losses, stepper = _setup(actor_delay=2)
    groups = parameter_groups(agent, losses)
    batch = padded_episodes()
    before = {name: _snapshot(params) for name, params in groups.items()}
    encoders_before = [_snapshot(agent.actor_encoder), _snapshot(agent.critic_encoder)]
    target_before = _snapshot(list(losses.sac.target_qvalue_network_params.values(True, True)))

    metrics = stepper.update(batch.clone())  # the first update: the actor waits (actor_delay 2)
    assert all(torch.isfinite(v) for v in metrics.values())
    assert {"loss_qvalue", "loss_actor", "loss_alpha", "alpha", "entropy"} <= set(metrics.keys())
    after = {name: _snapshot(params) for name, params in groups.items()}
    assert _changed(before["critic"], after["critic"])
    assert not _changed(before["actor"], after["actor"])  # the actor waits for every 2nd update
    assert _changed(before["alpha"], after["alpha"])  # α steps on every update (reference_code.rst §4.6)
    assert _changed(target_before, _snapshot(list(losses.sac.target_qvalue_network_params.values(True, True))))

    stepper.update(batch.clone())
    final = {name: _snapshot(params) for name, params in groups.items()}
    assert _changed(after["actor"], final["actor"])
    assert _changed(after["alpha"], final["alpha"])
    # both recurrent encoders learn, their GRUs included
    assert _changed(encoders_before[0], _snapshot(agent.actor_encoder))
    assert _changed(encoders_before[1], _snapshot(agent.critic_encoder))
    for encoder in agent.encoders:
        assert encoder.gru.gru.weight_hh_l0.grad is not None and encoder.gru.gru.weight_hh_l0.grad.abs().sum() > 0
    assert not agent.actor_encoder.training and not agent.critic_encoder.training  # back in eval mode for acting


def test_each_loss_trains_its_own_networks_only() -> None:
    """The critic encoder's gradient is the critic loss's alone (the actor loss sees its output too), and the actor
    encoder's is the actor loss's alone."""
    batch = padded_episodes()
    agent_a, _, stepper = _setup(actor_delay=1, seed=0)
    torch.manual_seed(5)
    stepper.update(batch.clone())

    agent_b, losses_b, _ = _setup(actor_delay=1, seed=0)
    torch.manual_seed(5)
    td = batch.clone()
    for encoder in agent_b.encoders:
        encoder.train()
    for encoder in agent_b.encoders:
        encoder(td)
    for encoder in agent_b.encoders:
        encoder.eval()
    out = losses_b.sac(td)
    critic_params = list(agent_b.critic_encoder.parameters())
    actor_params = list(agent_b.actor_encoder.parameters())
    grad_q = torch.autograd.grad(out["loss_qvalue"], critic_params, retain_graph=True, allow_unused=True)
    grad_pi = torch.autograd.grad(out["loss_actor"], actor_params, allow_unused=True)
    for p, g in zip(agent_a.critic_encoder.parameters(), grad_q, strict=True):
        expected = torch.zeros_like(p) if g is None else g
        assert p.grad is not None and torch.allclose(p.grad, expected, atol=1e-6)
    for p, g in zip(agent_a.actor_encoder.parameters(), grad_pi, strict=True):
        expected = torch.zeros_like(p) if g is None else g
        assert p.grad is not None and torch.allclose(p.grad, expected, atol=1e-6)
    # the actor loss does reach the critic encoder through the Q heads' input: isolation is not vacuous
    td = batch.clone()
    for encoder in agent_b.encoders:
        encoder(td)
    leak = torch.autograd.grad(losses_b.sac(td)["loss_actor"], critic_params, allow_unused=True)
    assert any(g is not None and g.abs().sum() > 0 for g in leak)


def test_recurrent_encoder_masks_padding_and_rejects_bad_input() -> None:
    agent, _, _ = _setup()
    batch = padded_episodes(lengths=(5, 2))
    td = agent.critic_encoder(batch.clone())
    h, h_next = td[keys.CRITIC_HIDDEN], td["next", keys.CRITIC_HIDDEN]
    assert h.shape == h_next.shape == (2, 5, 384)
    assert torch.equal(h_next[:, :-1], h[:, 1:].detach())  # next = the following frame, where both exist
    assert h[1, 3:].abs().sum() == 0 and h_next[1, 2:].abs().sum() == 0  # frames after the end are zero
    assert h[1, :2].abs().sum() > 0 and not h_next.requires_grad and h.requires_grad
    # the padding's content does not leak into valid frames
    other = batch.clone()
    other["next", keys.VISION][1, 3:] = 1.0
    assert torch.equal(agent.critic_encoder(other)[keys.CRITIC_HIDDEN][1, :2], h[1, :2])
    with pytest.raises(ValueError, match=r"\[B, T\]"):
        agent.actor_encoder(batch[:, 0].clone())
    bad = batch.clone()
    bad[keys.IS_INIT][0, 2] = True
    with pytest.raises(ValueError, match="one episode per row"):
        agent.actor_encoder(bad)
    with pytest.raises(KeyError, match="touch"):
        agent.actor_encoder(batch.clone().exclude(("next", keys.TOUCH)))


# ---------------------------------------------------------------------------------------------------- acting
def test_acting_policy_resets_its_gru_state_between_episodes_in_a_collector() -> None:
    agent, _, _ = _setup()
    env = make_env(vocabulary=1, max_steps=4, seed=0)
    collector = Collector(env, agent.policy, frames_per_batch=8, total_frames=8, auto_register_policy_transforms=True)
    try:
        data = next(iter(collector))
    finally:
        collector.shutdown()
    is_init = data[keys.IS_INIT].squeeze(-1)
    assert is_init.tolist() == [True, False, False, False] * 2  # two 4-step episodes
    belief, prev_action = data[keys.BELIEF], data[keys.PREV_ACTION]
    assert belief.shape == (8, 1, 384)
    assert belief[is_init].abs().sum() == 0 and prev_action[is_init].abs().sum() == 0
    for t in (1, 2, 3, 5, 6, 7):  # within an episode the state is carried
        assert torch.equal(belief[t], data["next", keys.BELIEF][t - 1])
        assert torch.equal(prev_action[t], data[keys.ACTION][t - 1])
    assert data["next", keys.BELIEF][3].abs().sum() > 0
    # had the state been carried over into the second episode, its first belief would differ
    carried = data[4].clone().exclude(keys.HIDDEN).set(keys.BELIEF, data["next", keys.BELIEF][3])
    carried.set(keys.IS_INIT, torch.zeros(1, dtype=torch.bool))
    with torch.no_grad():
        assert not torch.allclose(agent.policy(carried)[keys.HIDDEN], data[keys.HIDDEN][4])


def test_acting_beliefs_equal_the_training_recurrence() -> None:
    """The policy's per-step h_t in the collector equals the encoder's recurrent pass over the stored episode."""
    agent, _, _ = _setup()
    collector = make_collector(lambda: make_env(vocabulary=1, max_steps=6, seed=2), agent.policy, max_steps=6)
    try:
        episode = next(iter(collector)).clone()
    finally:
        collector.shutdown()
    mask = episode[keys.MASK]
    acting = episode[keys.HIDDEN].clone()
    with torch.no_grad():
        td = agent.actor_encoder(episode)  # eval mode: the same BatchNorm statistics as acting
    assert torch.allclose(td[keys.HIDDEN][mask], acting[mask], atol=1e-5)
    assert torch.allclose(td["next", keys.HIDDEN][mask][:-1], acting[mask][1:], atol=1e-5)


# ---------------------------------------------------------------------------------------------------- training
SMALL = dict(
    architecture="sac_gru",
    curiosity="none",
    vocabulary=1,
    batch_size=2,
    replay_capacity=8,
    test_every=2,
    rolling_window=10,
    sweep_every=2,
    sweep_max_goals=1,
    scalar_every=1,
    strip_every=0,
    progress_bar=False,
    keep_every=0,
    logger=None,
)


def _state(run: CDDTrainingRun) -> dict[str, torch.Tensor]:
    out = {f"actor_encoder.{k}": v for k, v in run.agent.actor_encoder.state_dict().items()}
    out.update({f"critic_encoder.{k}": v for k, v in run.agent.critic_encoder.state_dict().items()})
    out.update({f"sac.{k}": v for k, v in run.losses.sac.state_dict().items()})
    return {k: v.detach().clone() for k, v in out.items()}


def _rows(path: Path) -> list[tuple[str, ...]]:
    with (path / "episodes.csv").open() as f:
        return [(r["epoch"], r["phase"], r["verb"], r["colour"], r["shape"], r["steps"]) for r in csv.DictReader(f)]


def test_training_run_with_the_baseline_resumes_exactly(tmp_path: Path) -> None:
    straight = CDDTrainingRun(tmp_path / "straight", epochs=4, seed=3, checkpoint_every=0, **SMALL)
    before = _state(straight)
    straight.train()
    after = _state(straight)
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("actor_encoder."))
    with (tmp_path / "straight" / "scalars.csv").open() as f:
        tags = {r["tag"] for r in csv.DictReader(f)}
    assert {"loss/qvalue", "loss/actor", "loss/alpha", "train/alpha", "train/success"} <= tags
    assert not any(t.startswith("curiosity/") for t in tags)

    CDDTrainingRun(tmp_path / "resumed", epochs=2, seed=3, checkpoint_every=2, **SMALL).train()
    resumed = CDDTrainingRun(tmp_path / "resumed", epochs=4, seed=3, checkpoint_every=2, **SMALL)
    assert resumed.counter.epoch == 2
    resumed.train()
    final = _state(resumed)
    assert after.keys() == final.keys()
    for k in after:
        assert torch.equal(after[k], final[k]), k
    assert _rows(tmp_path / "straight") == _rows(tmp_path / "resumed")


def test_baseline_settings_are_checked(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="curiosity='none'"):
        CDDTrainingRun(tmp_path / "a", architecture="sac_gru", logger=None, progress_bar=False)
    with pytest.raises(ValueError, match="agent.architecture=.lstm. is invalid: expected cdd or sac_gru"):
        CDDTrainingRun(tmp_path / "b", architecture="lstm", logger=None, progress_bar=False)
    run = CDDTrainingRun(tmp_path / "c", epochs=2, seed=1, resume="never", **SMALL)
    assert run.fingerprint["architecture"] == "sac_gru" and run.fingerprint["hidden_size"] == 384
    run.close()
    # a checkpoint of the paper's model (older ones carry no "architecture") is refused, naming the difference
    legacy = {k: v for k, v in run.fingerprint.items() if k != "architecture"}
    save_checkpoint(tmp_path / "c" / "checkpoints" / "last.pt", epoch=1, state={}, fingerprint=legacy)
    with pytest.raises(CheckpointError, match="architecture: checkpoint has 'cdd', this run has 'sac_gru'"):
        CDDTrainingRun(tmp_path / "c", epochs=2, seed=1, **SMALL)


# ---------------------------------------------------------------------------------------------------- vocabulary
def test_restrict_verbs_keeps_each_verbs_split() -> None:
    full = vocabulary(3)
    three = restrict_verbs(full, ["watch", "be near", "push_forward"])
    assert three.verbs == (0, 1, 3) and three.colours == full.colours and three.shapes == full.shapes
    assert len(three.goals("train")) == 30 and len(three.goals("test")) == 60
    for verb in three.verbs:
        assert three.goals("train", verb) == full.goals("train", verb)
        assert three.goals("test", verb) == full.goals("test", verb)
    assert three.name == "set3:watch+be_near+push_forward"
    assert restrict_verbs(full, [3, 0, 1]).train == three.train
    for bad, message in (([], "empty"), (["jump"], "unknown verb"), ([0, "watch"], "repeat"), ("watch", "list")):
        with pytest.raises(LanguageError, match=message):
            restrict_verbs(full, bad)
    with pytest.raises(LanguageError, match="has no verb be near"):
        restrict_verbs(vocabulary(1), ["be near"])


def test_run_passes_alpha_init_to_the_baseline(tmp_path: Path) -> None:
    default = CDDTrainingRun(tmp_path / "default", epochs=1, **SMALL)
    assert float(default.losses.sac.log_alpha.exp()) == pytest.approx(1.0)  # the baseline's own start
    chosen = CDDTrainingRun(tmp_path / "chosen", epochs=1, alpha_init=0.05, **SMALL)
    assert float(chosen.losses.sac.log_alpha.exp()) == pytest.approx(0.05)
