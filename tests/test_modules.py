"""Tests of the agent's modules: encoders, decoders, VRNN, world model, actor, critic and parameter counts (issue 3)."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch.distributions import Normal, kl_divergence
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_cdd import keys
from torchrl_cdd.modules import (
    VRNN,
    ActionEncoder,
    CDDWorldModel,
    ProprioceptionDecoder,
    ProprioceptionEncoder,
    TouchDecoder,
    TouchEncoder,
    VisionDecoder,
    VisionEncoder,
    VoiceDecoder,
    VoiceEncoder,
    agent_parameter_counts,
    count_parameters,
    make_actor,
    make_critic,
)
from torchrl_cdd.modules.vrnn import CORE_ORDER, SCALE_MAX, SCALE_MIN, STATE_MODALITIES

B, T = 3, 5
LATENT = {keys.VISION: 128, keys.TOUCH: 20, keys.PROPRIOCEPTION: 4, keys.COMMAND: 16, keys.FEEDBACK: 256}
EMBED = {keys.VISION: 128, keys.TOUCH: 20, keys.PROPRIOCEPTION: 4, keys.COMMAND: 256, keys.FEEDBACK: 256}
OBS = {
    keys.VISION: ((4, 16, 16), torch.float32),
    keys.TOUCH: ((16,), torch.float32),
    keys.PROPRIOCEPTION: ((4,), torch.float32),
    keys.COMMAND: ((3,), torch.int64),
    keys.FEEDBACK: ((3,), torch.int64),
}
PRED = {
    keys.VISION: (4, 16, 16),
    keys.TOUCH: (16,),
    keys.PROPRIOCEPTION: (4,),
    keys.COMMAND: (3, 18),
    keys.FEEDBACK: (3, 18),
}


@pytest.fixture(autouse=True)
def _threads():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _obs(b: int, t: int, g: torch.Generator) -> dict[str, torch.Tensor]:
    return {
        keys.VISION: torch.rand(b, t, 4, 16, 16, generator=g),
        keys.TOUCH: torch.rand(b, t, 16, generator=g),
        keys.PROPRIOCEPTION: torch.rand(b, t, 4, generator=g),
        keys.COMMAND: torch.randint(0, 18, (b, t, 3), generator=g),
        keys.FEEDBACK: torch.randint(0, 18, (b, t, 3), generator=g),
    }


def episode_batch(b: int = B, t: int = T, *, lengths: list[int] | None = None, seed: int = 0) -> TensorDict:
    """A [b, t] padded episode batch shaped like the collector's output (docs/keys.rst-3)."""
    g = torch.Generator().manual_seed(seed)
    td = TensorDict(_obs(b, t, g), [b, t])
    td["next"] = TensorDict(_obs(b, t, g), [b, t])
    # the command is constant through an episode, and the next frame's is the same
    td[keys.COMMAND] = td[keys.COMMAND][:, :1].expand(b, t, 3).clone()
    td["next", keys.COMMAND] = td[keys.COMMAND].clone()
    td[keys.ACTION] = torch.rand(b, t, 4, generator=g) * 2 - 1
    td[keys.PREV_ACTION] = torch.cat([torch.zeros(b, 1, 4), td[keys.ACTION][:, :-1]], 1)
    is_init = torch.zeros(b, t, 1, dtype=torch.bool)
    is_init[:, 0] = True
    td[keys.IS_INIT] = is_init
    lengths = lengths if lengths is not None else [t] * b
    td[keys.MASK] = torch.arange(t).expand(b, t) < torch.tensor(lengths)[:, None]
    return td


def free_energy_like(td: TensorDict) -> torch.Tensor:
    """Σ_m KL + accuracy (BCE vision, MSE touch/proprioception, CE voices), masked (paper Eq. S3; reference_code.rst §4.2)."""
    mask = td[keys.MASK].float()
    total = 0.0
    for m in keys.MODALITIES:
        kl = torch.cat([td[keys.kl(m)], td["next", keys.kl(m)][:, -1:]], 1).squeeze(-1)
        total = total + kl.mean()
        pred, target = td[keys.prediction(m)], td["next", m]
        if m == keys.VISION:
            err = F.binary_cross_entropy(pred.clamp(1e-6, 1 - 1e-6), target, reduction="none").mean((-3, -2, -1))
        elif m in (keys.TOUCH, keys.PROPRIOCEPTION):
            err = (pred - target).pow(2).mean(-1)
        else:
            err = F.cross_entropy(pred.flatten(0, -2), target.flatten(), reduction="none").view(target.shape).mean(-1)
        total = total + (err * mask).mean()
    return total


# ------------------------------------------------------------------------------------------------------------------
# encoders and decoders
# ------------------------------------------------------------------------------------------------------------------
def test_encoder_shapes_and_batch_dims():
    g = torch.Generator().manual_seed(0)
    cases = [
        (VisionEncoder(), torch.rand(2, 3, 4, 16, 16, generator=g), 128),
        (TouchEncoder(), torch.rand(2, 3, 16, generator=g), 20),
        (ProprioceptionEncoder(), torch.rand(2, 3, 4, generator=g), 4),
        (VoiceEncoder(), torch.randint(0, 18, (2, 3, 3), generator=g), 256),
        (ActionEncoder(), torch.rand(2, 3, 4, generator=g), 8),
    ]
    for enc, x, size in cases:
        enc.eval()
        out = enc(x)
        assert out.shape == (2, 3, size) and out.dtype == torch.float32
        # merging the batch dims must not change anything (BatchNorm sees one flat batch)
        flat = enc(x.flatten(0, 1))
        torch.testing.assert_close(out.flatten(0, 1), flat)
        # unbatched input works (batch [], as in an unbatched env)
        assert enc(x[0, 0]).shape == (size,)


def test_vision_encoder_scales_to_minus_one_one():
    enc = VisionEncoder().eval()
    x = torch.rand(5, 4, 16, 16)
    linear = enc.net[0]
    expected = enc.net[1](linear((2 * x - 1).flatten(1)))
    torch.testing.assert_close(enc(x), expected)


def test_decoder_shapes_and_ranges():
    x = torch.randn(7, 264) * 3
    for dec, shape in [
        (VisionDecoder(), (4, 16, 16)),
        (TouchDecoder(), (16,)),
        (ProprioceptionDecoder(), (4,)),
    ]:
        out = dec.eval()(x)
        assert out.shape == (7, *shape)
        assert out.min() >= 0 and out.max() <= 1
    logits = VoiceDecoder().eval()(x.view(7, 1, 264))
    assert logits.shape == (7, 1, 3, 18)
    assert logits.min() < 0 < logits.max()  # raw logits, not probabilities


@pytest.mark.parametrize(("fidelity", "silent_voice"), [("reference", 256), ("improved", 0)])
def test_heads_reading_the_silent_voice_start_as_the_reference(fidelity: str, silent_voice: int):
    """Without agent voice, "reference" draws the prior/posterior heads and the critics' first layer as if their
    input still held the 256-wide silent voice encoding (reference_code.rst §3.2, §3.5); "improved" on their own fan-in."""
    torch.manual_seed(0)
    v = CDDWorldModel(fidelity=fidelity).vrnn
    d = v.latent_sizes
    off = d[keys.VISION] + d[keys.TOUCH] + d[keys.PROPRIOCEPTION]
    block = v.prior.weight[off : off + d[keys.FEEDBACK]]
    assert block.std().item() == pytest.approx(math.sqrt(2 / (264 + silent_voice + 256)), rel=0.02)
    want = math.sqrt(2 / (264 + silent_voice + 128 + 128))
    assert v.posterior_condition.weight[: d[keys.VISION]].std().item() == pytest.approx(want, rel=0.03)
    first = make_critic(fidelity=fidelity).module.net[0]
    assert first.weight.std().item() == pytest.approx(math.sqrt(2 / (264 + silent_voice + 64)), rel=0.03)
    # with the agent voice the layers hold the voice input themselves: the same distribution in both modes
    assert make_critic(agent_voice=True, fidelity=fidelity).module.net[0].weight.std().item() == pytest.approx(
        math.sqrt(2 / (520 + 64)), rel=0.03
    )


def test_reference_initialisation():
    """Xavier-normal per original layer, zero biases; GRU/BatchNorm/PReLU defaults (reference_code.rst §3)."""
    torch.manual_seed(0)
    wm = CDDWorldModel(fidelity="improved")
    lin = wm.decoders[keys.VISION].linear
    assert torch.all(lin.bias == 0)
    assert lin.weight.std().item() == pytest.approx(math.sqrt(2 / (264 + 4096)), rel=0.02)
    emb = wm.encoders[keys.COMMAND].embedding.weight
    assert emb.std().item() == pytest.approx(math.sqrt(2 / (18 + 8)), rel=0.2)
    v = wm.vrnn
    d = v.latent_sizes
    # fused prior rows of the feedback voice: std of a 264 -> 256 layer
    off = d[keys.VISION] + d[keys.TOUCH] + d[keys.PROPRIOCEPTION]
    block = v.prior.weight[off : off + d[keys.FEEDBACK]]
    assert block.std().item() == pytest.approx(math.sqrt(2 / (264 + 256)), rel=0.02)
    # posterior of vision: std of a (264 + 128) -> 128 layer, for both of its parts
    want = math.sqrt(2 / (264 + 128 + 128))
    assert v.posterior_condition.weight[: d[keys.VISION]].std().item() == pytest.approx(want, rel=0.03)
    assert v.posterior_embedding[keys.VISION].weight.std().item() == pytest.approx(want, rel=0.03)
    # GRU core: Xavier per gate (the reference's GRU is made of Linear layers), zero biases
    assert v.core.weight_hh.std().item() == pytest.approx(math.sqrt(2 / 512), rel=0.02)
    assert torch.all(v.core.bias_ih == 0) and torch.all(v.core.bias_hh == 0)
    # BatchNorm and PReLU defaults
    bn = wm.encoders[keys.TOUCH].net[1]
    assert torch.all(bn.weight == 1) and torch.all(bn.bias == 0)
    assert wm.encoders[keys.TOUCH].net[2].weight.item() == pytest.approx(0.25)


# ------------------------------------------------------------------------------------------------------------------
# world model outputs
# ------------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def world_model() -> CDDWorldModel:
    torch.manual_seed(0)
    return CDDWorldModel()


def test_world_model_output_shapes_and_dtypes(world_model):
    td = world_model.train()(episode_batch(lengths=[5, 3, 1]))
    for key in world_model.out_keys:
        assert key in td, key
        value = td.get(key)
        assert value.dtype == torch.float32, key
        assert value.shape[:2] == (B, T), key
    for prefix in ((), ("next",)):
        assert td.get(prefix + (keys.HIDDEN,)).shape == (B, T, 256)
        for m in keys.MODALITIES:
            d = LATENT[m]
            for p in ("loc", "scale"):
                assert td.get(prefix + keys.posterior(m, p)).shape == (B, T, d)
                assert td.get(prefix + keys.prior(m, p)).shape == (B, T, d)
            assert td.get(prefix + keys.latent(m)).shape == (B, T, d)
            assert td.get(prefix + keys.kl(m)).shape == (B, T, 1)
    for m in keys.MODALITIES:
        assert td.get(keys.prediction(m)).shape == (B, T, *PRED[m])
    for m in (keys.VISION, keys.TOUCH, keys.PROPRIOCEPTION):
        pred = td.get(keys.prediction(m))
        assert pred.min() >= 0 and pred.max() <= 1
    # scales are clamped to [e^-20, e^2]
    for m in keys.MODALITIES:
        s = td.get(keys.posterior(m, "scale"))
        assert s.min() >= SCALE_MIN and s.max() <= SCALE_MAX
    # root frame t+1 == next frame t (the same h_{t+1})
    torch.testing.assert_close(td[keys.HIDDEN][:, 1:], td["next", keys.HIDDEN][:, :-1])


def test_kl_equals_torch_distributions(world_model):
    td = world_model.train()(episode_batch())
    for prefix in ((), ("next",)):
        for m in keys.MODALITIES:
            q = Normal(td.get(prefix + keys.posterior(m, "loc")), td.get(prefix + keys.posterior(m, "scale")))
            p = Normal(td.get(prefix + keys.prior(m, "loc")), td.get(prefix + keys.prior(m, "scale")))
            expected = kl_divergence(q, p).mean(-1, keepdim=True)
            torch.testing.assert_close(td.get(prefix + keys.kl(m)), expected, rtol=1e-5, atol=1e-6)
            assert (td.get(prefix + keys.kl(m)) >= 0).all()


def test_command_prior_is_standard_normal_and_posterior_ignores_h_and_action(world_model):
    world_model.eval()
    a = world_model(episode_batch(seed=1))
    b = episode_batch(seed=2)  # different images, touch, feedback and actions ...
    b[keys.COMMAND] = a[keys.COMMAND]  # ... but the same command
    b["next", keys.COMMAND] = a["next", keys.COMMAND]
    b = world_model(b)
    assert not torch.allclose(a[keys.HIDDEN], b[keys.HIDDEN])
    for p in ("loc", "scale"):
        torch.testing.assert_close(a[keys.posterior(keys.COMMAND, p)], b[keys.posterior(keys.COMMAND, p)])
    assert not torch.allclose(a[keys.posterior(keys.VISION, "loc")], b[keys.posterior(keys.VISION, "loc")])
    prior_loc, prior_scale = a[keys.prior(keys.COMMAND, "loc")], a[keys.prior(keys.COMMAND, "scale")]
    assert torch.all(prior_loc == 0) and torch.all(prior_scale == 1)
    q = Normal(a[keys.posterior(keys.COMMAND, "loc")], a[keys.posterior(keys.COMMAND, "scale")])
    expected = kl_divergence(q, Normal(0.0, 1.0)).mean(-1, keepdim=True)
    torch.testing.assert_close(a[keys.kl(keys.COMMAND)], expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("agent_voice", [False, True])
def test_free_energy_gradients_reach_every_parameter(agent_voice):
    torch.manual_seed(0)
    wm = CDDWorldModel(agent_voice=agent_voice).train()
    free_energy_like(wm(episode_batch(lengths=[5, 4, 2]))).backward()
    for name, param in wm.named_parameters():
        assert param.grad is not None, name
        assert torch.isfinite(param.grad).all(), name
        assert param.grad.abs().sum() > 0, name


def test_padded_steps_contribute_nothing():
    """Changing the inputs at padded steps changes no valid output (train mode: BatchNorm sees valid frames only)."""
    torch.manual_seed(0)
    wm = CDDWorldModel(fidelity="improved").train()
    lengths = [5, 3, 1]
    a = episode_batch(lengths=lengths, seed=3)
    b = a.clone()
    noise = episode_batch(seed=4)
    pad = ~b[keys.MASK]
    for key in list(keys.MODALITIES) + [keys.ACTION] + [("next", m) for m in keys.MODALITIES]:
        b.get(key)[pad] = noise.get(key)[pad]
    # the root observation after the last valid step is padding too; prev_action there as well
    b[keys.PREV_ACTION][pad] = noise[keys.PREV_ACTION][pad]
    torch.manual_seed(5)
    out_a = wm(a)
    torch.manual_seed(5)
    out_b = wm(b)
    valid = a[keys.MASK]
    frame_valid = torch.cat([valid[:, :1], valid], 1)
    for key in wm.out_keys:
        if key[0] == "next":
            sel = frame_valid[:, 1:]
        elif key[0] == "prediction":
            sel = valid
        else:
            sel = frame_valid[:, :-1]
        torch.testing.assert_close(out_a.get(key)[sel], out_b.get(key)[sel], msg=str(key))
    # the padded positions hold neutral values: zero KL, zero latent, unit scales
    for m in keys.MODALITIES:
        assert torch.all(out_a["next", keys.kl(m)][~valid] == 0)
        assert torch.all(out_a["next", keys.latent(m)][~valid] == 0)
        assert torch.all(out_a["next", keys.posterior(m, "scale")][~valid] == 1)
    # and the gradient of a masked loss does not depend on the padding either
    grads = []
    for td in (a, b):
        wm.zero_grad()
        torch.manual_seed(5)
        free_energy_like(wm(td.clone())).backward()
        grads.append(torch.cat([p.grad.flatten() for p in wm.parameters()]))
    torch.testing.assert_close(grads[0], grads[1])


@pytest.mark.parametrize("fidelity", ["improved", "reference"])
def test_batchnorm_statistics_and_padding(fidelity: str):
    """After one train step the running statistics are those of the valid frames alone ("improved") or of every
    frame, padding included ("reference": the reference's BatchNorms see its buffer's padded zeros)."""
    torch.manual_seed(0)
    wm = CDDWorldModel(fidelity=fidelity).train()
    td = episode_batch(lengths=[5, 2, 1])
    wm(td)
    bn = wm.encoders[keys.TOUCH].net[1]
    frames = torch.cat([td[keys.TOUCH][:, :1], td["next", keys.TOUCH]], 1)
    valid = torch.cat([td[keys.MASK][:, :1], td[keys.MASK]], 1)
    if fidelity == "reference":
        valid = torch.ones_like(valid)
    x = wm.encoders[keys.TOUCH].net[0](frames[valid])
    expected = 0.9 * torch.zeros(20) + 0.1 * x.mean(0)
    torch.testing.assert_close(bn.running_mean, expected.detach(), rtol=1e-4, atol=1e-6)


def test_seeded_determinism():
    outs = []
    for seed in (7, 7, 8):
        torch.manual_seed(seed)
        wm = CDDWorldModel().train()
        outs.append(wm(episode_batch()))
    for key in (keys.HIDDEN, keys.latent(keys.VISION), keys.prediction(keys.VISION), ("next", keys.kl(keys.TOUCH))):
        torch.testing.assert_close(outs[0].get(key), outs[1].get(key), rtol=0, atol=0)
        assert not torch.allclose(outs[0].get(key), outs[2].get(key))


def test_given_noise_is_used(world_model):
    world_model.eval()
    zeros = {m: torch.zeros(B, T + 1, LATENT[m]) for m in keys.MODALITIES}
    td = world_model(episode_batch(), noise=zeros)
    for m in keys.MODALITIES:
        torch.testing.assert_close(td[keys.latent(m)], td[keys.posterior(m, "loc")])


# ------------------------------------------------------------------------------------------------------------------
# VRNN: the rollout equals T calls of the cell
# ------------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("agent_voice", [False, True])
def test_rollout_equals_repeated_cell(agent_voice):
    torch.manual_seed(0)
    vrnn = VRNN(agent_voice=agent_voice).eval()
    n, t = 4, 7
    g = torch.Generator().manual_seed(1)
    emb = {m: torch.randn(n, t, EMBED[m], generator=g) for m in keys.MODALITIES}
    prev_action = torch.rand(n, t, 4, generator=g) * 2 - 1
    noise = {m: torch.randn(n, t, LATENT[m], generator=g) for m in keys.MODALITIES}
    is_init = torch.zeros(n, t, dtype=torch.bool)
    is_init[:, 0] = True
    is_init[1, 4] = True  # a second episode starting mid-row: state and previous action restart from zero
    out = vrnn.rollout(prev_action, emb, is_init=is_init, noise=noise)
    belief = torch.full((n, 256), 3.0)  # garbage: must be zeroed by is_init at t = 0
    for step in range(t):
        cell = vrnn.step(
            belief,
            prev_action[:, step],
            {m: e[:, step] for m, e in emb.items()},
            is_init=is_init[:, step],
            noise={m: e[:, step] for m, e in noise.items()},
            with_prior=True,
        )
        for key, value in cell.items():
            torch.testing.assert_close(out[key][:, step], value, rtol=1e-5, atol=1e-5, msg=str(key))
        belief = cell[keys.HIDDEN]
    # the reset really happened: row 1 at step 4 starts from zero, like a fresh row would
    assert torch.all(out[keys.BELIEF][1, 4] == 0)
    assert not torch.all(out[keys.BELIEF][0, 4] == 0)
    zero_action = vrnn.action_encoder(torch.zeros(4))
    torch.testing.assert_close(out["action_embedding"][1, 4], zero_action)
    assert not torch.allclose(out["action_embedding"][0, 4], zero_action)


def test_core_input_order_and_sizes():
    vrnn = VRNN()
    assert CORE_ORDER == (keys.VISION, keys.TOUCH, keys.PROPRIOCEPTION, keys.FEEDBACK, keys.COMMAND)
    assert vrnn.core.input_size == 424 and vrnn.core.hidden_size == 256
    assert vrnn.condition_size == 264 and VRNN(agent_voice=True).condition_size == 520
    assert set(STATE_MODALITIES) == set(keys.MODALITIES) - {keys.COMMAND}


# ------------------------------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("mutate", "error", "match"),
    [
        (lambda td: td.set(keys.VISION, td[keys.VISION].permute(0, 1, 3, 4, 2).contiguous()), ValueError, "vision"),
        (lambda td: td.set(keys.COMMAND, td[keys.COMMAND].float()), TypeError, "command"),
        (
            lambda td: td.set(keys.FEEDBACK, td[keys.FEEDBACK] + 18),
            ValueError,
            r"feedback: token ids must lie in \[0, 17\]",
        ),
        (lambda td: td.set(("next", keys.TOUCH), td["next", keys.TOUCH][..., :8].contiguous()), ValueError, "touch"),
        (lambda td: td.set(keys.ACTION, td[keys.ACTION].double()[..., :3]), ValueError, "action"),
        (lambda td: td.get(keys.PROPRIOCEPTION).__setitem__((0, 0, 0), float("nan")), ValueError, "NaN"),
        (lambda td: td.del_(keys.PREV_ACTION), KeyError, "prev_action"),
        (lambda td: td.get(keys.IS_INIT).__setitem__((0, 2, 0), True), ValueError, "one episode per row"),
    ],
)
def test_world_model_rejects_bad_input(world_model, mutate, error, match):
    td = episode_batch()
    mutate(td)
    with pytest.raises(error, match=match):
        world_model.train()(td)


def test_inside_an_update_the_value_checks_are_left_to_the_stepper(world_model):
    from torchrl_cdd.tensor_ops import value_checks_on, without_value_checks

    td = episode_batch()
    td.get(keys.PROPRIOCEPTION)[0, 0, 0] = float("nan")
    with without_value_checks():
        assert not value_checks_on()
        out = world_model.train()(td.clone())  # the NaN is not looked for here
    assert value_checks_on()  # restored on leaving
    assert not bool(torch.isfinite(out.get(("next", "kl", keys.PROPRIOCEPTION))).all())  # it went through
    with pytest.raises(ValueError, match="NaN"):  # and outside, the same batch is refused
        world_model.train()(td.clone())


def test_world_model_rejects_flat_batch(world_model):
    with pytest.raises(ValueError, match=r"\[B, T\] batch"):
        world_model(episode_batch().reshape(-1))


# ------------------------------------------------------------------------------------------------------------------
# actor and critic
# ------------------------------------------------------------------------------------------------------------------
def test_actor_log_prob_is_summed_and_deterministic_mode_is_tanh_loc():
    torch.manual_seed(0)
    actor = make_actor()
    td = TensorDict({keys.HIDDEN: torch.randn(6, 256)}, [6])
    with set_exploration_type(ExplorationType.RANDOM):
        out = actor(td.clone())
    assert out["action"].shape == (6, 4) and out["action"].abs().max() <= 1
    assert "action_log_prob" in out  # the default log-prob key of tensordict 0.14
    assert out["action_log_prob"].shape == (6,)
    loc, scale, a = out["loc"], out["scale"], out["action"]
    u = torch.atanh(a.clamp(-1 + 1e-6, 1 - 1e-6))
    per_dim = Normal(loc, scale).log_prob(u) - torch.log1p(-a.pow(2))
    torch.testing.assert_close(out["action_log_prob"], per_dim.sum(-1), rtol=1e-3, atol=1e-3)
    assert scale.min() >= SCALE_MIN and scale.max() <= SCALE_MAX
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        det = actor(td.clone())
    torch.testing.assert_close(det["action"], torch.tanh(det["loc"]))


def test_critic_shapes_and_own_action_encoder():
    for agent_voice in (False, True):
        critic = make_critic(agent_voice=agent_voice)
        td = TensorDict({keys.HIDDEN: torch.randn(2, 5, 256), keys.ACTION: torch.rand(2, 5, 4)}, [2, 5])
        out = critic(td)
        assert out["state_action_value"].shape == (2, 5, 1)
        assert isinstance(critic.module.action_encoder, ActionEncoder)
    with pytest.raises(ValueError, match="action"):
        critic(TensorDict({keys.HIDDEN: torch.randn(2, 256), keys.ACTION: torch.rand(2, 3)}, [2]))


# ------------------------------------------------------------------------------------------------------------------
# parameter counts (reference_code.rst §3.6)
# ------------------------------------------------------------------------------------------------------------------
def test_parameter_counts_reproduce_reference_layer_shapes_with_agent_voice():
    wm = CDDWorldModel(agent_voice=True)
    counts = agent_parameter_counts(wm, make_actor(), [make_critic(agent_voice=True)] * 2)
    # encoders (reference_code.rst §3.6: Vision_IN 131,201; Touch_IN 381; Prop_IN 29; Voice_IN 42,323; Wheels_Joints_IN 41)
    assert counts["world_model.encoders.vision"] == 131_201
    assert counts["world_model.encoders.touch"] == 381
    assert counts["world_model.encoders.proprioception"] == 29
    assert counts["world_model.encoders.command"] == counts["world_model.encoders.feedback"] == 42_323
    assert counts["world_model.vrnn.agent_voice_encoder"] == 42_323
    assert counts["world_model.vrnn.action_encoder"] == 41
    # latent layer 1,546,944 (MTRNN 523,776) = the VRNN minus its two encoders
    assert counts["world_model.vrnn.core"] == 523_776
    assert counts["world_model.vrnn"] - 41 - 42_323 == 1_546_944
    # decoders 1,257,231 minus the two unused softmax "std" heads of Voice_OUT (64 * 18 + 18 each)
    assert counts["world_model.decoders.vision"] == 1_094_801
    assert counts["world_model.decoders"] == 1_257_231 - 2 * 1_170
    assert counts["world_model"] == 3_062_796 - 2 * 1_170
    # each critic 79,935; the actor lacks the reference's zeroed voice head and its action encoder
    assert counts["critic_0"] == counts["critic_1"] == 79_935
    assert counts["actor"] == 99_736 - (78_565 + 41)
    reference_total = 3_062_796 + 99_736 + 2 * 79_935
    assert abs(counts["total"] - reference_total) / reference_total < 0.10


def test_parameter_counts_default_drop_the_agent_voice():
    wm, wm_voice = CDDWorldModel(), CDDWorldModel(agent_voice=True)
    n, n_voice = count_parameters(wm)["total"], count_parameters(wm_voice)["total"]
    d = sum(LATENT[m] for m in STATE_MODALITIES)
    # one voice encoder fewer and 256 fewer inputs to the prior and the posterior-condition matrices (2·D rows each)
    assert n_voice - n == 42_323 + 2 * (256 * 2 * d)
    critic = count_parameters(make_critic())["total"]
    assert critic == 79_935 - 42_323 - 256 * 64
    by_child = count_parameters(wm)
    assert by_child["total"] == by_child["encoders"] + by_child["vrnn"] + by_child["decoders"]


# ------------------------------------------------------------------------------------------------------------------
# devices and dtypes
# ------------------------------------------------------------------------------------------------------------------
def test_world_model_moves_with_to():
    torch.manual_seed(0)
    wm = CDDWorldModel().to(torch.float64).eval()
    td = episode_batch()
    for key in list(keys.SENSORY_MODALITIES) + [keys.ACTION, keys.PREV_ACTION]:
        td.set(key, td.get(key).double())
        if key in keys.SENSORY_MODALITIES:
            td.set(("next", key), td.get(("next", key)).double())
    out = wm(td)
    assert out[keys.HIDDEN].dtype == torch.float64
    assert out[keys.prediction(keys.VISION)].dtype == torch.float64


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_world_model_on_cuda():
    wm = CDDWorldModel().cuda().train()
    td = wm(episode_batch(lengths=[5, 3, 1]).cuda())
    assert td[keys.HIDDEN].is_cuda
    free_energy_like(td).backward()


def test_sparse_dropout_matches_dropout_statistics():
    """SparseDropout drops i.i.d. with probability p and rescales survivors, like nn.Dropout (reference_code.rst §3)."""
    from torchrl_cdd.modules._utils import SparseDropout

    torch.manual_seed(0)
    p = 0.001
    drop = SparseDropout(p).train()
    x = torch.ones(200, 10_000, requires_grad=True)
    y = drop(x)
    dropped = y == 0
    n = x.numel()
    # the count is Binomial(n, p): within 5 standard deviations
    assert abs(dropped.sum().item() - n * p) < 5 * math.sqrt(n * p * (1 - p))
    # spread evenly (no clustering at the start): each half holds about half of the drops
    first = dropped[:100].sum().item() / max(dropped.sum().item(), 1)
    assert 0.45 < first < 0.55
    torch.testing.assert_close(y[~dropped], torch.full_like(y[~dropped], 1 / (1 - p)))
    y.sum().backward()
    assert torch.equal(x.grad == 0, dropped)
    # channels-last input keeps its layout and the gradient mask matches the output mask
    z = torch.randn(64, 64, 8, 8).contiguous(memory_format=torch.channels_last).requires_grad_()
    out = drop(z)
    out.backward(torch.ones_like(out))
    assert torch.equal(out == 0, z.grad == 0)
    assert drop.eval()(x) is x


def test_one_sizes_dataclass_builds_the_world_model_its_vrnn_and_the_baselines_encoders() -> None:
    """WorldModelSizes is the one place of the sizes: a smaller model is built from it end to end, the VRNN and the
    SAC-GRU encoders read the same sizes, and a bad size is refused naming it."""
    from torchrl_cdd.baselines.sac_gru import RecurrentEncoder
    from torchrl_cdd.modules import WorldModelSizes

    sizes = WorldModelSizes(hidden_size=32, vision_latent=8, feedback_latent=12, vision_embedding=24)
    wm = CDDWorldModel(sizes).train()
    assert wm.vrnn.sizes is sizes and wm.vrnn.core.hidden_size == 32
    assert wm.vrnn.latent_sizes[keys.VISION] == 8 and wm.encoders[keys.VISION].out_features == 24
    from _episodes import padded_episodes

    td = padded_episodes(lengths=(4, 2))
    out = wm(td)
    assert out.get(keys.HIDDEN).shape == (*td.shape, 32)
    assert out.get(("next", keys.latent(keys.FEEDBACK))).shape == (*td.shape, 12)
    encoder = RecurrentEncoder(sizes.replace(hidden_size=40))
    assert encoder.input_size == 24 + 20 + 4 + 2 * 256 + 8 and encoder.gru.gru.hidden_size == 40
    with pytest.raises(ValueError, match="WorldModelSizes: touch_latent must be a positive int, got 0"):
        WorldModelSizes(touch_latent=0)
