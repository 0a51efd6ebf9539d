"""Issue 38, D5: what one update reads back to the host, and that the paths that read nothing give the same numbers.

On a GPU every read waits for the kernels queued before it. The modules read only where the read is free (the CPU)
and picks a faster path to the same numbers; elsewhere they take the path that reads nothing. ``reads_wait`` (the
benchmark's switch) counts on this CPU what an update reads where reads wait.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch
from _episodes import padded_episodes
from tensordict import TensorDict

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import host_reads  # noqa: E402

from torchrl_cdd.trainers import CDDOptimizationStepper, make_agent, make_losses, make_optimizers  # noqa: E402
from torchrl_cdd.trainers.metrics import LossLogger  # noqa: E402

#: dropout layers an update runs through (encoders and decoders of the world model), each reading its positions
#: twice on the CPU (off it, ``nn.Dropout`` reads nothing)
DROPOUT_CALLS = 6


def _by_file(reads: host_reads.HostReads) -> dict[tuple[str, str], int]:
    out: dict[tuple[str, str], int] = {}
    for (method, site), n in reads.sites.items():
        key = (method, site.rsplit(":", 1)[0])
        out[key] = out.get(key, 0) + n
    return out


@pytest.mark.parametrize(("fidelity", "distributions"), [("reference", 3), ("improved", 2)])
def test_where_reads_wait_an_update_reads_only_what_decides_a_value_or_a_shape(
    fidelity: str, distributions: int
) -> None:
    """One check of the batch; TorchRL's ``TanhNormal``, which reads its bounds each time one is built (2 reads; no
    argument or hook skips it); the CPU dropout's positions; in ``improved`` the valid frames' index of the encoders
    and of the decoders (their BatchNorm sees valid frames only, a shape the values decide). Nothing else: no
    masked mean, no padding shortcut, no restart frames."""
    reads = _by_file(host_reads.count_update_reads(fidelity, waiting=True))
    expected = {
        ("__bool__", "torchrl_cdd/trainers/stepper.py"): 1,
        ("__bool__", "torchrl/modules/distributions/continuous.py"): 2 * distributions,
        ("__bool__", "torchrl_cdd/modules/_utils.py"): DROPOUT_CALLS,
        ("boolean index", "torchrl_cdd/modules/_utils.py"): DROPOUT_CALLS,
    }
    if fidelity == "improved":
        expected[("nonzero", "torchrl_cdd/modules/world_model.py")] = 2
    assert reads == expected


def test_on_the_cpu_a_shortcut_reads_and_the_restarts_and_masked_means_read_nothing_more() -> None:
    """Where reads are free the world model reads whether every frame is valid (its shortcut); where the rows
    restart is not read (the world model passes frame 0), and a masked mean reads only its boolean index (an
    empty selection becomes 0 without a second read)."""
    reads = _by_file(host_reads.count_update_reads("reference"))
    assert reads[("__bool__", "torchrl_cdd/modules/world_model.py")] == 1
    assert not [key for key in reads if key[1] == "torchrl_cdd/modules/vrnn.py"]
    assert ("__bool__", "torchrl_cdd/tensor_ops.py") not in reads
    assert reads[("boolean index", "torchrl_cdd/tensor_ops.py")] == 6


def _three_updates(fidelity: str) -> tuple[list[torch.Tensor], list[TensorDict]]:
    torch.manual_seed(3)
    agent = make_agent(fidelity=fidelity)
    losses = make_losses(agent, fidelity=fidelity)
    stepper = CDDOptimizationStepper(losses, make_optimizers(losses), fidelity=fidelity, actor_delay=1)
    metrics = [stepper.update(padded_episodes(seed=s)) for s in (1, 2, 3)]
    params = [p.detach().clone() for p in [*agent.world_model.parameters(), *losses.sac.parameters()]]
    return params, metrics


@pytest.mark.parametrize("fidelity", ["reference", "improved"])
def test_the_paths_that_read_nothing_give_the_same_parameters(fidelity: str) -> None:
    """Three updates on padded batches (episodes of 5, 3 and 4 steps) with the CPU's shortcuts and without them: the
    same parameters, bit for bit; the logged masked means agree to float rounding (a sum over the mask, not the
    mean of the selection)."""
    free_params, free_metrics = _three_updates(fidelity)
    with host_reads.reads_wait():
        waiting_params, waiting_metrics = _three_updates(fidelity)
    assert len(free_params) == len(waiting_params)
    assert all(torch.equal(a, b) for a, b in zip(free_params, waiting_params, strict=True))
    for free, waiting in zip(free_metrics, waiting_metrics, strict=True):
        assert set(free.keys()) == set(waiting.keys())
        for key, value in free.items():
            torch.testing.assert_close(waiting[key], value, rtol=1e-5, atol=1e-7)


class _CountingReads:
    """Counts ``float()``/``bool()``/``item()`` on tensors while active."""

    def __enter__(self) -> _CountingReads:
        self.mode = host_reads.HostReads().__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.mode.__exit__(*exc)

    @property
    def count(self) -> int:
        return sum(self.mode.sites.values())


def test_the_metrics_stay_tensors_until_the_flush_and_average_as_python_floats(tmp_path: Path) -> None:
    """The log step adds each update's metrics without a read; the flush writes the same means as summing the values
    as Python floats (float32 → float64 is exact, each sum a float64 addition), and a checkpoint holds floats."""
    from torchrl_cdd.trainers.clocks import EpochCounter

    class Statistics:
        sweep_unlogged = False

        def summary(self) -> dict[str, float]:
            return {}

    written: dict[str, float] = {}

    class Results:
        def scalars(self, epoch: int, values: dict[str, float]) -> None:
            written.update(values)

    counter = EpochCounter(epochs=3)
    log = LossLogger(Results(), Statistics(), None)  # type: ignore[arg-type]
    g = torch.Generator().manual_seed(0)
    updates = [
        TensorDict({"loss_actor": torch.rand((), generator=g) * 7, "alpha": torch.rand((), generator=g)}, [])
        for _ in range(3)
    ]
    with _CountingReads() as reads:
        for metrics in updates:
            log.add(metrics)
    assert reads.count == 0
    assert log.state_dict()["sums"] == {k: sum(float(m[k]) for m in updates) for k in ("loss_actor", "alpha")}
    counter.epoch = 3
    log.flush(counter)
    assert written["loss/actor"] == sum(float(m["loss_actor"]) for m in updates) / 3
    assert written["train/alpha"] == sum(float(m["alpha"]) for m in updates) / 3
