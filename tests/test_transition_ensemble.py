"""TransitionEnsemble and TransitionEnsembleLoss: an ensemble's disagreement as a novelty signal for KLCuriosity."""

from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import GymEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs
from torchrl.modules import MLP

from torchrl_cdd.losses import KLCuriosity, KLCuriosityTransform, TransitionEnsembleLoss
from torchrl_cdd.modules import TransitionEnsemble


def _region(n: int, generator: torch.Generator, low: float) -> TensorDict:
    """Transitions o_{t+1} = o_t + 0.1·a with o_t uniform in [low, low + 1] per dimension."""
    obs = torch.rand(n, 2, generator=generator) + low
    action = torch.rand(n, 1, generator=generator) * 2 - 1
    return TensorDict({"observation": obs, "action": action, "next": {"observation": obs + 0.1 * action}}, [n])


def _curiosity(model: TransitionEnsemble, **kwargs) -> KLCuriosity:
    return KLCuriosity({"state": 1.0}, kl_keys={"state": model.disagreement_key}, dkl_max=None, **kwargs)


def test_predictions_disagreement_and_the_key_the_curiosity_reads() -> None:
    torch.manual_seed(0)
    model = TransitionEnsemble(2, 1, num_members=4)
    td = model(_region(6, torch.Generator().manual_seed(0), 0.0))
    predictions = td["next", "ensemble", "state"]
    assert predictions.shape == (6, 4, 2) and predictions.requires_grad
    # each member's prediction is o_t + its own network's output
    one = MLP(in_features=3, out_features=2, num_cells=[64, 64])
    TensorDict.from_module(one).update(model.member_parameters[2]).to_module(one)
    torch.testing.assert_close(
        predictions[:, 2], td["observation"] + one(torch.cat([td["observation"], td["action"]], -1))
    )
    disagreement = td["next", "disagreement", "state"]
    assert disagreement.shape == (6, 1) and not disagreement.requires_grad
    expected = ((predictions - predictions.mean(-2, keepdim=True)) ** 2).mean((-2, -1)).unsqueeze(-1)
    torch.testing.assert_close(disagreement, expected.detach())
    bonus = _curiosity(model, total_reward_key=None)(td)["next", "intrinsic_reward"]
    torch.testing.assert_close(bonus, disagreement)
    # an unbatched transition (an env step) works as well
    single = model(_region(1, torch.Generator().manual_seed(1), 0.0)[0])
    assert single["next", "disagreement", "state"].shape == (1,)


def test_members_start_apart_seeded_and_parameters_are_exactly_theirs() -> None:
    torch.manual_seed(3)
    a = TransitionEnsemble(2, 1, num_members=3)
    torch.manual_seed(3)
    b = TransitionEnsemble(2, 1, num_members=3)
    one_member = sum(p.numel() for p in MLP(in_features=3, out_features=2, num_cells=[64, 64]).parameters())
    assert sum(p.numel() for p in a.parameters()) == 3 * one_member
    first = a.member_parameters["0", "weight"]
    assert first.shape[0] == 3 and not torch.allclose(first[0], first[1])
    for (_, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        torch.testing.assert_close(x, y)
    td = _region(5, torch.Generator().manual_seed(0), 0.0)
    restored = TransitionEnsemble(2, 1, num_members=3)
    restored.load_state_dict(a.state_dict())
    for other in (restored, copy.deepcopy(a)):
        torch.testing.assert_close(
            other(td.clone())["next", "disagreement", "state"], a(td.clone())["next", "disagreement", "state"]
        )


def test_trained_ensemble_disagrees_where_it_has_not_been() -> None:
    """Trained on one region, the members agree there and disagree in an unvisited region of the same smooth
    dynamics, where a single Gaussian model's KL barely rises (test_transition_model.py)."""
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    model = TransitionEnsemble(2, 1)
    loss = TransitionEnsembleLoss(model)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    first = None
    for _ in range(300):
        value = loss(_region(64, g, -1.0))["loss_prediction"]
        first = value.item() if first is None else first
        optimiser.zero_grad()
        value.backward()
        optimiser.step()
    assert value.item() < 0.1 * first
    with torch.no_grad():
        seen = model(_region(512, g, -1.0))["next", "disagreement", "state"].mean()
        unseen = model(_region(512, g, 1.0))["next", "disagreement", "state"].mean()
    assert unseen > 10 * seen, (unseen, seen)


def test_loss_is_the_members_summed_squared_error() -> None:
    torch.manual_seed(0)
    model = TransitionEnsemble(2, 1, num_members=3)
    td = _region(8, torch.Generator().manual_seed(0), 0.0)
    value = TransitionEnsembleLoss(model)(td)["loss_prediction"]
    predictions = model(td.clone())["next", "ensemble", "state"]
    expected = (predictions - td["next", "observation"].unsqueeze(1)).pow(2).sum((1, 2)).mean()
    torch.testing.assert_close(value, expected)
    value.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.parameters())


def test_in_an_env_pipeline_through_kl_curiosity_transform() -> None:
    torch.manual_seed(0)
    model = TransitionEnsemble(2, 1)
    transform = KLCuriosityTransform(
        {"state": 1.0}, world_model=model, kl_keys={"state": model.disagreement_key}, dkl_max=None
    )
    env = TransformedEnv(GymEnv("MountainCarContinuous-v0"), transform)
    check_env_specs(env, seed=0)
    env.set_seed(0)
    rollout = env.rollout(10, break_when_any_done=False)
    offline = model(rollout.exclude(("next", "intrinsic_reward"), ("next", "total_reward")))
    torch.testing.assert_close(rollout["next", "intrinsic_reward"], offline["next", "disagreement", "state"])
    assert ("next", "ensemble", "state") not in rollout.keys(True)
    assert (rollout["next", "intrinsic_reward"] > 0).all()


def test_bad_input_names_the_problem() -> None:
    model = TransitionEnsemble(2, 1)
    td = _region(4, torch.Generator().manual_seed(0), 0.0)
    with pytest.raises(ValueError, match="'action'.*last dimension of 1"):
        model(td.clone().set("action", torch.zeros(4, 2)))
    with pytest.raises(KeyError, match="observation"):
        model(td.exclude("observation"))
    with pytest.raises(ValueError, match="num_members must be an integer >= 2"):
        TransitionEnsemble(2, 1, num_members=1)
    with pytest.raises(ValueError, match="observation_dim"):
        TransitionEnsemble(0, 1)
