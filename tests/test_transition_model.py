"""GaussianTransitionModel and TransitionELBOLoss: the one-latent world model whose KL is curiosity in other agents."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from torchrl_cdd.losses import KLCuriosity, TransitionELBOLoss, gaussian_kl
from torchrl_cdd.modules import GaussianTransitionModel


def _transitions(n: int, generator: torch.Generator, surprise: float = 0.0) -> TensorDict:
    """o_{t+1} = o_t + 0.1·a (the familiar dynamics), plus ``surprise`` where the world does something new."""
    obs = torch.rand(n, 2, generator=generator) * 2 - 1
    action = torch.rand(n, 1, generator=generator) * 2 - 1
    next_obs = obs + 0.1 * action + surprise
    return TensorDict({"observation": obs, "action": action, "next": {"observation": next_obs}}, [n])


def test_keys_shapes_and_the_keys_kl_curiosity_reads() -> None:
    model = GaussianTransitionModel(2, 1, latent_dim=3)
    td = model(_transitions(5, torch.Generator().manual_seed(0)))
    for kind in ("prior", "posterior"):
        assert td["next", kind, "state", "loc"].shape == (5, 3)
        assert (td["next", kind, "state", "scale"] > 0).all()
    assert td["next", "prediction", "state"].shape == (5, 2)
    bonus = KLCuriosity({"state": 1.0}, source="gaussian", total_reward_key=None)(td)["next", "intrinsic_reward"]
    expected = gaussian_kl(*(td["next", k, "state", p] for k in ("posterior", "prior") for p in ("loc", "scale")))
    torch.testing.assert_close(bonus, expected.clamp(0, 1))


def test_bad_input_names_the_key() -> None:
    model = GaussianTransitionModel(2, 1)
    td = _transitions(4, torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="'action'.*last dimension of 1"):
        model(td.set("action", torch.zeros(4, 2)))
    with pytest.raises(ValueError, match="float"):
        model(td.set("action", torch.zeros(4, 1, dtype=torch.long)))
    with pytest.raises(KeyError, match="observation"):
        model(td.exclude("observation"))
    with pytest.raises(ValueError, match="latent_dim"):
        GaussianTransitionModel(2, 1, latent_dim=0)
    with pytest.raises(ValueError, match="decoder_std"):
        TransitionELBOLoss(model, decoder_std=0.0)


def test_trained_model_flags_new_transitions_with_a_larger_kl() -> None:
    """After training on the familiar dynamics, the KL (the curiosity) of unexpected transitions is far larger."""
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    model = GaussianTransitionModel(2, 1)
    loss = TransitionELBOLoss(model)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    first = None
    for _ in range(400):
        terms = loss(_transitions(128, g))
        total = terms["loss_reconstruction"] + terms["loss_kl"]
        first = total.item() if first is None else first
        optimiser.zero_grad()
        total.backward()
        optimiser.step()
    assert total.item() < 0.2 * first
    with torch.no_grad():
        familiar = model(_transitions(256, g))
        new = model(_transitions(256, g, surprise=0.3))

    def kl(td: TensorDict) -> torch.Tensor:
        return gaussian_kl(*(td["next", k, "state", p] for k in ("posterior", "prior") for p in ("loc", "scale")))

    assert kl(new).mean() > 5 * kl(familiar).mean()


def test_fourier_features_keep_unvisited_states_novel() -> None:
    """Trained on one half of the state space, the plain model extrapolates the smooth dynamics into the other half
    (its KL barely rises there); with short-wavelength Fourier features the unvisited half keeps a far larger KL."""

    def region(n: int, generator: torch.Generator, low: float) -> TensorDict:
        td = _transitions(n, generator)
        td["observation"] = td["observation"] / 2 + low + 0.5  # [low, low + 1] per dimension
        td["next", "observation"] = td["observation"] + 0.1 * td["action"]
        return td

    def kl(model: GaussianTransitionModel, td: TensorDict) -> torch.Tensor:
        with torch.no_grad():
            out = model(td.clone())
        return gaussian_kl(*(out["next", k, "state", p] for k in ("posterior", "prior") for p in ("loc", "scale")))

    ratios = {}
    for features in (0, 128):
        torch.manual_seed(0)
        g = torch.Generator().manual_seed(1)
        model = GaussianTransitionModel(2, 1, fourier_features=features)
        loss = TransitionELBOLoss(model)
        optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
        for _ in range(300):
            terms = loss(region(64, g, -1.0))
            optimiser.zero_grad()
            (terms["loss_reconstruction"] + terms["loss_kl"]).backward()
            optimiser.step()
        ratios[features] = (kl(model, region(512, g, 0.0)).mean() / kl(model, region(512, g, -1.0)).mean()).item()
    assert ratios[128] > 3 * ratios[0], ratios
    with pytest.raises(ValueError, match="fourier_features"):
        GaussianTransitionModel(2, 1, fourier_features=3)


def test_state_only_fourier_features_flag_new_states_but_not_new_actions() -> None:
    """Trained where the policy only ever took small actions, features of (o_t, a_t) make a large action in a familiar
    state novel, which pays a curious policy for acting at random; features of o_t alone do not, and still flag
    unvisited states."""

    def batch(n: int, generator: torch.Generator, low: float, actions: tuple[float, float]) -> TensorDict:
        observation = torch.rand(n, 2, generator=generator) + low  # [low, low + 1] per dimension
        action = torch.rand(n, 1, generator=generator) * (actions[1] - actions[0]) + actions[0]
        return TensorDict(
            {"observation": observation, "action": action, "next": {"observation": observation + 0.1 * action}}, [n]
        )

    def kl(model: GaussianTransitionModel, td: TensorDict) -> float:
        with torch.no_grad():
            out = model(td.clone())
        keys = [("next", k, "state", p) for k in ("posterior", "prior") for p in ("loc", "scale")]
        return gaussian_kl(*(out[key] for key in keys)).mean().item()

    new_action, new_state = {}, {}
    for fourier_action in (True, False):
        torch.manual_seed(0)
        g = torch.Generator().manual_seed(1)
        model = GaussianTransitionModel(2, 1, fourier_features=128, fourier_action=fourier_action)
        loss = TransitionELBOLoss(model)
        optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
        for _ in range(300):
            terms = loss(batch(64, g, -1.0, (-0.2, 0.2)))
            optimiser.zero_grad()
            (terms["loss_reconstruction"] + terms["loss_kl"]).backward()
            optimiser.step()
        familiar = kl(model, batch(512, g, -1.0, (-0.2, 0.2)))
        new_action[fourier_action] = kl(model, batch(512, g, -1.0, (0.6, 1.0))) / familiar
        new_state[fourier_action] = kl(model, batch(512, g, 0.0, (-0.2, 0.2))) / familiar
    assert new_action[True] > 2.0 and new_action[False] < 1.3, new_action  # measured: 2.8 and 0.98
    assert new_state[False] > 3.0, new_state  # measured: 31
    assert GaussianTransitionModel(2, 1, fourier_features=8, fourier_action=False).fourier_matrix.shape == (2, 4)
    with pytest.raises(ValueError, match="fourier_action"):
        GaussianTransitionModel(2, 1, fourier_features=8, fourier_action="no")
