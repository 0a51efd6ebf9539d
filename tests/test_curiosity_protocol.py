"""Issue 38, D4: a curiosity is a unit of change. The SAC loss and the optimisation stepper read a curiosity through
:class:`~torchrl_cdd.losses.Curiosity` only, so a module of one's own, with no η and no KL, replaces the
paper's KL curiosity in the update with no other change."""

from __future__ import annotations

import dataclasses

import torch
from _episodes import padded_episodes
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from torchrl_cdd import keys
from torchrl_cdd.losses import Curiosity, KLCuriosity
from torchrl_cdd.trainers import CDDOptimizationStepper, make_agent, make_losses, make_optimizers


class ProprioceptionNovelty(TensorDictModuleBase):
    """A toy curiosity: the squared change of proprioception over the transition, times ``scale``."""

    def __init__(self, scale: float) -> None:
        super().__init__()
        self.scale = scale
        self.intrinsic_reward_key = ("next", keys.INTRINSIC_REWARD)
        self.in_keys = [keys.PROPRIOCEPTION, ("next", keys.PROPRIOCEPTION)]
        self.out_keys = [self.intrinsic_reward_key, self.term_key("motion")]

    @property
    def terms(self) -> tuple[str, ...]:
        return ("motion",)

    def term_key(self, name: str) -> tuple[str, ...]:
        return ("next", "novelty", name)

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        change = tensordict.get(("next", keys.PROPRIOCEPTION)) - tensordict.get(keys.PROPRIOCEPTION)
        bonus = self.scale * change.pow(2).sum(-1, keepdim=True)
        tensordict.set(self.term_key("motion"), bonus)
        tensordict.set(self.intrinsic_reward_key, bonus)
        return tensordict


def _update_with(curiosity: Curiosity | None, fidelity: str = "improved"):
    torch.manual_seed(0)
    agent = make_agent(fidelity=fidelity)
    losses = make_losses(agent, fidelity=fidelity)
    if curiosity is not None:
        losses = dataclasses.replace(losses, curiosity=curiosity)
    stepper = CDDOptimizationStepper(losses, make_optimizers(losses), fidelity=fidelity)
    batch = padded_episodes()
    metrics = stepper.update(batch)
    return batch, metrics, losses


def test_the_paper_curiosity_and_a_toy_one_both_satisfy_the_protocol() -> None:
    assert isinstance(KLCuriosity("all"), Curiosity)
    assert isinstance(ProprioceptionNovelty(1.0), Curiosity)
    assert KLCuriosity("all").terms == (keys.VISION, keys.TOUCH, keys.PROPRIOCEPTION, keys.FEEDBACK)  # η > 0
    assert KLCuriosity("none").terms == ()


def test_a_curiosity_of_ones_own_drives_the_update_and_the_dashboard_with_no_other_change() -> None:
    """Its terms are logged under its own names (none of the KL's), and its bonus is the one the critics' target
    adds: the summed reward the target reads is the task's reward plus this bonus, and a larger bonus moves the
    critics differently."""
    batch, metrics, losses = _update_with(ProprioceptionNovelty(10.0))
    names = set(metrics.keys())
    assert "curiosity_motion" in names
    assert not [k for k in names if k.startswith("curiosity_") and k != "curiosity_motion"]
    bonus = batch.get(("next", "novelty", "motion"))
    reward = batch.get(("next", keys.REWARD))
    total = batch.get(("next", losses.sac.tensor_keys.reward))
    torch.testing.assert_close(total, reward + bonus)
    assert bonus.abs().sum() > 0
    mask = batch.get(keys.MASK)
    torch.testing.assert_close(metrics["intrinsic_reward"], bonus[mask].mean())

    critics = [p.detach().clone() for p in losses.sac.qvalue_network_params.values(True, True)]
    _, _, quiet = _update_with(ProprioceptionNovelty(0.0))
    quiet_critics = list(quiet.sac.qvalue_network_params.values(True, True))
    assert any(not torch.equal(a, b) for a, b in zip(critics, quiet_critics, strict=True))


def test_the_stepper_logs_the_kl_curiosity_of_each_modality_with_a_weight() -> None:
    _, metrics, _ = _update_with(None)
    logged = sorted(k for k in set(metrics.keys()) if k.startswith("curiosity_"))
    assert logged == sorted(f"curiosity_{m}" for m in (keys.VISION, keys.TOUCH, keys.PROPRIOCEPTION, keys.FEEDBACK))
