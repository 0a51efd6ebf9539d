"""Tests of the acting policy: keys, primers, resets in a TorchRL Collector, agreement with the world model, compile."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, TensorDictPrimer, TransformedEnv
from torchrl.envs.transforms import Compose
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules.utils import get_env_transforms_from_module

from torchrl_cdd import keys
from torchrl_cdd.modules import CDDWorldModel, make_acting_policy, make_actor

LATENT = {keys.VISION: 128, keys.TOUCH: 20, keys.PROPRIOCEPTION: 4, keys.COMMAND: 16, keys.FEEDBACK: 256}


@pytest.fixture(autouse=True)
def _threads():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


class ToyCDDEnv(EnvBase):
    """A synthetic env with the CDD specs (docs/keys.rst) and episodes of 2 to ``max_steps`` steps."""

    def __init__(self, *, max_steps: int = 6, seed: int = 0) -> None:
        super().__init__(device="cpu", batch_size=torch.Size([]))
        self.max_steps = max_steps
        self.observation_spec = Composite(
            vision=Bounded(0.0, 1.0, shape=(4, 16, 16)),
            touch=Bounded(0.0, 1.0, shape=(16,)),
            proprioception=Unbounded(shape=(4,)),
            command=Categorical(18, shape=(3,)),
            feedback=Categorical(18, shape=(3,)),
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(4,))
        self.reward_spec = Unbounded(shape=(1,))
        self._set_seed(seed)

    def _observation(self) -> TensorDict:
        g = self.rng
        return TensorDict(
            {
                keys.VISION: torch.rand(4, 16, 16, generator=g),
                keys.TOUCH: torch.rand(16, generator=g),
                keys.PROPRIOCEPTION: torch.rand(4, generator=g),
                keys.COMMAND: self.command.clone(),
                keys.FEEDBACK: torch.randint(0, 18, (3,), generator=g),
            },
            [],
        )

    def _reset(self, tensordict: TensorDictBase | None) -> TensorDictBase:
        self.t = 0
        self.length = int(torch.randint(2, self.max_steps + 1, (), generator=self.rng))
        self.command = torch.randint(1, 18, (3,), generator=self.rng)
        return self._observation()

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self.t += 1
        out = self._observation()
        done = torch.tensor([self.t >= self.length])
        out.set(keys.REWARD, tensordict[keys.ACTION][:1].clone())
        out.set(keys.DONE, done)
        out.set(keys.TERMINATED, done.clone())
        return out

    def _set_seed(self, seed: int | None) -> None:
        self.rng = torch.Generator().manual_seed(0 if seed is None else seed)


@pytest.fixture
def agent():
    torch.manual_seed(0)
    wm = CDDWorldModel()
    actor = make_actor()
    return wm, actor, make_acting_policy(wm, actor)


def _step_td(batch: tuple[int, ...] = ()) -> TensorDict:
    g = torch.Generator().manual_seed(0)
    return TensorDict(
        {
            keys.VISION: torch.rand(*batch, 4, 16, 16, generator=g),
            keys.TOUCH: torch.rand(*batch, 16, generator=g),
            keys.PROPRIOCEPTION: torch.rand(*batch, 4, generator=g),
            keys.COMMAND: torch.randint(0, 18, (*batch, 3), generator=g),
            keys.FEEDBACK: torch.randint(0, 18, (*batch, 3), generator=g),
            keys.BELIEF: torch.randn(*batch, 256, generator=g),
            keys.PREV_ACTION: torch.rand(*batch, 4, generator=g),
            keys.IS_INIT: torch.zeros(*batch, 1, dtype=torch.bool),
        },
        batch,
    )


@pytest.mark.parametrize("batch", [(), (3,)])
def test_policy_writes_the_interface_keys(agent, batch):
    _, _, policy = agent
    out = policy(_step_td(batch))
    for m in keys.MODALITIES:
        assert out[keys.embedding(m)].dtype == torch.float32
        assert out[keys.posterior(m, "loc")].shape == (*batch, LATENT[m])
        assert out[keys.posterior(m, "scale")].shape == (*batch, LATENT[m])
        assert out[keys.latent(m)].shape == (*batch, LATENT[m])
    assert out[keys.HIDDEN].shape == (*batch, 256)
    torch.testing.assert_close(out["next", keys.BELIEF], out[keys.HIDDEN])
    assert out[keys.ACTION].shape == (*batch, 4) and out[keys.ACTION].abs().max() <= 1
    assert out["action_log_prob"].shape == batch
    torch.testing.assert_close(out["next", keys.PREV_ACTION], out[keys.ACTION])


def test_policy_is_init_zeroes_the_state(agent):
    _, _, policy = agent
    td = _step_td((2,))
    td[keys.IS_INIT][0] = True
    zero = td.clone()
    zero[keys.BELIEF][0] = 0
    zero[keys.PREV_ACTION][0] = 0
    zero[keys.IS_INIT][0] = False
    torch.manual_seed(1)
    a = policy(td)
    torch.manual_seed(1)
    b = policy(zero)
    torch.testing.assert_close(a[keys.HIDDEN], b[keys.HIDDEN])


def test_policy_deterministic_mode_acts_tanh_loc(agent):
    _, _, policy = agent
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = policy(_step_td((2,)))
    torch.testing.assert_close(out[keys.ACTION], torch.tanh(out["loc"]))


def test_policy_exposes_its_primers(agent):
    _, _, policy = agent
    transforms = get_env_transforms_from_module(policy)
    assert isinstance(transforms, Compose)
    assert isinstance(transforms[0], InitTracker)
    primer = transforms[1]
    assert isinstance(primer, TensorDictPrimer)
    assert primer.primers[keys.BELIEF].shape == (256,)
    assert primer.primers[keys.PREV_ACTION].shape == (4,)
    env = TransformedEnv(ToyCDDEnv(), get_env_transforms_from_module(policy))
    td = env.reset()
    assert torch.all(td[keys.BELIEF] == 0) and torch.all(td[keys.PREV_ACTION] == 0) and td[keys.IS_INIT].all()


def test_policy_refuses_training_mode(agent):
    wm, _, policy = agent
    wm.train()
    with pytest.raises(RuntimeError, match="eval mode"):
        policy(_step_td())
    wm.eval()
    policy(_step_td())


def test_policy_without_primers_says_so(agent):
    _, _, policy = agent
    td = _step_td().exclude(keys.BELIEF)
    with pytest.raises(KeyError, match="primers"):
        policy(td)


def test_policy_rejects_bad_observation(agent):
    _, _, policy = agent
    td = _step_td()
    td[keys.COMMAND] = td[keys.COMMAND].float()
    with pytest.raises(TypeError, match="command"):
        policy(td)


def _check_episode_starts(data: TensorDictBase) -> None:
    """At every episode start the policy saw zero state; within an episode it carried h_t and a_t."""
    flat = data.reshape(-1)
    starts = flat[keys.IS_INIT].squeeze(-1)
    assert starts.sum() >= 2
    assert torch.all(flat[keys.BELIEF][starts] == 0)
    assert torch.all(flat[keys.PREV_ACTION][starts] == 0)
    inner = ~starts[1:]
    torch.testing.assert_close(flat[keys.BELIEF][1:][inner], flat[keys.HIDDEN][:-1][inner])
    torch.testing.assert_close(flat[keys.PREV_ACTION][1:][inner], flat[keys.ACTION][:-1][inner])
    assert flat[keys.BELIEF][1:][inner].abs().sum(-1).min() > 0


def test_collector_two_episodes_in_one_batch_start_from_zero(agent):
    _, _, policy = agent
    env = ToyCDDEnv(max_steps=4, seed=1)
    collector = Collector(env, policy, frames_per_batch=10, total_frames=10, auto_register_policy_transforms=True)
    try:
        data = next(iter(collector))
    finally:
        collector.shutdown()
    assert data.batch_size == (10,)
    _check_episode_starts(data)


@pytest.mark.parametrize("trajs", [1, 2])
def test_collector_padded_episode_batches_match_the_world_model(agent, trajs):
    """``trajs_per_batch=1, traj_format="padded"`` (the lead's training loop) gives [1, T] batches with a mask; the
    world model over the collected episodes (padded when there are several) reproduces the acting beliefs when fed
    the same noise."""
    wm, _, policy = agent
    env = ToyCDDEnv(max_steps=6, seed=2)
    collector = Collector(
        env,
        policy,
        frames_per_batch=6,
        total_frames=60,
        trajs_per_batch=trajs,
        traj_format="padded",
        auto_register_policy_transforms=True,
    )
    try:
        batches = [b.clone() for _, b in zip(range(3), collector, strict=False)]
    finally:
        collector.shutdown()
    padded = False
    for data in batches:
        assert data.batch_dims == 2 and data.shape[0] == trajs
        mask = data[keys.MASK]
        assert mask.dtype == torch.bool and mask.shape == data.shape and mask[:, 0].all()
        padded |= not bool(mask.all())
        assert data[keys.IS_INIT][:, 0].all() and torch.all(data[keys.BELIEF][:, 0] == 0)
        # recover the acting noise from the stored latents: eps = (z - loc) / scale (zero at padded steps)
        noise = {}
        for m in keys.MODALITIES:
            eps = (data[keys.latent(m)] - data[keys.posterior(m, "loc")]) / data[keys.posterior(m, "scale")]
            eps = torch.where(mask[..., None], eps, 0.0)
            noise[m] = torch.cat([eps, torch.zeros(trajs, 1, LATENT[m])], 1)
        with torch.no_grad():
            out = wm.eval()(data.clone(), noise=noise)
        torch.testing.assert_close(out[keys.HIDDEN][mask], data[keys.HIDDEN][mask], rtol=1e-4, atol=1e-4)
        torch.testing.assert_close(
            out[keys.posterior(keys.TOUCH, "loc")][mask], data[keys.posterior(keys.TOUCH, "loc")][mask]
        )
        for row in range(trajs):
            valid = mask[row]
            torch.testing.assert_close(
                out["next", keys.HIDDEN][row][valid][:-1], data[keys.HIDDEN][row][valid][1:], rtol=1e-4, atol=1e-4
            )
    if trajs > 1:
        assert padded, "the toy env's episodes have different lengths, so some rows must be padded"


def test_collection_is_seeded(agent):
    wm, actor, _ = agent
    runs = []
    for _ in range(2):
        torch.manual_seed(3)
        policy = make_acting_policy(CDDWorldModel(), make_actor())
        collector = Collector(
            ToyCDDEnv(seed=4), policy, frames_per_batch=8, total_frames=8, auto_register_policy_transforms=True
        )
        try:
            torch.manual_seed(5)
            runs.append(next(iter(collector)))
        finally:
            collector.shutdown()
    torch.testing.assert_close(runs[0][keys.ACTION], runs[1][keys.ACTION], rtol=0, atol=0)
    torch.testing.assert_close(runs[0][keys.HIDDEN], runs[1][keys.HIDDEN], rtol=0, atol=0)


def test_collector_with_the_cdd_env(agent):
    """The real environment (docs/keys.rst), two short episodes in one batch."""
    cdd_env = pytest.importorskip("torchrl_cdd.envs.cdd_env")
    wm, _, policy = agent
    env = cdd_env.CDDEnv(max_steps=3, seed=0)
    collector = Collector(env, policy, frames_per_batch=6, total_frames=6, auto_register_policy_transforms=True)
    try:
        data = next(iter(collector))
    finally:
        collector.shutdown()
    _check_episode_starts(data)
    # the lead's layout: one whole episode per batch, [1, T] with a mask, straight into the world model
    env = cdd_env.CDDEnv(max_steps=3, seed=1)
    collector = Collector(
        env,
        policy,
        frames_per_batch=3,
        total_frames=-1,
        trajs_per_batch=1,
        traj_format="padded",
        auto_register_policy_transforms=True,
    )
    try:
        episode = next(iter(collector))
    finally:
        collector.shutdown()
    assert episode.batch_dims == 2 and episode.shape[0] == 1 and keys.MASK in episode
    wm.train()
    out = wm(episode.clone())
    assert out["next", keys.HIDDEN].shape == (*episode.shape, 256)
    assert torch.isfinite(out["next", keys.kl(keys.VISION)]).all()


@pytest.mark.slow
def test_acting_step_survives_torch_compile(agent):
    import torch._inductor.config as inductor_config

    _, _, policy = agent
    td = _step_td((2,))
    with inductor_config.patch(fallback_random=True):
        compiled = torch.compile(policy)
        torch.manual_seed(0)
        eager = policy(td.clone())
        for _ in range(2):
            torch.manual_seed(0)
            out = compiled(td.clone())
    for key in [keys.HIDDEN, keys.ACTION, keys.posterior(keys.VISION, "loc"), ("next", keys.PREV_ACTION)]:
        torch.testing.assert_close(out[key], eager[key], rtol=1e-4, atol=1e-4)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_policy_on_cuda(agent):
    _, _, policy = agent
    policy = policy.cuda()
    out = policy(_step_td((2,)).cuda())
    assert out[keys.ACTION].is_cuda


@pytest.mark.slow
def test_a_compiled_policy_collects_the_eager_policys_episodes():
    """``make_collector(compile_policy=True)`` (``collector.compile_policy``): the same seed gives the eager
    policy's actions and latents to float rounding, the random draws included (inductor's ``fallback_random``)."""
    from torchrl_cdd.trainers import make_agent, make_collector, make_env_factory

    runs = []
    for compiled in (False, True):
        torch.manual_seed(0)
        agent = make_agent(fidelity="reference")
        collector = make_collector(
            make_env_factory(seed=0, fidelity="reference", max_steps=8),
            agent.policy,
            max_steps=8,
            compile_policy=compiled,
        )
        try:
            episodes = iter(collector)
            runs.append(torch.cat([next(episodes) for _ in range(3)]))
        finally:
            collector.shutdown()
    for key in (keys.ACTION, ("next", keys.BELIEF)):
        torch.testing.assert_close(runs[1][key], runs[0][key], rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="compile_policy must be True or False"):
        make_collector(make_env_factory(seed=0), agent.policy, compile_policy="yes")


def test_the_training_collector_acts_no_step_of_the_next_episode_before_handing_one_over(agent):
    """With one environment, ``make_collector`` hands each episode over the step it ends, including episodes
    that end early: the policy has then acted exactly the steps handed over, so every episode is acted from its
    first step by the weights of that moment (after the previous update), and no partial episode is left inside
    the collector, where no checkpoint could hold it."""
    from torchrl_cdd.trainers import make_collector

    _, _, policy = agent
    calls = {"n": 0}
    handle = policy.register_forward_pre_hook(lambda *_: calls.__setitem__("n", calls["n"] + 1))
    collector = make_collector(ToyCDDEnv(max_steps=6, seed=3), policy, max_steps=6)
    calls["n"] = 0  # the collector ran the policy once on a spec example to learn its outputs
    try:
        acted, lengths = 0, []
        for _, episode in zip(range(6), collector, strict=False):
            lengths.append(int(episode[keys.MASK].sum()))
            acted += lengths[-1]
            assert calls["n"] == acted, (calls["n"], lengths)
    finally:
        collector.shutdown()
        handle.remove()
    assert min(lengths) < 6  # episodes that ended before the step limit were among them
