"""The lean acting step: the full policy's numbers for one robot and one step, and its refusals."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules.utils import get_env_transforms_from_module

from torchrl_cdd import keys
from torchrl_cdd.modules import LeanActingStep
from torchrl_cdd.trainers import make_agent, make_collector, make_env

FIDELITIES = ("reference", "improved")


def _episode(policy, fidelity: str, mode: ExplorationType, seed: int = 3):
    env = TransformedEnv(make_env(seed=seed, fidelity=fidelity), get_env_transforms_from_module(policy))
    torch.manual_seed(1)
    try:
        with torch.no_grad(), set_exploration_type(mode):
            return env.rollout(30, policy, break_when_any_done=False)
    finally:
        env.close()


@pytest.mark.parametrize("mode", [ExplorationType.RANDOM, ExplorationType.DETERMINISTIC])
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_a_whole_episode_acts_as_the_full_policy(fidelity: str, mode: ExplorationType) -> None:
    torch.manual_seed(0)
    agent = make_agent(fidelity=fidelity)
    # the world model after some training: BatchNorm statistics away from their initial values
    for module in agent.world_model.modules():
        if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
    full = _episode(agent.policy, fidelity, mode)
    lean = _episode(LeanActingStep(agent.world_model, agent.actor), fidelity, mode)
    assert full.shape == lean.shape == torch.Size([30])
    for key in (keys.ACTION, keys.HIDDEN, ("next", keys.BELIEF), ("next", keys.PREV_ACTION), ("next", keys.VISION)):
        torch.testing.assert_close(lean.get(key), full.get(key), rtol=0, atol=1e-6, msg=str(key))
    torch.testing.assert_close(lean.get("action_log_prob"), full.get("action_log_prob"), rtol=1e-6, atol=1e-5)
    if mode is ExplorationType.RANDOM:
        assert not torch.allclose(lean.get(keys.ACTION)[1:], lean.get(keys.ACTION)[:-1])  # it does sample


def test_it_collects_whole_episodes_through_the_collector() -> None:
    agent = make_agent(fidelity="improved")
    collector = make_collector(make_env(seed=0, fidelity="improved"), LeanActingStep(agent.world_model, agent.actor))
    try:
        batch = next(iter(collector))
    finally:
        collector.shutdown()
    assert batch.batch_size[0] == 1 and batch.get(("collector", "mask")).any()
    first = batch.get(keys.BELIEF)[0, 0]
    assert torch.equal(first, torch.zeros_like(first))  # primed at the reset
    torch.testing.assert_close(batch.get(keys.BELIEF)[0, 1], batch.get(("next", keys.BELIEF))[0, 0])


def test_bad_input_and_misuse_are_refused_naming_the_problem() -> None:
    agent = make_agent(fidelity="improved")
    lean = LeanActingStep(agent.world_model, agent.actor)
    env = TransformedEnv(make_env(seed=0, fidelity="improved"), get_env_transforms_from_module(lean))
    td = env.reset()
    env.close()
    with pytest.raises(ValueError, match="one environment"):
        lean(td.unsqueeze(0))
    bad = td.clone()
    bad.set(keys.TOUCH, torch.zeros(15))
    with pytest.raises(ValueError, match="'touch' must be a float tensor of shape \\(16,\\)"):
        lean(bad)
    bad = td.clone()
    bad.get(keys.VISION)[0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="vision holds NaN"):
        lean(bad)
    agent.world_model.train()
    with pytest.raises(RuntimeError, match="eval mode"):
        lean(td.clone())
    with pytest.raises(TypeError, match="make_actor"):
        LeanActingStep(agent.world_model, agent.world_model)


@pytest.mark.slow
def test_the_compiled_step_draws_the_same_actions() -> None:
    agent = make_agent(fidelity="improved")
    eager = _episode(LeanActingStep(agent.world_model, agent.actor), "improved", ExplorationType.RANDOM)
    compiled = _episode(
        LeanActingStep(agent.world_model, agent.actor, compile=True), "improved", ExplorationType.RANDOM
    )
    torch.testing.assert_close(compiled.get(keys.ACTION), eager.get(keys.ACTION), rtol=0, atol=1e-5)
