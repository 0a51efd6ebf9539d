"""Does stacking N robots' world models under ``torch.vmap`` speed up their updates? (the case for a population)

A population of robots in one process would run its N world models as one network: parameters and BatchNorm
buffers stacked along a robot dimension (``TensorDict.from_modules``), swapped into one template with
``to_module``, the free energy (paper Eq. 1) computed under ``torch.vmap`` and one Adam stepping the stacked
parameters (Adam is elementwise, so that is N Adams). ``tests/test_vmap.py`` checks that this gives each robot's own
losses, gradients and BatchNorm statistics.

This script times that world-model update (``FreeEnergyLoss`` forward, backward, Adam step; about 90 % of an update,
see docs/training.rst) for N = 1, 2, 4, 8 robots, each with its own batch of 32 padded episodes × 30 steps,
against the same N updates run one after the other in the same process. The two are timed in turn (sequential,
stacked, sequential, ...) so that the machine's slow spells fall on both alike, and it prints the speed-up of the
stacked form, i.e. robot-updates per second stacked / sequential. At ``--threads 1`` the sequential loop's
robot-updates per second are those of one single-robot process per core, so the ratio is also the one against
separate processes.

Usage::

    python benchmarks/vmap_update_speed.py [--threads 1] [--robots 1 2 4 8] [--repeats 5] [--device cpu]
"""

from __future__ import annotations

import copy
import os
import time

import torch
from _cli import apply_threads_and_seed, benchmark_parser, positive_int
from model_speed import episode_batch
from tensordict import TensorDict

from torchrl_cdd.devices import device_argument
from torchrl_cdd.losses import FreeEnergyLoss
from torchrl_cdd.modules import CDDWorldModel


def _sum_losses(out: TensorDict) -> torch.Tensor:
    return sum(v.sum() for k, v in out.items() if k.startswith("loss_"))


class Sequential:
    """N world models, each with its own FreeEnergyLoss and Adam, updated one after the other."""

    def __init__(self, models: list[CDDWorldModel]) -> None:
        self.losses = [FreeEnergyLoss(m) for m in models]
        self.optimizers = [torch.optim.Adam(m.parameters(), lr=1e-3) for m in models]

    def update(self, batches: list[TensorDict]) -> None:
        for loss, opt, batch in zip(self.losses, self.optimizers, batches, strict=True):
            opt.zero_grad(set_to_none=True)
            _sum_losses(loss(batch.clone(False))).backward()
            opt.step()


class Stacked:
    """The same N world models stacked along a robot dimension, their free energy under ``torch.vmap``."""

    def __init__(self, models: list[CDDWorldModel]) -> None:
        self.params = TensorDict.from_modules(*models, as_module=True)
        template = copy.deepcopy(models[0]).to("meta")
        loss = FreeEnergyLoss(template)

        def one(params: TensorDict, batch: TensorDict) -> TensorDict:
            with params.to_module(template):
                return loss(batch)

        self._loss = torch.vmap(one, in_dims=(0, 0), randomness="different")
        self.optimizer = torch.optim.Adam([p for p in self.params.values(True, True) if p.requires_grad], lr=1e-3)

    def update(self, batch: TensorDict) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        _sum_losses(self._loss(self.params, batch.clone(False))).backward()
        self.optimizer.step()


def _batches(n: int, device: str) -> list[TensorDict]:
    out = []
    for i in range(n):
        g = torch.Generator().manual_seed(100 + i)
        lengths = torch.randint(10, 31, (32,), generator=g)
        out.append(episode_batch(32, 30, lengths=lengths, device=device))
    return out


def _time(update, batch: TensorDict | list[TensorDict], device: str) -> float:
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    update(batch)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return time.perf_counter() - t0


def main() -> None:
    parser = benchmark_parser(__doc__, threads=1)
    parser.add_argument("--robots", type=positive_int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--repeats", type=positive_int, default=5, help="timed updates per form and N")
    parser.add_argument("--device", type=device_argument, default="cpu")
    args = parser.parse_args()
    apply_threads_and_seed(args)
    load = os.getloadavg()
    print(
        f"world-model update (FreeEnergyLoss + Adam), 32 episodes x 30 steps per robot, {args.threads} thread(s), "
        f"{args.device}; load average {load[0]:.2f}"
    )
    print(
        "| robots | sequential s / update of all | stacked (vmap) s | robot-updates/s sequential | stacked | speed-up |"
    )
    print("|---|---|---|---|---|---|")
    for n in args.robots:
        models = [CDDWorldModel().to(args.device).train() for _ in range(n)]
        sequential = Sequential(models)
        stacked = Stacked([copy.deepcopy(m) for m in models])
        batches = _batches(n, args.device)
        batch = torch.stack(batches)
        times: dict[str, list[float]] = {"sequential": [], "stacked": []}
        for i in range(args.repeats + 1):  # the first round warms up
            t_seq = _time(sequential.update, batches, args.device)
            t_stk = _time(stacked.update, batch, args.device)
            if i:
                times["sequential"].append(t_seq)
                times["stacked"].append(t_stk)
        s, v = min(times["sequential"]), min(times["stacked"])
        print(f"| {n} | {s:.3f} | {v:.3f} | {n / s:.2f} | {n / v:.2f} | {s / v:.2f}x |", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f} (min over {args.repeats} timed rounds of each form)")


if __name__ == "__main__":
    main()
