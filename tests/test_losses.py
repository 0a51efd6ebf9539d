"""FreeEnergyLoss and CuriositySACLoss: values by hand, equivalence with TorchRL's SACLoss, padding, gradients, keys."""

from __future__ import annotations

import copy
import math

import pytest
import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictModuleBase
from torchrl.data import Bounded
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss
from torchrl.objectives.utils import SoftUpdate, ValueEstimators

import torchrl_cdd.losses.sac as sac_module
from torchrl_cdd import keys
from torchrl_cdd.losses import BETA, UPSILON, CuriositySACLoss, FreeEnergyLoss, KLCuriosity

HIDDEN = 8
ACTION = 4
OBS_SHAPES = {
    keys.VISION: (4, 16, 16),
    keys.TOUCH: (16,),
    keys.PROPRIOCEPTION: (4,),
    keys.COMMAND: (3,),
    keys.FEEDBACK: (3,),
}


# ------------------------------------------------------------------------------------------------- builders
class FixedNoiseTanhNormal(TanhNormal):
    """TanhNormal whose reparameterisation noise is a fixed function of (loc, scale), not of the RNG stream.

    Appending padded steps changes the shape of every random draw, so with the real TanhNormal the valid steps would
    see other noise. With this distribution the noise of a step depends only on that step, which isolates what the
    padding tests check: the losses' masking.
    """

    def rsample_and_log_prob(self, sample_shape=()):
        normal = self.base_dist.base_dist  # Independent(Normal)
        loc, scale = normal.loc, normal.scale
        eps = torch.sin(loc.detach() * 12.9898 + scale.detach() * 78.233) * 1.5
        preimage = loc + scale * eps
        transform = self.transforms[0]
        sample = transform(preimage)
        log_prob = self.base_dist.log_prob(preimage) - transform.log_abs_det_jacobian(preimage, sample).sum(-1)
        return sample, log_prob


def make_actor(distribution_class=TanhNormal, hidden_key: str = keys.HIDDEN) -> ProbabilisticActor:
    net = torch.nn.Sequential(MLP(in_features=HIDDEN, out_features=2 * ACTION, num_cells=[16]), NormalParamExtractor())
    return ProbabilisticActor(
        TensorDictModule(net, in_keys=[hidden_key], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        distribution_class=distribution_class,
        spec=Bounded(-1.0, 1.0, shape=(ACTION,)),
        return_log_prob=True,
    )


def make_critic(hidden_key: str = keys.HIDDEN) -> ValueOperator:
    return ValueOperator(
        MLP(in_features=HIDDEN + ACTION, out_features=1, num_cells=[16]), in_keys=[hidden_key, "action"]
    )


def sac_batch(B: int = 4, T: int = 6, lengths: list[int] | None = None, seed: int = 1) -> TensorDict:
    """A [B, T] episode batch on latents, padded after each episode's length, with per-modality next KL."""
    g = torch.Generator().manual_seed(seed)
    lengths = lengths or [T, T - 2, 3, 1][:B] + [T] * max(0, B - 4)
    mask = torch.arange(T).expand(B, T) < torch.tensor(lengths).unsqueeze(-1)
    last = torch.arange(T).expand(B, T) == (torch.tensor(lengths).unsqueeze(-1) - 1)
    terminated = last.clone()
    terminated[0] = False  # episode 0 runs to the time limit: truncated, not terminated
    truncated = last & ~terminated
    return TensorDict(
        {
            keys.HIDDEN: torch.randn(B, T, HIDDEN, generator=g),
            "action": torch.rand(B, T, ACTION, generator=g) * 2 - 1,
            "collector": {"mask": mask},
            "next": {
                keys.HIDDEN: torch.randn(B, T, HIDDEN, generator=g),
                keys.REWARD: torch.randn(B, T, 1, generator=g),
                keys.DONE: last.unsqueeze(-1),
                keys.TERMINATED: terminated.unsqueeze(-1),
                keys.TRUNCATED: truncated.unsqueeze(-1),
                "kl": {m: torch.rand(B, T, 1, generator=g) * 2 for m in keys.MODALITIES},
            },
        },
        [B, T],
    )


def pad_time(td: TensorDict, extra: int, seed: int = 7) -> TensorDict:
    """Append ``extra`` padded steps (mask False) filled with random garbage."""
    g = torch.Generator().manual_seed(seed)

    def garbage(x: torch.Tensor) -> torch.Tensor:
        shape = (x.shape[0], extra, *x.shape[2:])
        if x.dtype == torch.bool:
            return torch.rand(shape, generator=g) > 0.5
        if not x.is_floating_point():
            return torch.randint(0, 18, shape, generator=g, dtype=x.dtype)
        return torch.rand(shape, generator=g).to(x.dtype)

    padded = td.apply(lambda x: torch.cat([x, garbage(x)], dim=1), batch_size=[td.shape[0], td.shape[1] + extra])
    mask = padded.get(keys.MASK).clone()
    mask[:, td.shape[1] :] = False
    padded.set(keys.MASK, mask)
    return padded


def grads(module: torch.nn.Module) -> dict[str, torch.Tensor | None]:
    return {n: (None if p.grad is None else p.grad.clone()) for n, p in module.named_parameters()}


# ------------------------------------------------------------------------------------------ SAC: equivalence
def _twin_losses(seed: int = 0, **curiosity_kwargs):
    torch.manual_seed(seed)
    actor, critic = make_actor(), make_critic()
    # SACLoss draws the second critic's initial parameters from the RNG: reseed before each construction.
    torch.manual_seed(seed + 1)
    ours = CuriositySACLoss(copy.deepcopy(actor), copy.deepcopy(critic), **curiosity_kwargs)
    torch.manual_seed(seed + 1)
    stock = SACLoss(copy.deepcopy(actor), copy.deepcopy(critic), loss_function="l2", target_entropy=-6.0)
    for key, value in stock.qvalue_network_params.items(True, True):
        torch.testing.assert_close(ours.qvalue_network_params.get(key), value)
    ours.make_value_estimator(gamma=0.9)
    stock.make_value_estimator(gamma=0.9)
    return ours, stock


@pytest.mark.parametrize("qvalue_loss_coef", [1.0, 0.5])
def test_eta_zero_equals_torchrl_sacloss_values_and_gradients(qvalue_loss_coef: float) -> None:
    ours, stock = _twin_losses(curiosity=KLCuriosity("none"), action_prior_coef=0.0, qvalue_loss_coef=qvalue_loss_coef)
    data = sac_batch()
    torch.manual_seed(123)
    out_ours = ours(data.clone())
    torch.manual_seed(123)
    out_stock = stock(data.clone())
    # (The logged "entropy" differs on purpose: ours averages over valid steps, SACLoss over padding too.)
    for key in ("loss_actor", "loss_alpha", "alpha"):
        torch.testing.assert_close(out_ours[key], out_stock[key], rtol=0, atol=0)
    torch.testing.assert_close(out_ours["loss_qvalue"], qvalue_loss_coef * out_stock["loss_qvalue"], rtol=1e-6, atol=0)

    for out in (out_ours, out_stock):
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
    torch.testing.assert_close(ours.log_alpha.grad, stock.log_alpha.grad, rtol=0, atol=0)
    for name, p in stock.actor_network_params.items(True, True):
        torch.testing.assert_close(ours.actor_network_params.get(name).grad, p.grad, rtol=1e-6, atol=1e-8)
    for name, p in stock.qvalue_network_params.items(True, True):
        torch.testing.assert_close(
            ours.qvalue_network_params.get(name).grad, qvalue_loss_coef * p.grad, rtol=1e-5, atol=1e-8
        )


@pytest.mark.parametrize("lmbda", [0.5, 1.0])
def test_td_lambda_targets_equal_torchrl_sacloss_with_the_same_estimator(lmbda: float) -> None:
    """make_value_estimator(TDLambda) reaches the critics' target (it is not only γ), as in stock SACLoss."""
    ours, stock = _twin_losses(curiosity=KLCuriosity("none"), action_prior_coef=0.0, qvalue_loss_coef=1.0)
    for loss in (ours, stock):
        loss.make_value_estimator(ValueEstimators.TDLambda, gamma=0.9, lmbda=lmbda)
    data = sac_batch()

    def target_of(loss: CuriositySACLoss) -> torch.Tensor:
        td = data.clone()
        loss.intrinsic_reward(td)  # η = 0: zero curiosity
        torch.manual_seed(5)
        return loss.q_target(td)

    target = target_of(ours)
    torch.manual_seed(5)
    expected = stock._compute_target_v2(data.clone())
    torch.testing.assert_close(target, expected, rtol=1e-6, atol=1e-6)
    td0 = target_of(_twin_losses(curiosity=KLCuriosity("none"), action_prior_coef=0.0)[0])
    # λ > 0 carries the later rewards back, so the targets differ from TD(0)'s before the episodes' ends, and at
    # each episode's last valid step they are TD(0)'s (nothing later to carry)
    assert not torch.allclose(target[0, :-1], td0[0, :-1])
    last = data.get(keys.MASK).sum(-1) - 1
    rows = torch.arange(data.shape[0])
    torch.testing.assert_close(target[rows, last], td0[rows, last], rtol=1e-6, atol=1e-6)


def test_alpha_loss_keeps_sacloss_signature_and_an_unsupported_estimator_is_refused() -> None:
    """``alpha_loss(log_prob)`` as in TorchRL (per step; the loss's reduction is ``masked_mean``), and a value
    estimator SAC cannot use (GAE needs a state-value network) is refused, naming the supported ones."""
    import inspect

    from torchrl.objectives import SACLoss

    ours, stock = _twin_losses(curiosity=KLCuriosity("none"), action_prior_coef=0.0, qvalue_loss_coef=1.0)
    assert list(inspect.signature(ours.alpha_loss).parameters) == list(inspect.signature(stock.alpha_loss).parameters)
    data = sac_batch()
    log_prob, valid = torch.randn(data.shape), data.get(keys.MASK)
    torch.testing.assert_close(ours.alpha_loss(log_prob), SACLoss.alpha_loss(stock, log_prob))
    torch.testing.assert_close(
        ours.masked_mean(ours.alpha_loss(log_prob), data), stock.alpha_loss(log_prob)[valid].mean()
    )
    with pytest.raises(NotImplementedError, match="GAE"):
        ours.make_value_estimator(ValueEstimators.GAE, gamma=0.9, lmbda=0.95)


def test_defaults_are_the_reference_values() -> None:
    loss = CuriositySACLoss(make_actor(), make_critic())
    assert loss.loss_function == "l2"
    assert float(loss.qvalue_loss_coef) == pytest.approx(0.5)
    assert float(loss.action_prior_coef) == pytest.approx(0.05)
    assert float(loss.target_entropy) == -6.0
    assert loss.log_alpha.item() == 0.0 and loss.log_alpha.requires_grad  # alpha = 1, learned
    assert loss.num_qvalue_nets == 2
    # The lazily-built value estimator uses the reference's gamma = 0.9; an explicit gamma overrides it.
    assert loss.value_estimator.gamma.item() == pytest.approx(0.9)
    loss.make_value_estimator(gamma=0.5)
    assert loss.value_estimator.gamma.item() == pytest.approx(0.5)
    assert loss.tensor_keys.reward == "total_reward"


def test_curiosity_enters_the_target_as_extra_reward() -> None:
    """CuriositySACLoss with eta > 0 equals stock SACLoss fed reward + intrinsic reward by hand."""
    curiosity = KLCuriosity("all")
    ours, stock = _twin_losses(curiosity=curiosity, action_prior_coef=0.0, qvalue_loss_coef=1.0)
    data = sac_batch()
    by_hand = data.clone()
    eta = curiosity.eta
    bonus = sum(eta[m] * data["next", "kl", m].clamp(0, 1) for m in keys.MODALITIES)
    bonus = torch.where(data[keys.MASK].unsqueeze(-1), bonus, torch.zeros_like(bonus))
    by_hand["next", "reward"] = data["next", "reward"] + bonus
    torch.manual_seed(5)
    out_ours = ours(data.clone())
    torch.manual_seed(5)
    out_stock = stock(by_hand)
    torch.testing.assert_close(out_ours["loss_qvalue"], out_stock["loss_qvalue"])
    torch.testing.assert_close(out_ours["loss_actor"], out_stock["loss_actor"])
    assert bonus.abs().sum() > 0
    torch.testing.assert_close(out_ours["intrinsic_reward"], bonus[data[keys.MASK]].mean())


def test_target_by_hand() -> None:
    """y = r + c + gamma (1 - terminated) (min_i Qbar_i(h', a') - alpha log pi(a'|h')), with TorchRL's TD(0)."""
    torch.manual_seed(0)
    loss = CuriositySACLoss(make_actor(), make_critic(), action_prior_coef=0.0, qvalue_loss_coef=1.0)
    data = sac_batch()
    data["next", "intrinsic_reward"] = torch.rand(*data.shape, 1)
    with torch.no_grad():
        loss.log_alpha.fill_(math.log(0.3))
    recorded = {}
    real = loss._compute_target_v2

    def spy(td):
        recorded["y"] = real(td)
        return recorded["y"]

    loss._compute_target_v2 = spy
    torch.manual_seed(9)
    loss(data.clone())
    # Recompute by hand with the same draw of a'.
    torch.manual_seed(9)
    with torch.no_grad(), loss.actor_network_params.to_module(loss.actor_network):
        dist = loss.actor_network.get_dist(data["next"].clone())
        a_next, logp_next = dist.rsample_and_log_prob()
    q_next = []
    for i in range(2):
        params = loss.target_qvalue_network_params[i]
        with params.to_module(loss.qvalue_network):
            td = TensorDict({keys.HIDDEN: data["next", keys.HIDDEN], "action": a_next}, data.shape)
            q_next.append(loss.qvalue_network(td)["state_action_value"])
    v_next = torch.minimum(*q_next).squeeze(-1) - 0.3 * logp_next
    r = (data["next", "reward"] + data["next", "intrinsic_reward"]).squeeze(-1)
    y = r + 0.9 * (~data["next", "terminated"].squeeze(-1)).float() * v_next
    torch.testing.assert_close(recorded["y"], y, rtol=1e-5, atol=1e-5)


def test_reference_bootstrap_via_set_keys() -> None:
    """set_keys(terminated="done") stops bootstrapping at the time limit too, as the reference's (1 - done)."""
    torch.manual_seed(0)
    loss = CuriositySACLoss(make_actor(), make_critic())
    data = sac_batch()
    data["next", "intrinsic_reward"] = torch.zeros_like(data["next", "reward"])
    loss.set_keys(terminated="done")
    assert loss.value_estimator.tensor_keys.terminated == "done"
    y = loss.q_target(data.clone())
    r = data["next", "reward"].squeeze(-1)
    done = data["next", "done"].squeeze(-1)
    torch.testing.assert_close(y[done], r[done])  # no bootstrap at any episode end, truncated one included
    assert data["next", "truncated"].any()


def test_q_target_is_eq4_with_torchrls_numerics() -> None:
    """q_target assembles Eq. 4 itself: equal, bit for bit, to TorchRL's SAC v2 target on reward + curiosity."""
    from torchrl.objectives import SACLoss

    torch.manual_seed(0)
    loss = CuriositySACLoss(make_actor(), make_critic())
    data = sac_batch()
    data["next", "intrinsic_reward"] = torch.rand_like(data["next", "reward"])
    ours_in = data.clone()
    torch.manual_seed(7)
    ours = loss.q_target(ours_in)
    torchrl_in = data.clone()
    torchrl_in["next", "total_reward"] = data["next", "reward"] + data["next", "intrinsic_reward"]
    torch.manual_seed(7)
    stock = SACLoss._compute_target_v2(loss, torchrl_in)
    assert torch.equal(ours, stock)
    # the sum is written once, where a reader finds it
    assert torch.equal(ours_in["next", "total_reward"], torchrl_in["next", "total_reward"])
    # and without a curiosity entry the target names what is missing
    with pytest.raises(KeyError, match="intrinsic_reward"):
        loss.q_target(sac_batch())


def test_action_prior_term() -> None:
    """loss_actor(c) - loss_actor(0) = -c * masked mean of log N(a; 0, I) for the same sampled action a."""
    torch.manual_seed(0)
    with_prior = CuriositySACLoss(make_actor(), make_critic(), action_prior_coef=0.05)
    torch.manual_seed(0)
    without = CuriositySACLoss(make_actor(), make_critic(), action_prior_coef=0.0)
    data = sac_batch()
    data["next", "intrinsic_reward"] = torch.zeros(*data.shape, 1)
    actions = []
    real = sac_module.compute_rsample_log_prob

    def spy(dist):
        a, lp = real(dist)
        actions.append(a.detach())
        return a, lp

    sac_module.compute_rsample_log_prob = spy
    try:
        torch.manual_seed(3)
        a_with = with_prior.actor_loss(data.clone())[0]
        torch.manual_seed(3)
        a_without = without.actor_loss(data.clone())[0]
    finally:
        sac_module.compute_rsample_log_prob = real
    torch.testing.assert_close(actions[0], actions[1])
    a = actions[0]
    log_n = (-0.5 * a.pow(2) - 0.5 * math.log(2 * math.pi)).sum(-1)
    expected = -0.05 * log_n[data[keys.MASK]].mean()
    torch.testing.assert_close(a_with - a_without, expected, rtol=1e-5, atol=1e-6)


def test_sac_padding_changes_no_loss() -> None:
    torch.manual_seed(0)
    loss = CuriositySACLoss(make_actor(FixedNoiseTanhNormal), make_critic(), curiosity=KLCuriosity("all"))
    data = sac_batch()
    out = loss(data.clone())
    out_padded = loss(pad_time(data, extra=5))
    for key in ("loss_actor", "loss_qvalue", "loss_alpha", "intrinsic_reward", "entropy"):
        torch.testing.assert_close(out[key], out_padded[key], rtol=1e-6, atol=1e-7)


def test_sac_reference_padding_dilution() -> None:
    torch.manual_seed(0)
    plain = CuriositySACLoss(make_actor(FixedNoiseTanhNormal), make_critic(), curiosity=KLCuriosity("all"))
    torch.manual_seed(0)
    diluted = CuriositySACLoss(
        make_actor(FixedNoiseTanhNormal), make_critic(), curiosity=KLCuriosity("all"), reference_padding_dilution=True
    )
    data = sac_batch()
    fraction = data[keys.MASK].float().mean()
    out, out_d = plain(data.clone()), diluted(data.clone())
    torch.testing.assert_close(out_d["loss_qvalue"], out["loss_qvalue"] * fraction)
    torch.testing.assert_close(out_d["loss_actor"], out["loss_actor"])  # actor and alpha: masked means anyway


@pytest.mark.parametrize("reduction", ["mean", "sum", "none"])
def test_sac_reduction_modes(reduction: str) -> None:
    torch.manual_seed(0)
    kwargs = {"scalar_output_mode": "exclude"} if reduction == "none" else {}
    loss = CuriositySACLoss(
        make_actor(FixedNoiseTanhNormal), make_critic(), curiosity=KLCuriosity("all"), reduction=reduction, **kwargs
    )
    mean_loss = CuriositySACLoss(make_actor(FixedNoiseTanhNormal), make_critic(), curiosity=KLCuriosity("all"))
    mean_loss.load_state_dict(loss.state_dict())
    data = sac_batch()
    out, out_mean = loss(data.clone()), mean_loss(data.clone())
    mask = data[keys.MASK]
    for key in ("loss_actor", "loss_qvalue", "loss_alpha"):
        if reduction == "none":
            assert out[key].shape == data.shape
            assert (out[key][~mask] == 0).all()
            torch.testing.assert_close(out[key].sum() / mask.sum(), out_mean[key])
        elif reduction == "sum":
            torch.testing.assert_close(out[key], out_mean[key] * mask.sum())


def test_soft_update_tau() -> None:
    torch.manual_seed(0)
    loss = CuriositySACLoss(make_actor(), make_critic(), curiosity=KLCuriosity("all"))
    updater = SoftUpdate(loss, tau=0.1)
    optim = torch.optim.Adam(loss.parameters(), lr=1e-2)
    before_target = loss.target_qvalue_network_params.clone()
    out = loss(sac_batch())
    (out["loss_qvalue"] + out["loss_actor"] + out["loss_alpha"]).backward()
    optim.step()
    updater.step()
    for key, target in loss.target_qvalue_network_params.items(True, True):
        expected = 0.9 * before_target.get(key) + 0.1 * loss.qvalue_network_params.get(key).data
        torch.testing.assert_close(target, expected)


def test_sac_set_keys_renames() -> None:
    torch.manual_seed(0)
    loss = CuriositySACLoss(make_actor(hidden_key="h"), make_critic(hidden_key="h"))
    loss.set_keys(extrinsic_reward="env_reward", intrinsic_reward="bonus", reward="sum_reward", action="action")
    assert loss.value_estimator.tensor_keys.reward == "sum_reward"
    data = sac_batch().rename_key_(keys.HIDDEN, "h")
    data.rename_key_(("next", keys.HIDDEN), ("next", "h"))
    data.rename_key_(("next", "reward"), ("next", "env_reward"))
    data["next", "bonus"] = torch.ones(*data.shape, 1)
    loss(data)
    torch.testing.assert_close(data["next", "sum_reward"], data["next", "env_reward"] + 1)
    with pytest.raises(ValueError, match="must differ"):
        loss.set_keys(reward="env_reward", extrinsic_reward="env_reward")
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        loss.set_keys(rewards="x")


def test_sac_missing_keys_are_named() -> None:
    torch.manual_seed(0)
    loss = CuriositySACLoss(make_actor(), make_critic())
    data = sac_batch()
    with pytest.raises(KeyError, match="intrinsic_reward"):
        loss(data.clone())
    with pytest.raises(KeyError, match="'kl', 'vision'"):
        CuriositySACLoss(make_actor(), make_critic(), curiosity=KLCuriosity("all"))(data.exclude(("next", "kl")))
    with pytest.raises(ValueError, match="curiosity module writes"):
        CuriositySACLoss(make_actor(), make_critic(), curiosity=KLCuriosity("all", intrinsic_reward_key="bonus"))


# --------------------------------------------------------------------------------------- FreeEnergyLoss
class ToyWorldModel(TensorDictModuleBase):
    """A small causal world model writing the FreeEnergyLoss contract (docs/keys.rst) with real parameters.

    Frames: frame 0 = root obs at t=0, frame t+1 = ("next", m) at t. h_k = tanh(W · running mean of the frame
    features up to k): causal, so appended padded frames change no valid frame.
    """

    def __init__(self, hidden_key: str = keys.HIDDEN, kl_prefix: str = "kl", prediction_prefix: str = "prediction"):
        super().__init__()
        self.hidden_key, self.kl_prefix, self.prediction_prefix = hidden_key, kl_prefix, prediction_prefix
        self.obs_keys = {m: m for m in keys.MODALITIES}
        self.features = torch.nn.ModuleDict({m: torch.nn.Linear(1, HIDDEN) for m in keys.MODALITIES})
        self.core = torch.nn.Linear(HIDDEN, HIDDEN)
        self.kl_heads = torch.nn.ModuleDict({m: torch.nn.Linear(HIDDEN, 3) for m in keys.MODALITIES})
        self.decoders = torch.nn.ModuleDict(
            {
                keys.VISION: torch.nn.Linear(HIDDEN, 4 * 16 * 16),
                keys.TOUCH: torch.nn.Linear(HIDDEN, 16),
                keys.PROPRIOCEPTION: torch.nn.Linear(HIDDEN, 4),
                keys.COMMAND: torch.nn.Linear(HIDDEN, 3 * 18),
                keys.FEEDBACK: torch.nn.Linear(HIDDEN, 3 * 18),
            }
        )
        self.in_keys = [k for m in keys.MODALITIES for k in (self.obs_keys[m], ("next", self.obs_keys[m]))]
        self.out_keys = [hidden_key, ("next", hidden_key)]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        feats = 0
        for m in keys.MODALITIES:
            frames = torch.cat([td[self.obs_keys[m]][:, :1], td["next", self.obs_keys[m]]], dim=1).float()
            summary = frames.flatten(2).mean(-1, keepdim=True) / (18.0 if m in keys.VOICE_MODALITIES else 1.0)
            feats = feats + self.features[m](summary)
        steps = torch.arange(1, feats.shape[1] + 1, dtype=feats.dtype).view(1, -1, 1)
        h = torch.tanh(self.core(feats.cumsum(1) / steps))  # [B, T+1, H]
        td.set(self.hidden_key, h[:, :-1])
        td.set(("next", self.hidden_key), h[:, 1:])
        B, T = td.shape
        for m in keys.MODALITIES:
            kl = F.softplus(self.kl_heads[m](h)).mean(-1, keepdim=True)
            td.set((self.kl_prefix, m), kl[:, :-1])
            td.set(("next", self.kl_prefix, m), kl[:, 1:])
            out = self.decoders[m](h[:, :-1])
            if m == keys.VISION:
                out = torch.sigmoid(out).view(B, T, 4, 16, 16)
            elif m in keys.VOICE_MODALITIES:
                out = out.view(B, T, 3, 18)
            elif m == keys.TOUCH:
                out = torch.sigmoid(out)
            td.set((self.prediction_prefix, m), out)
        return td


def episode_batch(B: int = 3, T: int = 5, lengths: list[int] | None = None, seed: int = 2) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    lengths = lengths or [T, 2, T - 1][:B]
    mask = torch.arange(T).expand(B, T) < torch.tensor(lengths).unsqueeze(-1)
    done = (torch.arange(T).expand(B, T) == (torch.tensor(lengths).unsqueeze(-1) - 1)).unsqueeze(-1)

    def obs(m: str) -> torch.Tensor:
        if m in keys.VOICE_MODALITIES:
            return torch.randint(0, 18, (B, T, 3), generator=g)
        return torch.rand(B, T, *OBS_SHAPES[m], generator=g)

    return TensorDict(
        {
            **{m: obs(m) for m in keys.MODALITIES},
            "action": torch.rand(B, T, ACTION, generator=g) * 2 - 1,
            "collector": {"mask": mask},
            "next": {
                **{m: obs(m) for m in keys.MODALITIES},
                keys.REWARD: torch.zeros(B, T, 1),
                keys.DONE: done,
                keys.TERMINATED: done.clone(),
            },
        },
        [B, T],
    )


def test_free_energy_by_hand() -> None:
    torch.manual_seed(0)
    wm = ToyWorldModel()
    loss = FreeEnergyLoss(wm)
    data = episode_batch()
    out = loss(data.clone())
    reference = wm(data.clone())
    mask = data[keys.MASK]
    frames_valid = torch.cat([mask[:, :1], mask], dim=1)
    for m in keys.MODALITIES:
        kl = torch.cat([reference["kl", m][:, :1, 0], reference["next", "kl", m][..., 0]], dim=1)
        torch.testing.assert_close(out[f"loss_complexity_{m}"], BETA[m] * kl[frames_valid].mean())
        pred, target = reference["prediction", m], data["next", m]
        if m == keys.VISION:
            nll = F.binary_cross_entropy(pred, target, reduction="none").mean((-3, -2, -1))
        elif m in keys.VOICE_MODALITIES:
            nll = F.cross_entropy(pred.permute(0, 3, 1, 2), target, reduction="none").mean(-1)
        else:
            nll = (pred - target).pow(2).mean(-1)
        torch.testing.assert_close(out[f"loss_accuracy_{m}"], UPSILON[m] * nll[mask].mean())
        torch.testing.assert_close(out[f"kl_{m}"], kl[frames_valid].mean())
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    torch.testing.assert_close(out["free_energy"], total.detach())
    assert BETA == {"vision": 0.03, "touch": 0.1, "proprioception": 1.0, "command": 0.1, "feedback": 0.03}
    assert UPSILON == {"vision": 5.0, "touch": 0.3, "proprioception": 0.01, "command": 3.0, "feedback": 3.0}


def test_free_energy_writes_detached_latents_and_kl_only() -> None:
    torch.manual_seed(0)
    data = episode_batch()
    FreeEnergyLoss(ToyWorldModel())(data)
    for key in [keys.HIDDEN, ("next", keys.HIDDEN)] + [
        k for m in keys.MODALITIES for k in (("kl", m), ("next", "kl", m))
    ]:
        assert key in data.keys(True), key
        assert not data.get(key).requires_grad
    assert ("prediction", keys.VISION) not in data.keys(True)
    assert data[keys.HIDDEN].shape == (3, 5, HIDDEN)


def test_free_energy_padding_changes_no_loss() -> None:
    torch.manual_seed(0)
    loss = FreeEnergyLoss(ToyWorldModel())
    data = episode_batch()
    out = loss(data.clone())
    out_padded = loss(pad_time(data, extra=4))
    for key in out.keys():  # noqa: SIM118 (iterating a TensorDict walks its batch dimension)
        torch.testing.assert_close(out[key], out_padded[key], rtol=1e-6, atol=1e-7)


def test_free_energy_reference_padding_dilution() -> None:
    torch.manual_seed(0)
    wm = ToyWorldModel()
    data = episode_batch()
    B, T = data.shape
    mask = data[keys.MASK]
    out = FreeEnergyLoss(wm)(data.clone())
    out_ref = FreeEnergyLoss(wm, reference_padding_dilution=True)(data.clone())
    for m in keys.MODALITIES:
        torch.testing.assert_close(out_ref[f"loss_accuracy_{m}"], out[f"loss_accuracy_{m}"] * mask.sum() / (B * T))
        n_frames = mask.sum() + mask[:, 0].sum()
        torch.testing.assert_close(
            out_ref[f"loss_complexity_{m}"], out[f"loss_complexity_{m}"] * n_frames / (B * (T + 1))
        )
    # The reference's behaviour depends on padding; ours does not (previous test).
    out_ref_padded = FreeEnergyLoss(wm, reference_padding_dilution=True)(pad_time(data, extra=4))
    assert out_ref_padded["loss_accuracy_vision"] < out_ref["loss_accuracy_vision"]


@pytest.mark.parametrize("reduction", ["sum", "none"])
def test_free_energy_reduction_modes(reduction: str) -> None:
    torch.manual_seed(0)
    wm = ToyWorldModel()
    data = episode_batch()
    mask = data[keys.MASK]
    n_frames, n_steps = mask.sum() + mask[:, 0].sum(), mask.sum()
    out_mean = FreeEnergyLoss(wm)(data.clone())
    out = FreeEnergyLoss(wm, reduction=reduction)(data.clone())
    for m in keys.MODALITIES:
        complexity, accuracy = out[f"loss_complexity_{m}"], out[f"loss_accuracy_{m}"]
        if reduction == "none":
            assert complexity.shape == (3, 6) and accuracy.shape == (3, 5)
            assert (accuracy[~mask] == 0).all() and (complexity[:, 1:][~mask] == 0).all()
            complexity, accuracy = complexity.sum(), accuracy.sum()
        torch.testing.assert_close(complexity, out_mean[f"loss_complexity_{m}"] * n_frames)
        torch.testing.assert_close(accuracy, out_mean[f"loss_accuracy_{m}"] * n_steps)
    with pytest.raises(ValueError, match="reduction"):
        FreeEnergyLoss(wm, reduction="max")


def test_free_energy_set_keys_renames() -> None:
    torch.manual_seed(0)
    wm = ToyWorldModel(hidden_key="h", kl_prefix="dkl", prediction_prefix="pred")
    wm.obs_keys[keys.VISION] = "pixels"
    loss = FreeEnergyLoss(wm)
    loss.set_keys(hidden="h", kl="dkl", prediction="pred", vision="pixels")
    data = episode_batch()
    data.rename_key_(keys.VISION, "pixels")
    data.rename_key_(("next", keys.VISION), ("next", "pixels"))
    out = loss(data)
    assert torch.isfinite(out["loss_accuracy_vision"])
    assert ("next", "h") in data.keys(True) and ("next", "dkl", keys.TOUCH) in data.keys(True)
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        loss.set_keys(pixels="vision")


def test_free_energy_missing_keys_are_named() -> None:
    torch.manual_seed(0)
    loss = FreeEnergyLoss(ToyWorldModel())
    data = episode_batch()
    loss.set_keys(touch="touch_obs")  # the world model reads ("next", "touch"); the loss now wants "touch_obs"
    with pytest.raises(KeyError, match="'next', 'touch_obs'"):
        loss(data.clone())
    loss.set_keys(touch=None)  # back to the default
    # A world model that does not write a KL entry: the error names the entry.
    loss.set_keys(kl="complexity")
    with pytest.raises(KeyError, match="'complexity', 'vision'"):
        loss(data.clone())


def test_free_energy_bad_input() -> None:
    torch.manual_seed(0)
    loss = FreeEnergyLoss(ToyWorldModel())
    data = episode_batch()
    data["next", keys.COMMAND] = data["next", keys.COMMAND].float()
    with pytest.raises(TypeError, match="token ids"):
        loss(data)
    with pytest.raises(ValueError, match="same modalities"):
        FreeEnergyLoss(ToyWorldModel(), beta={"vision": 1.0}, upsilon={"touch": 1.0})
    with pytest.raises(ValueError, match="non-negative"):
        FreeEnergyLoss(ToyWorldModel(), beta={"vision": -1.0}, upsilon={"vision": 1.0})


# ------------------------------------------------------------------------------------ gradient isolation
def test_gradient_isolation_between_world_model_and_actor_critic() -> None:
    torch.manual_seed(0)
    wm = ToyWorldModel()
    free_energy = FreeEnergyLoss(wm)
    sac = CuriositySACLoss(make_actor(), make_critic(), curiosity=KLCuriosity("all"))
    data = episode_batch()

    fe = free_energy(data)
    out = sac(data)
    (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
    assert all(g is None for g in grads(wm).values()), "the SAC losses reached the world model"
    assert any(g is not None and g.abs().sum() > 0 for g in grads(sac).values())

    sac.zero_grad(set_to_none=True)
    sum(v for k, v in fe.items() if k.startswith("loss_")).backward()
    assert all(g is None for g in grads(sac).values()), "the free energy reached the actor or a critic"
    assert all(g is not None for g in grads(wm).values())
    assert data["next", "intrinsic_reward"].abs().sum() > 0


# ------------------------------------------------------------------------------- with the real world model
def real_episode_batch(B: int = 2, T: int = 4, lengths: list[int] | None = None, seed: int = 3) -> TensorDict:
    td = episode_batch(B=B, T=T, lengths=lengths or [T, 2][:B], seed=seed)
    td.set(keys.PREV_ACTION, torch.zeros(B, T, ACTION))
    is_init = torch.zeros(B, T, 1, dtype=torch.bool)
    is_init[:, 0] = True
    td.set(keys.IS_INIT, is_init)
    return td


class FixedNoiseWorldModel(TensorDictModuleBase):
    """Runs CDDWorldModel with ε fixed per frame, so that appended padding changes no valid frame's draw."""

    def __init__(self, world_model: TensorDictModuleBase, max_frames: int = 16, batch: int = 2) -> None:
        super().__init__()
        self.world_model = world_model
        self.in_keys, self.out_keys = world_model.in_keys, world_model.out_keys
        g = torch.Generator().manual_seed(11)
        sizes = world_model.vrnn.latent_sizes
        self.noise = {m: torch.randn(batch, max_frames, sizes[m], generator=g) for m in keys.MODALITIES}

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        frames = td.shape[1] + 1
        return self.world_model(td, noise={m: eps[:, :frames] for m, eps in self.noise.items()})


@pytest.fixture(scope="module")
def real_world_model_improved() -> TensorDictModuleBase:
    """The world model whose BatchNorms see the valid frames only, so padding cannot change its outputs."""
    from torchrl_cdd.modules import CDDWorldModel

    torch.manual_seed(0)
    return CDDWorldModel(fidelity="improved")


@pytest.fixture(scope="module")
def real_world_model() -> TensorDictModuleBase:
    from torchrl_cdd.modules import CDDWorldModel

    torch.manual_seed(0)
    return CDDWorldModel()


def test_free_energy_on_the_real_world_model(real_world_model) -> None:
    wm = real_world_model.train()
    wm.zero_grad(set_to_none=True)
    loss = FreeEnergyLoss(wm)
    data = real_episode_batch()
    out = loss(data)
    terms = [out[f"loss_{kind}_{m}"] for m in keys.MODALITIES for kind in ("complexity", "accuracy")]
    assert all(torch.isfinite(t) and t >= 0 for t in terms)
    sum(terms).backward()
    with_grad = [n for n, p in wm.named_parameters() if p.grad is not None and p.grad.abs().sum() > 0]
    assert len(with_grad) > 0.8 * len(list(wm.parameters()))
    assert data[keys.HIDDEN].shape == (2, 4, 256) and data["next", keys.HIDDEN].shape == (2, 4, 256)
    assert data["next", "kl", keys.VISION].shape == (2, 4, 1) and not data["next", "kl", keys.VISION].requires_grad


@pytest.mark.parametrize("mode", ["train", "eval"])
def test_free_energy_padding_on_the_real_world_model(real_world_model_improved, mode: str) -> None:
    wm = FixedNoiseWorldModel(real_world_model_improved.train(mode == "train"))
    loss = FreeEnergyLoss(wm)
    data = real_episode_batch()
    torch.manual_seed(4)  # dropout draws
    out = loss(data.clone())
    torch.manual_seed(4)
    out_padded = loss(pad_time(data, extra=3))
    for key in out.keys():  # noqa: SIM118 (iterating a TensorDict walks its batch dimension)
        torch.testing.assert_close(out[key], out_padded[key], rtol=1e-5, atol=1e-6)


def test_full_update_gradient_isolation_on_the_real_modules(real_world_model) -> None:
    from torchrl_cdd.modules import make_actor as make_cdd_actor
    from torchrl_cdd.modules import make_critic as make_cdd_critic

    wm = real_world_model.train()
    wm.zero_grad(set_to_none=True)
    free_energy = FreeEnergyLoss(wm)
    sac = CuriositySACLoss(make_cdd_actor(), make_cdd_critic(), curiosity=KLCuriosity("all"))
    data = real_episode_batch()
    fe = free_energy(data)
    out = sac(data)
    assert all(torch.isfinite(out[k]) for k in ("loss_actor", "loss_qvalue", "loss_alpha"))
    (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
    assert all(p.grad is None for p in wm.parameters()), "the SAC losses reached the world model"
    sac.zero_grad(set_to_none=True)
    sum(v for k, v in fe.items() if k.startswith("loss_")).backward()
    assert all(p.grad is None for p in sac.parameters()), "the free energy reached the actor or a critic"
    assert data["next", "intrinsic_reward"][data[keys.MASK]].gt(0).all()


def test_log_prob_scale_reproduces_the_reference_mean_log_prob() -> None:
    """log_prob_scale=1/4, target -1.5: α·mean log π in the actor loss and target, −log α (mean log π − 1.5)."""
    torch.manual_seed(0)
    reference = CuriositySACLoss(
        make_actor(FixedNoiseTanhNormal), make_critic(), log_prob_scale=0.25, target_entropy=-1.5
    )
    torch.manual_seed(0)
    summed = CuriositySACLoss(make_actor(FixedNoiseTanhNormal), make_critic())
    data = sac_batch()
    data["next", "intrinsic_reward"] = torch.zeros(*data.shape, 1)
    with torch.no_grad():
        reference.log_alpha.fill_(math.log(0.8))
        summed.log_alpha.fill_(math.log(0.8 / 4))  # α/4 · summed log π == α · mean log π
    out_ref, out_sum = reference(data.clone()), summed(data.clone())
    torch.testing.assert_close(out_ref["loss_actor"], out_sum["loss_actor"])
    torch.testing.assert_close(out_ref["loss_qvalue"], out_sum["loss_qvalue"])
    assert out_ref["alpha"].item() == pytest.approx(0.8)
    # α loss: −log α · (mean log π − 1.5), with the mean log-prob = summed / 4.
    with torch.no_grad():
        summed.log_alpha.fill_(math.log(0.8))
    out_sum = summed(data.clone())
    torch.testing.assert_close(out_ref["loss_alpha"], 0.25 * out_sum["loss_alpha"])
    assert out_ref["loss_alpha"].abs() > 0


@pytest.mark.parametrize("alpha_init", [0.0, -1.0])
def test_a_non_positive_alpha_init_is_rejected_by_name(alpha_init: float) -> None:
    from torchrl_cdd.baselines import make_sac_gru_agent, make_sac_gru_losses
    from torchrl_cdd.trainers import make_agent, make_losses

    with pytest.raises(ValueError, match="alpha_init must be positive"):
        make_losses(make_agent(), alpha_init=alpha_init)
    with pytest.raises(ValueError, match="alpha_init must be positive"):
        make_sac_gru_losses(make_sac_gru_agent(), alpha_init=alpha_init)
