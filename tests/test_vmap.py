"""Stacked world models under ``torch.vmap``: N networks in one call give each network's own numbers.

This is the batched form a population of robots needs (parameters and BatchNorm buffers stacked with
``TensorDict.from_modules``, swapped into one template with ``to_module``): its outputs, losses, gradients and
BatchNorm running statistics must equal those of the networks run one by one.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import pytest
import torch
from _episodes import padded_episodes
from tensordict import TensorDict

from torchrl_cdd import keys
from torchrl_cdd.losses import FreeEnergyLoss
from torchrl_cdd.modules import CDDWorldModel
from torchrl_cdd.modules.vrnn import CORE_ORDER
from torchrl_cdd.tensor_ops import can_read_values, masked_mean

N = 3


def _models(fidelity: str = "reference") -> list[CDDWorldModel]:
    models = []
    for i in range(N):
        torch.manual_seed(10 + i)
        models.append(CDDWorldModel(dropout=0.0, fidelity=fidelity).train())
    return models


def _stacked(models: list[CDDWorldModel]) -> tuple[TensorDict, CDDWorldModel]:
    params = TensorDict.from_modules(*models, as_module=True)
    template = copy.deepcopy(models[0]).to("meta")
    return params, template


def _batches() -> list[TensorDict]:
    # different padding per network, so each one's BatchNorm statistics and masks differ
    return [padded_episodes(lengths, steps=5, seed=i) for i, lengths in enumerate([(5, 3, 4), (2, 5, 5), (5, 5, 1)])]


def _noise(model: CDDWorldModel, seed: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {m: torch.randn(3, 6, model.vrnn.latent_sizes[m], generator=g) for m in CORE_ORDER}


def _probe_loss(out: TensorDict) -> torch.Tensor:
    """A scalar that reaches every parameter: each modality's KL and prediction."""
    return sum(out.get(keys.kl(m)).sum() + out.get(keys.prediction(m)).pow(2).mean() for m in keys.MODALITIES)


def test_vmapped_world_models_equal_each_model_run_alone() -> None:
    singles = _models()
    params, template = _stacked(copy.deepcopy(singles))
    batches = _batches()
    noises = [_noise(singles[0], seed=i) for i in range(N)]

    expected, grads = [], []
    for model, batch, noise in zip(singles, batches, noises, strict=True):
        out = model(batch.clone(), noise=noise)
        grads.append(torch.autograd.grad(_probe_loss(out), list(model.parameters()), allow_unused=True))
        expected.append(out)

    def one(p: TensorDict, batch: TensorDict, noise: dict[str, torch.Tensor]) -> TensorDict:
        with p.to_module(template):
            return template(batch, noise=noise)

    stacked_batch = torch.stack([b.clone() for b in batches])
    stacked_noise = {m: torch.stack([n[m] for n in noises]) for m in CORE_ORDER}
    out = torch.vmap(one, in_dims=(0, 0, 0))(params, stacked_batch, stacked_noise)
    for i in range(N):
        for key in [keys.HIDDEN, ("next", keys.HIDDEN)] + [keys.kl(m) for m in keys.MODALITIES]:
            torch.testing.assert_close(out[i].get(key), expected[i].get(key), rtol=1e-5, atol=1e-6)
        for m in keys.MODALITIES:
            torch.testing.assert_close(
                out[i].get(keys.prediction(m)), expected[i].get(keys.prediction(m)), rtol=1e-5, atol=1e-6
            )
    # BatchNorm running statistics: each network's own, updated in place in the stack
    for name, buffer in params.items(True, True):
        if name[-1] in ("running_mean", "running_var"):
            for i in range(N):
                single = dict(singles[i].named_buffers())[".".join(name)]
                torch.testing.assert_close(buffer[i], single, rtol=1e-5, atol=1e-6)

    loss = sum(_probe_loss(out[i]) for i in range(N))
    flat = [p for _, p in params.items(True, True) if p.requires_grad]
    stacked_grads = torch.autograd.grad(loss, flat, allow_unused=True)
    names = [".".join(k) for k, p in params.items(True, True) if p.requires_grad]
    for i, model in enumerate(singles):
        by_name = dict(zip([n for n, _ in model.named_parameters()], grads[i], strict=True))
        for name, g in zip(names, stacked_grads, strict=True):
            if by_name[name] is None:
                assert g is None or g[i].abs().max() == 0
            else:
                torch.testing.assert_close(g[i], by_name[name], rtol=1e-4, atol=1e-6)


def test_free_energy_of_stacked_world_models_equals_each_models() -> None:
    """FreeEnergyLoss under vmap, as a population's update would run it (randomness "same": one ε for all, which a
    single model seeded alike draws too), equals each model's own loss and gradients."""
    singles = _models()
    params, template = _stacked(copy.deepcopy(singles))
    loss_template = FreeEnergyLoss(template)
    batches = _batches()

    expected = []
    for model, batch in zip(singles, batches, strict=True):
        torch.manual_seed(7)
        out = FreeEnergyLoss(model)(batch.clone())
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        expected.append((out, torch.autograd.grad(total, list(model.parameters()), allow_unused=True)))

    def one(p: TensorDict, batch: TensorDict) -> TensorDict:
        with p.to_module(template):
            return loss_template(batch)

    torch.manual_seed(7)
    out = torch.vmap(one, in_dims=(0, 0), randomness="same")(params, torch.stack([b.clone() for b in batches]))
    names = [".".join(k) for k, p in params.items(True, True) if p.requires_grad]
    flat = [p for _, p in params.items(True, True) if p.requires_grad]
    total = sum(v.sum() for k, v in out.items() if k.startswith("loss_"))
    stacked_grads = dict(zip(names, torch.autograd.grad(total, flat, allow_unused=True), strict=True))
    compared = 0
    for i, (single_out, single_grads) in enumerate(expected):
        for key, value in single_out.items():
            torch.testing.assert_close(out[key][i], value, rtol=1e-5, atol=1e-6)
        for (name, _), g in zip(singles[i].named_parameters(), single_grads, strict=True):
            if g is not None:
                torch.testing.assert_close(stacked_grads[name][i], g, rtol=1e-4, atol=1e-6)
                compared += 1
    assert compared >= N * 50  # every layer's weights and biases, not a handful


def test_improved_fidelity_is_refused_under_vmap() -> None:
    models = _models(fidelity="improved")
    params, template = _stacked(models)
    batch = torch.stack([padded_episodes() for _ in range(N)])

    def one(p: TensorDict, b: TensorDict) -> TensorDict:
        with p.to_module(template):
            return template(b)

    with pytest.raises(ValueError, match="fidelity='reference'"):
        torch.vmap(one, randomness="different")(params, batch)


def test_value_reads_are_skipped_only_inside_transforms() -> None:
    assert can_read_values(torch.ones(2, 3))
    seen = []
    torch.vmap(lambda x: seen.append(can_read_values(x)) or x)(torch.ones(2, 3))
    assert seen == [False]
    # the branch-free masked mean gives the boolean-indexed one's value
    value, mask = torch.rand(3, 4, 5), torch.rand(3, 4) > 0.3
    batched = torch.vmap(masked_mean)(value, mask)
    for i in range(3):
        torch.testing.assert_close(batched[i], masked_mean(value[i], mask[i]))
    assert torch.vmap(masked_mean)(value, torch.zeros(3, 4, dtype=torch.bool)).eq(0).all()


def test_asking_whether_values_can_be_read_reads_none() -> None:
    # the question is asked before every value check of an update; on a GPU a read there would wait for the device
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from host_reads import HostReads

    probe = torch.ones(2, 3)
    with HostReads() as reads:
        assert can_read_values(probe)
        torch.vmap(lambda x: x * can_read_values(x))(probe)
        bool(probe.any())  # a real read, counted
    assert [method for method, _ in reads.sites] == ["__bool__"], reads.sites
