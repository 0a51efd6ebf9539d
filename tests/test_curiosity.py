"""KL curiosity: the clamp, the η weights, the one-step shift, key configuration, the Transform in buffers and envs."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch.distributions import Normal, kl_divergence
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import GymEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs
from torchrl.objectives import SACLoss

from torchrl_cdd import keys
from torchrl_cdd.losses import ETA_PRESETS, FreeEnergyLoss, KLCuriosity, KLCuriosityTransform, gaussian_kl


def test_presets_are_table_s9() -> None:
    assert ETA_PRESETS["none"] == dict.fromkeys(keys.MODALITIES, 0.0)
    assert ETA_PRESETS["sensory_motor"] == {
        "vision": 0.03,
        "touch": 1.0,
        "proprioception": 1.0,
        "command": 0.0,
        "feedback": 0.0,
    }
    assert ETA_PRESETS["all"] == {"vision": 0.03, "touch": 1.0, "proprioception": 1.0, "command": 0.0, "feedback": 0.3}
    assert KLCuriosity().eta == ETA_PRESETS["all"]
    with pytest.raises(ValueError, match="Unknown curiosity preset"):
        KLCuriosity("everything")
    with pytest.raises(ValueError, match="non-negative"):
        KLCuriosity({"vision": -0.1})


def test_tiny_case_by_hand_clamp_weights_and_mask() -> None:
    """Two steps, two modalities: η_v·clamp(KL_v) + η_t·clamp(KL_t), with KL > dkl_max and KL < 0 clamped."""
    td = TensorDict(
        {
            "collector": {"mask": torch.tensor([True, True, False])},
            "next": {
                "kl": {
                    "vision": torch.tensor([[0.5], [3.0], [0.7]]),  # 3.0 is clamped to 1
                    "touch": torch.tensor([[-0.2], [0.25], [0.7]]),  # -0.2 (numerical noise) is clamped to 0
                },
                "reward": torch.tensor([[1.0], [0.0], [0.0]]),
            },
        },
        [3],
    )
    KLCuriosity({"vision": 0.1, "touch": 2.0})(td)
    # step 0: 0.1*0.5 + 2*0 = 0.05 ; step 1: 0.1*1 + 2*0.25 = 0.6 ; step 2 is padding: 0
    torch.testing.assert_close(td["next", "intrinsic_reward"], torch.tensor([[0.05], [0.6], [0.0]]))
    torch.testing.assert_close(td["next", "curiosity", "vision"], torch.tensor([[0.05], [0.1], [0.0]]))
    torch.testing.assert_close(td["next", "curiosity", "touch"], torch.tensor([[0.0], [0.5], [0.0]]))
    torch.testing.assert_close(td["next", "total_reward"], torch.tensor([[1.05], [0.6], [0.0]]))
    # dkl_max is configurable; None removes the upper clamp.
    KLCuriosity({"vision": 0.1, "touch": 2.0}, dkl_max=None, mask_key=None)(td)
    torch.testing.assert_close(td["next", "intrinsic_reward"], torch.tensor([[0.05], [0.8], [1.47]]))


def test_one_step_shift_kl_at_t_plus_1_rewards_transition_t() -> None:
    """With the world model's layout (root KL = frame t, next KL = frame t+1) transition t gets the KL of frame t+1.

    Runs FreeEnergyLoss on a world model whose KL of frame k is k/10, so the shift is visible in the numbers.
    """

    class FrameIndexModel(torch.nn.Module):
        def forward(self, touch, next_touch):
            B, T = touch.shape[:2]
            frame = torch.arange(T + 1, dtype=torch.float32).view(1, T + 1, 1).expand(B, T + 1, 1) / 10
            h = frame.expand(B, T + 1, 2)
            return frame[:, :-1], frame[:, 1:], torch.full_like(next_touch, 0.5), h[:, :-1], h[:, 1:]

    wm = TensorDictModule(
        FrameIndexModel(),
        in_keys=["touch", ("next", "touch")],
        out_keys=[("kl", "touch"), ("next", "kl", "touch"), ("prediction", "touch"), "hidden", ("next", "hidden")],
    )
    B, T = 2, 4
    td = TensorDict(
        {
            "touch": torch.rand(B, T, 16),
            "next": {"touch": torch.rand(B, T, 16), "reward": torch.zeros(B, T, 1)},
        },
        [B, T],
    )
    FreeEnergyLoss(wm, beta={"touch": 0.1}, upsilon={"touch": 0.3})(td)
    KLCuriosity({"touch": 1.0})(td)
    expected = torch.tensor([0.1, 0.2, 0.3, 0.4]).expand(B, T).unsqueeze(-1)  # frame t+1, not frame t
    torch.testing.assert_close(td["next", "intrinsic_reward"], expected)


def test_gaussian_source_matches_torch_kl_and_custom_keys() -> None:
    """A one-latent model (e.g. an RSSM) feeds it loc/scale under its own keys; KL is the dim-averaged Gaussian KL."""
    torch.manual_seed(0)
    q_loc, p_loc = torch.randn(5, 6), torch.randn(5, 6)
    q_scale, p_scale = torch.rand(5, 6) + 0.1, torch.rand(5, 6) + 0.1
    reference = kl_divergence(Normal(q_loc, q_scale), Normal(p_loc, p_scale)).mean(-1, keepdim=True)
    torch.testing.assert_close(gaussian_kl(q_loc, q_scale, p_loc, p_scale), reference)

    td = TensorDict(
        {
            "next": {
                "posterior_mean": q_loc,
                "posterior_std": q_scale,
                "prior_mean": p_loc,
                "prior_std": p_scale,
                "env_reward": torch.zeros(5, 1),
            }
        },
        [5],
    )
    cur = KLCuriosity(
        {"state": 0.5},
        source="gaussian",
        posterior_keys={"state": (("next", "posterior_mean"), ("next", "posterior_std"))},
        prior_keys={"state": (("next", "prior_mean"), ("next", "prior_std"))},
        reward_key=("next", "env_reward"),
        total_reward_key=("next", "reward_plus"),
        intrinsic_reward_key=("next", "bonus"),
        curiosity_key=("next", "terms"),
    )
    cur(td)
    torch.testing.assert_close(td["next", "bonus"], 0.5 * reference.clamp(0, 1))
    torch.testing.assert_close(td["next", "terms", "state"], 0.5 * reference.clamp(0, 1))
    torch.testing.assert_close(td["next", "reward_plus"], 0.5 * reference.clamp(0, 1))
    assert set(cur.out_keys) == {("next", "bonus"), ("next", "terms", "state"), ("next", "reward_plus")}


def test_bad_input_errors_name_the_problem() -> None:
    td = TensorDict({"next": {"kl": {"vision": torch.ones(3, 1)}, "reward": torch.zeros(3, 1)}}, [3])
    with pytest.raises(KeyError, match="'next', 'kl', 'touch'"):
        KLCuriosity("all")(td)
    with pytest.raises(KeyError, match="'next', 'reward'"):
        KLCuriosity({"vision": 1.0})(td.exclude(("next", "reward")))
    td["next", "kl", "vision"] = torch.tensor([[0.1], [float("nan")], [0.2]])
    with pytest.raises(ValueError, match="NaN"):
        KLCuriosity({"vision": 1.0})(td)
    td["next", "kl", "vision"] = torch.ones(3, 4)
    with pytest.raises(ValueError, match="trailing dimension of size 1"):
        KLCuriosity({"vision": 1.0})(td)
    with pytest.raises(ValueError, match="not in eta"):
        KLCuriosity({"vision": 1.0}, kl_keys={"touch": "x"})


def test_outputs_are_detached() -> None:
    kl = torch.rand(4, 1, requires_grad=True)
    td = TensorDict({"next": {"kl": {"touch": kl}, "reward": torch.zeros(4, 1)}}, [4])
    KLCuriosity({"touch": 1.0})(td)
    assert not td["next", "intrinsic_reward"].requires_grad and not td["next", "total_reward"].requires_grad


def test_stock_sacloss_reads_the_summed_reward_through_set_keys() -> None:
    """TorchRL's own SACLoss + set_keys(reward="total_reward") trains on reward + curiosity."""
    from tensordict.nn import NormalParamExtractor
    from torchrl.data import Bounded
    from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator

    torch.manual_seed(0)
    actor = ProbabilisticActor(
        TensorDictModule(
            torch.nn.Sequential(MLP(in_features=3, out_features=2), NormalParamExtractor()),
            in_keys=["observation"],
            out_keys=["loc", "scale"],
        ),
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        spec=Bounded(-1, 1, (1,)),
        return_log_prob=True,
    )
    critic = ValueOperator(MLP(in_features=4, out_features=1), in_keys=["observation", "action"])
    n = 16
    batch = TensorDict(
        {
            "observation": torch.randn(n, 3),
            "action": torch.rand(n, 1) * 2 - 1,
            "next": {
                "observation": torch.randn(n, 3),
                "reward": torch.zeros(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
                "kl": {"state": torch.full((n, 1), 0.5)},
            },
        },
        [n],
    )
    torch.manual_seed(1)
    loss = SACLoss(actor, critic, loss_function="l2")
    loss.make_value_estimator(gamma=0.9)
    loss.set_keys(reward="total_reward")
    KLCuriosity({"state": 2.0})(batch)  # 2 * clamp(0.5) = 1 per step
    targets = {}
    for name, data in (("curious", batch.clone()), ("by_hand", batch.clone())):
        if name == "by_hand":
            data["next", "total_reward"] = torch.ones(n, 1)
        torch.manual_seed(2)
        targets[name] = loss._compute_target_v2(data)
    torch.testing.assert_close(targets["curious"], targets["by_hand"])
    plain = batch.clone()
    plain["next", "total_reward"] = plain["next", "reward"]
    torch.manual_seed(2)
    torch.testing.assert_close(loss._compute_target_v2(plain), targets["curious"] - 1.0)


# ------------------------------------------------------------------------------------------- the Transform
class DisplacementKL(torch.nn.Module):
    """A stand-in world model for the transform tests: 'KL' = scaled |o_{t+1} - o_t| (deterministic)."""

    def forward(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        return (next_obs - obs).abs().mean(-1, keepdim=True) * 50


def _displacement_model() -> TensorDictModule:
    return TensorDictModule(
        DisplacementKL(), in_keys=["observation", ("next", "observation")], out_keys=[("next", "kl", "state")]
    )


def test_transform_in_a_replay_buffer_recomputes_with_the_world_model() -> None:
    transform = KLCuriosityTransform({"state": 0.5}, world_model=_displacement_model())
    rb = ReplayBuffer(storage=LazyTensorStorage(20), batch_size=8)
    rb.append_transform(transform)
    obs = torch.linspace(0, 1, 20).unsqueeze(-1).expand(20, 2)
    next_obs = obs + torch.linspace(0, 0.04, 20).unsqueeze(-1)
    rb.extend(TensorDict({"observation": obs, "next": {"observation": next_obs, "reward": torch.ones(20, 1)}}, [20]))
    sample = rb.sample()
    expected = 0.5 * ((sample["next", "observation"] - sample["observation"]).abs().mean(-1, keepdim=True) * 50).clamp(
        0, 1
    )
    torch.testing.assert_close(sample["next", "intrinsic_reward"], expected)
    torch.testing.assert_close(sample["next", "total_reward"], 1 + expected)
    assert ("next", "kl", "state") not in sample.keys(True)  # world-model intermediates stay in the scratch copy
    assert ("next", "intrinsic_reward") not in rb.storage[:].keys(True)  # storage is untouched


def test_transform_in_an_env_pipeline_matches_the_module_offline() -> None:
    env = TransformedEnv(
        GymEnv("MountainCarContinuous-v0"), KLCuriosityTransform({"state": 1.0}, world_model=_displacement_model())
    )
    check_env_specs(env, seed=0)
    env.set_seed(0)
    rollout = env.rollout(20, break_when_any_done=False)
    offline = rollout.exclude(("next", "intrinsic_reward"), ("next", "total_reward"))
    _displacement_model()(offline)
    KLCuriosity({"state": 1.0})(offline)
    torch.testing.assert_close(rollout["next", "intrinsic_reward"], offline["next", "intrinsic_reward"])
    torch.testing.assert_close(rollout["next", "total_reward"], offline["next", "total_reward"])
    assert rollout["next", "intrinsic_reward"].abs().sum() > 0
    assert ("next", "kl", "state") not in rollout.keys(True)


def test_env_pipeline_adds_exactly_two_keys_and_reward_key_and_reward_sum_still_work() -> None:
    """Issue 14: one intrinsic and one total key; env.reward_key is the task's; RewardSum sums the task's reward."""
    from torchrl.envs import RewardSum

    plain = GymEnv("MountainCarContinuous-v0")
    env = TransformedEnv(
        GymEnv("MountainCarContinuous-v0"), KLCuriosityTransform({"state": 1.0}, world_model=_displacement_model())
    )
    env.append_transform(RewardSum())
    check_env_specs(env, seed=0)
    assert env.reward_key == "reward" and env.reward_keys == ["reward"]
    added = set(env.full_observation_spec.keys(True, True)) - set(plain.full_observation_spec.keys(True, True))
    assert added == {"intrinsic_reward", "total_reward", "episode_reward"}  # episode_reward is RewardSum's
    env.set_seed(0)
    rollout = env.rollout(30, break_when_any_done=False)
    next_keys = set(rollout["next"].keys(True, True)) - set(plain.rollout(2)["next"].keys(True, True))
    assert next_keys == {"intrinsic_reward", "total_reward", "episode_reward"}
    torch.testing.assert_close(rollout["next", "episode_reward"], rollout["next", "reward"].cumsum(0))
    torch.testing.assert_close(
        rollout["next", "total_reward"], rollout["next", "reward"] + rollout["next", "intrinsic_reward"]
    )
    reset = env.reset()
    assert reset["intrinsic_reward"].abs().sum() == 0 and reset["total_reward"].abs().sum() == 0


def test_normalized_bonus_is_the_raw_one_over_its_running_std() -> None:
    """normalize=True divides by the running std of the raw bonus (over every unpadded step so far), then clips
    and weights; update_statistics=False freezes the statistics; they are in the state dict."""

    g = torch.Generator().manual_seed(0)
    kl = [0.05 * torch.rand(6, 4, 1, generator=g) for _ in range(3)]
    mask = torch.ones(6, 4, dtype=torch.bool)
    mask[:, 3] = False  # padded steps: no bonus and no say in the statistics
    cur = KLCuriosity({"state": 2.0}, kl_keys={"state": "kl"}, normalize=True, coefficient=0.5, total_reward_key=None)
    seen = []
    for value in kl:
        td = TensorDict({"kl": value, "collector": {"mask": mask}}, [6, 4])
        out = cur(td)["next", "intrinsic_reward"]
        raw = 2.0 * value
        seen.append(raw[mask])
        std = torch.cat(seen).var(correction=0).sqrt()
        expected = torch.where(mask.unsqueeze(-1), raw, torch.zeros_like(raw)) / std
        torch.testing.assert_close(out, 0.5 * expected.clamp(max=5.0))
        torch.testing.assert_close(td["next", "curiosity", "state"][mask], raw[mask])  # terms stay raw
    assert out[mask].mean() > 10 * raw[mask].mean()  # the small raw KL is brought to the order of 1
    state = {k: v.clone() for k, v in cur.state_dict().items()}
    assert {"reward_rms.mean", "reward_rms.var", "reward_rms.count"} <= set(state)
    cur.update_statistics = False
    cur(TensorDict({"kl": torch.full((6, 4, 1), 9.0)}, [6, 4]))
    for k, v in cur.state_dict().items():
        torch.testing.assert_close(v, state[k])
    clipped = cur(TensorDict({"kl": torch.full((2, 1), 0.9)}, [2]))["next", "intrinsic_reward"]
    torch.testing.assert_close(clipped, torch.full((2, 1), 0.5 * 5.0))  # clipped at normalized_clip, then weighted
    with pytest.raises(ValueError, match="coefficient"):
        KLCuriosity("all", coefficient=-1.0)
    with pytest.raises(ValueError, match="normalized_clip"):
        KLCuriosity("all", normalize=True, normalized_clip=0.0)


def test_decaying_statistics_follow_a_bonus_that_shrinks_as_its_model_learns() -> None:
    """normalize_decay=1 is the exact mean and variance of all values; below 1 the past is discounted before each
    merge, so after the raw bonus has fallen by orders of magnitude the normalised one stays of order 1."""
    from torchrl_cdd.losses import DecayingMeanStd

    g = torch.Generator().manual_seed(0)
    # an early, large bonus (the model's first, untrained predictions), then one 1,000 times smaller
    batches = [torch.rand(64, 1, generator=g) for _ in range(5)] + [1e-3 * torch.rand(64, 1, generator=g)] * 1000
    every = DecayingMeanStd(1.0)
    for value in batches[:20]:
        every.update(value)
    torch.testing.assert_close(every.var, torch.cat(batches[:20]).var(correction=0))
    torch.testing.assert_close(every.mean, torch.cat(batches[:20]).mean())

    late: dict[float, torch.Tensor] = {}
    for decay in (1.0, 0.98):
        stats = DecayingMeanStd(decay)
        for value in batches:
            stats.update(value)
        late[decay] = (batches[-1] / stats.var.sqrt()).mean()
        # the statistics hold about the last batch / (1 - decay) values
        expected_count = 64 / (1 - decay) if decay < 1 else 64 * len(batches)
        assert stats.count == pytest.approx(expected_count, rel=0.05)
    assert late[1.0] < 0.05  # all-time statistics: the early values dominate the scale, the bonus vanishes
    assert 0.5 < late[0.98] < 5.0  # recent statistics: the bonus keeps its order of 1

    cur = KLCuriosity(
        {"state": 1.0},
        kl_keys={"state": "kl"},
        dkl_max=None,
        normalize=True,
        normalize_decay=0.9,
        total_reward_key=None,
    )
    stats = DecayingMeanStd(0.9)
    for value in batches[:3] + batches[-3:]:
        out = cur(TensorDict({"kl": value}, [64]))["next", "intrinsic_reward"]
        stats.update(value)
        torch.testing.assert_close(out, (value / stats.var.sqrt()).clamp(max=5.0))
    with pytest.raises(ValueError, match="normalize_decay"):
        KLCuriosity("all", normalize=True, normalize_decay=0.0)
    with pytest.raises(ValueError, match="decay"):
        DecayingMeanStd(1.5)


def test_normalisation_imposes_no_unit_a_tiny_bonus_is_scaled_like_a_large_one() -> None:
    """The same bonus at 10⁻⁶ of the size gives the same normalised bonus: the floor on the divisor is relative to
    the running mean, not an absolute variance (1e-8 would have capped this one at about 0.01)."""
    g = torch.Generator().manual_seed(0)
    values = [torch.rand(64, 1, generator=g) for _ in range(4)]
    out = {}
    for size in (1.0, 1e-6):
        cur = KLCuriosity({"state": 1.0}, kl_keys={"state": "kl"}, dkl_max=None, normalize=True, total_reward_key=None)
        for value in values:
            out[size] = cur(TensorDict({"kl": size * value}, [64]))["next", "intrinsic_reward"]
    torch.testing.assert_close(out[1e-6], out[1.0], rtol=1e-4, atol=1e-5)
    assert out[1e-6].mean() > 1.0
    zero = KLCuriosity({"state": 1.0}, kl_keys={"state": "kl"}, normalize=True, total_reward_key=None)
    assert (zero(TensorDict({"kl": torch.zeros(8, 1)}, [8]))["next", "intrinsic_reward"] == 0).all()


def test_normalized_statistics_update_in_a_replay_buffer() -> None:
    """A replay buffer puts its transforms in eval mode; the bonus's statistics must still follow the samples."""
    transform = KLCuriosityTransform({"state": 1.0}, world_model=_displacement_model(), normalize=True)
    rb = ReplayBuffer(storage=LazyTensorStorage(20), batch_size=8)
    rb.append_transform(transform)
    assert not transform.training
    obs = torch.rand(20, 2, generator=torch.Generator().manual_seed(0))
    rb.extend(TensorDict({"observation": obs, "next": {"observation": obs * 0.99, "reward": torch.zeros(20, 1)}}, [20]))
    for _ in range(3):
        sample = rb.sample()
    rms = transform.curiosity.reward_rms
    assert rms.count > 20 and rms.var < 0.5
    raw = sample["next", "curiosity", "state"]
    torch.testing.assert_close(sample["next", "intrinsic_reward"], (raw / rms.var.sqrt()).clamp(max=5.0))


def test_default_bonus_is_the_papers_raw_one() -> None:
    cur = KLCuriosity({"state": 1.0}, kl_keys={"state": "kl"}, total_reward_key=None)
    assert cur.reward_rms is None and not cur.normalize
    out = cur(TensorDict({"kl": torch.tensor([[0.01], [3.0]])}, [2]))["next", "intrinsic_reward"]
    torch.testing.assert_close(out, torch.tensor([[0.01], [1.0]]))


# ------------------------------------------------------------------------------ other TorchRL losses read it
def _deterministic_actor_and_critic():
    from torchrl.data import Bounded
    from torchrl.modules import MLP, Actor, ValueOperator

    actor = Actor(
        MLP(in_features=2, out_features=1, num_cells=[16]), in_keys=["observation"], spec=Bounded(-1, 1, (1,))
    )
    critic = ValueOperator(MLP(in_features=3, out_features=1, num_cells=[16]), in_keys=["observation", "action"])
    return actor, critic


def _curious_replay_sample(n: int = 16) -> TensorDict:
    """A replay buffer sample whose ("next", "total_reward") the transform computed with its world model."""
    rb = ReplayBuffer(storage=LazyTensorStorage(64), batch_size=n)
    rb.append_transform(KLCuriosityTransform({"state": 0.5}, world_model=_displacement_model()))
    g = torch.Generator().manual_seed(0)
    obs = torch.rand(64, 2, generator=g)
    rb.extend(
        TensorDict(
            {
                "observation": obs,
                "action": torch.rand(64, 1, generator=g) * 2 - 1,
                "next": {
                    "observation": obs + 0.02 * torch.randn(64, 2, generator=g),
                    "reward": torch.zeros(64, 1),
                    "done": torch.zeros(64, 1, dtype=torch.bool),
                    "terminated": torch.zeros(64, 1, dtype=torch.bool),
                },
            },
            [64],
        )
    )
    torch.manual_seed(3)
    sample = rb.sample()
    assert sample["next", "intrinsic_reward"].abs().sum() > 0
    return sample


@pytest.mark.parametrize("loss_name", ["DDPGLoss", "TD3Loss"])
def test_ddpg_and_td3_train_on_reward_plus_curiosity_through_set_keys(loss_name: str) -> None:
    """With set_keys(reward="total_reward") the stock loss equals the same loss on a batch whose reward is the sum."""
    import torchrl.objectives as objectives

    sample = _curious_replay_sample()
    torch.manual_seed(0)
    actor, critic = _deterministic_actor_and_critic()
    kwargs = {"action_spec": actor.spec, "num_qvalue_nets": 2} if loss_name == "TD3Loss" else {}
    loss = getattr(objectives, loss_name)(actor, critic, **kwargs)
    loss.make_value_estimator(gamma=0.9)
    summed = sample.clone()
    summed["next", "reward"] = sample["next", "total_reward"]
    losses = {}
    for name, reward_key, data in (
        ("curious", "total_reward", sample.clone()),
        ("by_hand", "reward", summed),
        ("plain", "reward", sample.clone()),
    ):
        loss.set_keys(reward=reward_key)
        torch.manual_seed(5)
        out = loss(data)
        losses[name] = out["loss_value"] if "loss_value" in out else out["loss_qvalue"]
    torch.testing.assert_close(losses["curious"], losses["by_hand"])
    assert not torch.allclose(losses["curious"], losses["plain"])  # the curiosity does change the critic's target


def test_ppo_advantage_with_gae_reads_reward_plus_curiosity_in_an_env_pipeline() -> None:
    """GAE(set_keys(reward="total_reward")) on a rollout of a transformed env equals GAE on the summed reward."""
    from tensordict.nn import NormalParamExtractor
    from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE

    env = TransformedEnv(
        GymEnv("MountainCarContinuous-v0"), KLCuriosityTransform({"state": 1.0}, world_model=_displacement_model())
    )
    env.set_seed(0)
    torch.manual_seed(0)
    rollout = env.rollout(40, break_when_any_done=False)
    env.close()
    actor = ProbabilisticActor(
        TensorDictModule(
            torch.nn.Sequential(MLP(in_features=2, out_features=2, num_cells=[16]), NormalParamExtractor()),
            in_keys=["observation"],
            out_keys=["loc", "scale"],
        ),
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        return_log_prob=True,
    )
    value = ValueOperator(MLP(in_features=2, out_features=1, num_cells=[16]), in_keys=["observation"])
    curious_gae = GAE(gamma=0.99, lmbda=0.95, value_network=value)
    curious_gae.set_keys(reward="total_reward")
    plain_gae = GAE(gamma=0.99, lmbda=0.95, value_network=value)
    summed = rollout.clone()
    summed["next", "reward"] = rollout["next", "total_reward"]
    curious, by_hand, plain = curious_gae(rollout.clone()), plain_gae(summed), plain_gae(rollout.clone())
    torch.testing.assert_close(curious["advantage"], by_hand["advantage"])
    assert not torch.allclose(curious["advantage"], plain["advantage"])
    with torch.no_grad():
        actor(curious)  # sample_log_prob of the acting policy for the ratio
    loss = ClipPPOLoss(actor, value)
    loss.set_keys(reward="total_reward")
    out = loss(curious)
    assert torch.isfinite(out["loss_objective"]) and torch.isfinite(out["loss_critic"])


def test_torchrl_dreamer_rssm_feeds_it_through_the_gaussian_keys() -> None:
    """The tutorial's recipe: TorchRL's own RSSM (Dreamer) writes ("next", "prior_mean") ... ("next", "posterior_std")
    and KLCuriosity(source="gaussian") turns them into the bonus, equal to torch's KL averaged over the latent."""
    from torchrl.data import Bounded
    from torchrl.modules.models.model_based import RSSMPosterior, RSSMPrior, RSSMRollout

    batch, time_steps, state_dim, belief_dim, embed_dim = 3, 5, 6, 8, 4
    torch.manual_seed(0)
    prior = RSSMPrior(Bounded(-1, 1, (1,)), hidden_dim=8, rnn_hidden_dim=belief_dim, state_dim=state_dim, action_dim=1)
    posterior = RSSMPosterior(hidden_dim=8, state_dim=state_dim, rnn_hidden_dim=belief_dim, obs_embed_dim=embed_dim)
    rollout = RSSMRollout(
        TensorDictModule(
            prior,
            in_keys=["state", "belief", "action"],
            out_keys=[("next", "prior_mean"), ("next", "prior_std"), "_", ("next", "belief")],
        ),
        TensorDictModule(
            posterior,
            in_keys=[("next", "belief"), ("next", "encoded_latents")],
            out_keys=[("next", "posterior_mean"), ("next", "posterior_std"), ("next", "state")],
        ),
    )
    td = TensorDict(
        {
            "state": torch.zeros(batch, time_steps, state_dim),
            "belief": torch.zeros(batch, time_steps, belief_dim),
            "action": torch.rand(batch, time_steps, 1) * 2 - 1,
            "next": {
                "encoded_latents": torch.randn(batch, time_steps, embed_dim),
                "reward": torch.zeros(batch, time_steps, 1),
            },
        },
        [batch, time_steps],
    )
    with torch.no_grad():
        td = rollout(td)
    curiosity = KLCuriosity(
        {"state": 1.0},
        source="gaussian",
        dkl_max=None,
        posterior_keys={"state": (("next", "posterior_mean"), ("next", "posterior_std"))},
        prior_keys={"state": (("next", "prior_mean"), ("next", "prior_std"))},
    )
    out = curiosity(td)
    expected = torch.distributions.kl_divergence(
        torch.distributions.Normal(td["next", "posterior_mean"], td["next", "posterior_std"]),
        torch.distributions.Normal(td["next", "prior_mean"], td["next", "prior_std"]),
    ).mean(-1, keepdim=True)
    assert out["next", "intrinsic_reward"].shape == (batch, time_steps, 1)
    torch.testing.assert_close(out["next", "intrinsic_reward"], expected)
    torch.testing.assert_close(out["next", "total_reward"], expected)
