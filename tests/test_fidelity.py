"""The reference-fidelity mode and the three defects it fixed: α on every update, independent Xavier-normal
critics, the arm's size; the reference's update order, α sample, (1 − done) target, log-probability and update
timing (``docs/differences.rst``)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from _episodes import padded_episodes
from tensordict import TensorDict

from torchrl_cdd import keys
from torchrl_cdd.envs import urdf
from torchrl_cdd.fidelity import FIDELITY_FLAG_NAMES, FIDELITY_MODES, fidelity_flags
from torchrl_cdd.modules import make_critic
from torchrl_cdd.modules.distributions import ReferenceTanhNormal
from torchrl_cdd.trainers import CDDOptimizationStepper, make_agent, make_losses, make_optimizers
from torchrl_cdd.trainers.replay import EpisodeReplayTrainer, make_replay_buffer

FIDELITIES = ("reference", "improved")


def _stepper(fidelity: str, actor_delay: int = 2, seed: int = 0):
    torch.manual_seed(seed)
    agent = make_agent(fidelity=fidelity)
    losses = make_losses(agent, fidelity=fidelity)
    optimizers = make_optimizers(losses)
    return losses, CDDOptimizationStepper(losses, optimizers, actor_delay=actor_delay, fidelity=fidelity)


def _params(tensors) -> list[torch.Tensor]:
    return [t.detach().clone() for t in tensors]


# ------------------------------------------------------------------------------------------------ defect 1: α
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_alpha_steps_on_every_update_and_the_actor_on_every_second(fidelity: str) -> None:
    losses, stepper = _stepper(fidelity)
    sac = losses.sac
    alphas = [sac.log_alpha.item()]
    actors = [_params(sac.actor_network_params.values(True, True))]
    for _ in range(4):
        stepper.update(padded_episodes())
        alphas.append(sac.log_alpha.item())
        actors.append(_params(sac.actor_network_params.values(True, True)))
    assert all(a != b for a, b in zip(alphas, alphas[1:], strict=False))  # every update moves log α
    moved = [
        any(not torch.equal(x, y) for x, y in zip(a, b, strict=True)) for a, b in zip(actors, actors[1:], strict=False)
    ]
    # the actor steps on even epochs (the reference's epochs % 2 == 0); with the reference's timing the first
    # update is epoch 2's, with the improved timing epoch 1's
    assert moved == ([True, False, True, False] if fidelity == "reference" else [False, True, False, True])
    # the entropy is far above the target, so log α falls by about Adam's lr per update (reference_code.rst §4.9)
    assert alphas[-1] == pytest.approx(alphas[0] - 4 * 3e-4, abs=2e-5)


# ------------------------------------------------------------------------------------------------ defect 2: critics
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_each_critic_starts_xavier_normal_with_zero_biases(fidelity: str) -> None:
    # the loss trains the agent's own critics, as drawn (TorchRL would re-sample an expanded single critic)
    agent = make_agent(fidelity=fidelity)
    params = make_losses(agent, fidelity=fidelity).sac.qvalue_network_params
    for i, critic in enumerate(agent.critics):
        for name, value in critic.named_parameters():
            torch.testing.assert_close(params.get(tuple(name.split("."))).data[i], value.data, rtol=0, atol=0)
    # each critic's weights: Xavier-normal, from the reference's fan-in (pooled over draws for the small layers)
    silent_voice = 256 if fidelity == "reference" else 0
    squares: dict[str, list[float]] = {}
    for _ in range(64):
        critic = make_critic(fidelity=fidelity)
        assert not torch.equal(critic.module.net[0].weight, agent.critics[0].module.net[0].weight)
        for name, value in critic.named_parameters():
            if name.endswith("bias"):
                assert torch.all(value == 0), name
            elif value.dim() == 2:
                fan_out, fan_in = value.shape
                fan_in += silent_voice if name == "module.net.0.weight" else 0
                squares.setdefault(name, []).append(value.pow(2).mean().item() * (fan_in + fan_out) / 2)
    assert len(squares) == 4  # the action encoder and the three Q layers
    for name, r in squares.items():
        assert math.sqrt(sum(r) / len(r)) == pytest.approx(1.0, abs=0.05), name


# ------------------------------------------------------------------------------------------------ defect 3: arm
def test_arm_and_its_slabs_have_the_reference_size_and_place() -> None:
    slabs = {s.name: s for s in urdf.sensor_slabs()}
    top = slabs["arm_sensor_0_top"]
    assert top.link == "joint_2" and top.size == pytest.approx((3.5, 0.4, urdf.SLAB_THICKNESS))
    assert top.centre == pytest.approx((1.95, 0.0, 0.2))
    assert top.centre[0] - top.size[0] / 2 == pytest.approx(0.2)  # nothing of the arm behind the pitch axis
    assert top.centre[0] + top.size[0] / 2 == pytest.approx(3.7)
    assert slabs["arm_sensor_0_left"].size == pytest.approx((3.5, urdf.SLAB_THICKNESS, 0.4))
    assert slabs["arm_sensor_0_left"].centre == pytest.approx((1.95, 0.2, 0.0))
    hand_top = slabs["hand_sensor_0_top"]
    assert hand_top.centre[2] == pytest.approx(top.centre[2])  # the hand's top is flush with the arm's top
    assert hand_top.centre[0] - hand_top.size[0] / 2 == pytest.approx(3.7)  # the hand starts where the arm ends
    for reference in (False, True):
        assert '<box size="3.5 0.4 0.4"/>' in urdf.robot_urdf(reference)
        assert '<box size="7 0.8 0.8"/>' not in urdf.robot_urdf(reference)


# ------------------------------------------------------------------------------------------------ update order
def test_reference_order_actor_on_updated_critics_and_alpha_on_a_fresh_sample_of_the_updated_actor() -> None:
    seen: dict[str, list[torch.Tensor]] = {}
    for fidelity in FIDELITIES:
        losses, stepper = _stepper(fidelity, actor_delay=1)
        sac = losses.sac
        actor_loss, fresh = sac.actor_loss, sac.fresh_log_prob

        def spy_actor(td, _f=fidelity, _loss=actor_loss, _sac=sac):
            seen[f"{_f}/critics_at_actor"] = _params(_sac.qvalue_network_params.values(True, True))
            return _loss(td)

        def spy_fresh(td, _f=fidelity, _fresh=fresh, _sac=sac):
            seen[f"{_f}/actor_at_alpha"] = _params(_sac.actor_network_params.values(True, True))
            return _fresh(td)

        sac.actor_loss, sac.fresh_log_prob = spy_actor, spy_fresh
        before = _params(sac.qvalue_network_params.values(True, True))
        stepper.update(padded_episodes())
        after_critics = _params(sac.qvalue_network_params.values(True, True))
        after_actor = _params(sac.actor_network_params.values(True, True))
        same = [torch.equal(a, b) for a, b in zip(seen[f"{fidelity}/critics_at_actor"], after_critics, strict=True)]
        if fidelity == "reference":
            assert all(same)  # the actor loss saw the stepped critics
            assert all(torch.equal(a, b) for a, b in zip(seen["reference/actor_at_alpha"], after_actor, strict=True))
        else:
            assert all(torch.equal(a, b) for a, b in zip(seen["improved/critics_at_actor"], before, strict=True))
            assert "improved/actor_at_alpha" not in seen  # α reuses the actor loss's sample


def test_reference_update_logs_the_same_metrics_as_improved() -> None:
    names = {}
    for fidelity in FIDELITIES:
        _, stepper = _stepper(fidelity)
        metrics = stepper.update(padded_episodes())
        assert all(torch.isfinite(v) for v in metrics.values())
        names[fidelity] = set(metrics.keys())
    assert names["improved"] <= names["reference"]


# ------------------------------------------------------------------------------------------------ target
@pytest.mark.parametrize(("fidelity", "bootstraps"), [("reference", False), ("improved", True)])
def test_time_limit_stops_the_target_only_in_reference(fidelity: str, bootstraps: bool) -> None:
    losses = make_losses(make_agent(), fidelity=fidelity)
    estimator = losses.sac.value_estimator
    td = TensorDict(
        {
            "next": {
                keys.REWARD: torch.zeros(1, 2, 1),
                "total_reward": torch.zeros(1, 2, 1),
                "state_value": torch.full((1, 2, 1), 5.0),
                keys.DONE: torch.tensor([[[False], [True]]]),
                keys.TERMINATED: torch.zeros(1, 2, 1, dtype=torch.bool),
                keys.TRUNCATED: torch.tensor([[[False], [True]]]),
            }
        },
        [1, 2],
    )
    target = estimator.value_estimate(td).squeeze(-1)
    assert target[0, 0].item() == pytest.approx(0.9 * 5.0)
    assert target[0, 1].item() == pytest.approx(0.9 * 5.0 if bootstraps else 0.0)


# ------------------------------------------------------------------------------------------------ log-probability
def test_reference_log_prob_is_the_references_formula() -> None:
    torch.manual_seed(1)
    loc, scale = torch.randn(6, 4) * 2, torch.rand(6, 4) + 0.05
    dist = ReferenceTanhNormal(loc, scale, low=-1.0, high=1.0)
    torch.manual_seed(2)
    action, log_prob = dist.rsample_and_log_prob()
    torch.manual_seed(2)
    u = loc + scale * torch.randn(6, 4)
    by_hand = (torch.distributions.Normal(loc, scale).log_prob(u) - torch.log(1 - torch.tanh(u) ** 2 + 1e-6)).sum(-1)
    torch.testing.assert_close(action, torch.tanh(u))
    torch.testing.assert_close(log_prob, by_hand)
    probe = TensorDict({keys.HIDDEN: torch.zeros(1, 256)}, [1])
    assert type(make_agent().actor.get_dist(probe)) is ReferenceTanhNormal
    assert type(make_agent(fidelity="improved").actor.get_dist(probe)) is not ReferenceTanhNormal


# ------------------------------------------------------------------------------------------------ update timing
def test_reference_timing_updates_before_storing_the_new_episode() -> None:
    replay = make_replay_buffer(capacity=8, max_steps=5, batch_size=4, seed=0)
    hook = EpisodeReplayTrainer(replay, batch_size=4, store_after_update=True)
    first, second = padded_episodes(lengths=(5,)), padded_episodes(lengths=(3,), seed=2)
    hook.extend(first)
    assert len(replay) == 0
    with pytest.raises(StopIteration):  # epoch 1: no update (the Trainer stops this batch's optimisation)
        hook.sample(first)
    hook.extend(second)
    assert len(replay) == 1  # epoch 2's update sees episode 1 only
    torch.testing.assert_close(hook.sample(second)[keys.ACTION], first[keys.ACTION])
    state = hook.state_dict()
    other = EpisodeReplayTrainer(
        make_replay_buffer(capacity=8, max_steps=5, batch_size=4), batch_size=4, store_after_update=True
    )
    other.load_state_dict(state)
    assert torch.equal(other.pending[keys.ACTION], second[keys.ACTION])
    immediate = EpisodeReplayTrainer(
        make_replay_buffer(capacity=8, max_steps=5, batch_size=4), batch_size=4, store_after_update=False
    )
    immediate.extend(first)
    assert len(immediate.replay_buffer) == 1


def test_fidelity_is_validated() -> None:
    with pytest.raises(ValueError, match="fidelity must be one of reference, improved"):
        make_agent(fidelity="paper")
    with pytest.raises(ValueError, match="fidelity"):
        make_losses(make_agent(), fidelity="exact")
    with pytest.raises(ValueError, match="unknown fidelity flag.*done_handling.*the flags are done_at_time_limit"):
        fidelity_flags("reference", done_handling=False)
    with pytest.raises(TypeError, match="fidelity flag sequential_sac must be True or False, got 'no'"):
        fidelity_flags("improved", sequential_sac="no")


# ------------------------------------------------------------------------------------------------ the flags
def test_a_mode_is_one_named_flag_per_row_of_the_differences_table() -> None:
    assert set(fidelity_flags("reference").as_dict().values()) == {True}
    assert set(fidelity_flags("improved").as_dict().values()) == {False}
    flags = fidelity_flags("reference", done_at_time_limit=False)
    assert not flags.done_at_time_limit and flags.padding_dilution and fidelity_flags(flags) is flags
    table = (Path(__file__).parents[1] / "docs" / "differences.rst").read_text()
    rows = table.split("What differs between the modes")[1].split("Fixed in both modes")[0]
    named = {name for name in FIDELITY_FLAG_NAMES if f"``{name}``" in rows}
    assert named == set(FIDELITY_FLAG_NAMES)
    assert rows.count("   * - ") - 1 == len(FIDELITY_FLAG_NAMES)  # one row per flag, after the header row


def test_no_code_outside_the_fidelity_module_compares_a_modes_name() -> None:
    """The mode's name is read in one function (:func:`fidelity_flags`); everything else reads flags."""
    import ast

    package = Path(__file__).parents[1] / "torchrl_cdd"
    found = []
    for path in package.rglob("*.py"):
        if path.name == "fidelity.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Compare):
                operands = [node.left, *node.comparators]
                if any(isinstance(o, ast.Constant) and o.value in FIDELITY_MODES for o in operands):
                    found.append(f"{path.relative_to(package)}:{node.lineno}")
    assert found == []


@pytest.mark.parametrize(
    ("fidelity", "flags", "first"),
    [("reference", {}, 2), ("improved", {}, 1), ("reference", {"store_after_update": False}, 1)],
)
def test_in_a_run_the_first_update_is_at_the_fidelitys_epoch(tmp_path, fidelity: str, flags: dict, first: int) -> None:
    """Each mode's update timing, and one flag changed alone from the run's config: the rest stays the mode's."""
    from torchrl_cdd.trainers import CDDTrainingRun

    run = CDDTrainingRun(
        tmp_path, epochs=3, seed=0, fidelity=fidelity, vocabulary=1, batch_size=2, replay_capacity=8, test_every=0,
        sweep_every=0, strip_every=0, logger=None, progress_bar=False, checkpoint_every=0, keep_every=0, **flags,
    )  # fmt: skip
    assert run.stepper.fidelity == fidelity_flags(fidelity, **flags)
    assert run.losses.sac.tensor_keys.terminated == (keys.DONE if fidelity == "reference" else keys.TERMINATED)
    seen: list[tuple[int, int]] = []
    update = run.stepper.update

    def spy(batch):
        seen.append((run.counter.epoch + 1, len(run.replay)))  # (the epoch in progress, episodes stored)
        return update(batch)

    run.stepper.update = spy
    run.train()
    if first == 2:
        assert seen == [(2, 1), (3, 2)]  # update k samples episodes 1..k-1; epoch 1 makes none
    else:
        assert seen == [(1, 1), (2, 2), (3, 3)]


def test_bf16_precision_runs_the_world_model_under_autocast_and_keeps_the_rest_fp32() -> None:
    """``precision="bf16"``: the world model's forward in bf16 autocast; what it leaves for the curiosity and the
    SAC, every weight and the next update are fp32, and the update is the fp32 one up to bf16 rounding."""
    results = {}
    for precision in ("fp32", "bf16"):
        losses, stepper = _stepper("reference")
        stepper.precision = precision
        batch = padded_episodes()
        metrics = stepper.update(batch)
        assert all(v.dtype != torch.bfloat16 for v in batch.values(True, True)), precision
        assert all(p.dtype == torch.float32 for p in losses.free_energy.world_model.parameters())
        assert all(torch.isfinite(v) for v in metrics.values())
        results[precision] = metrics
    fp32, bf16 = results["fp32"], results["bf16"]
    assert fp32["loss_accuracy_vision"] != bf16["loss_accuracy_vision"]  # really another arithmetic
    for key in ("loss_accuracy_vision", "loss_accuracy_touch", "loss_qvalue"):
        assert float(bf16[key]) == pytest.approx(float(fp32[key]), rel=0.05), key
    with pytest.raises(ValueError, match="precision"):
        CDDOptimizationStepper(losses, make_optimizers(losses), precision="fp16")


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_no_chart_is_a_scaled_copy_of_another(fidelity: str) -> None:
    _, stepper = _stepper(fidelity)
    batch = padded_episodes()
    metrics = stepper.update(batch)
    modalities = stepper.losses.free_energy.modalities
    assert all(f"kl_{m}" in metrics and f"nll_{m}" in metrics for m in modalities)
    weighted = {f"loss_{t}_{m}" for m in modalities for t in ("complexity", "accuracy")}
    if fidelity == "improved":  # over valid frames only, β_m·KL_m and υ_m·NLL_m are constant multiples: not logged
        assert not weighted & set(metrics.keys())
        return
    assert weighted <= set(metrics.keys())
    # the reference divides by the padded frames too: the ratio to the raw measure is the batch's valid fraction,
    # not a constant of the loss
    fe = stepper.losses.free_energy
    ratio = float(metrics["loss_accuracy_vision"]) / (float(fe.upsilon_vision) * float(metrics["nll_vision"]))
    assert ratio < 1.0
