"""Seconds per training epoch at the paper's defaults, split into collect, replay sample and update, plus peak memory.

One epoch = one training episode through the TorchRL Collector + storing it + sampling 32 episodes + one update
(free energy, critics, soft update, actor and α every 2nd update). The replay is pre-filled with 32 episodes so
every update sees a full batch of 32 × 30 steps, as in the bulk of a run.

    python benchmarks/epoch_speed.py --epochs 40 --threads 2

Target on a 2-core CPU: <= 0.4 s per epoch (the reference implementation: median 1.95 s, peak memory 1.1 GB).
"""

from __future__ import annotations

import resource
import statistics
import time
from collections.abc import Iterator
from typing import Any

import torch
from _cli import apply_threads_and_seed, benchmark_parser, positive_int

from torchrl_cdd.trainers import (
    CDDOptimizationStepper,
    make_agent,
    make_collector,
    make_env_factory,
    make_losses,
    make_optimizers,
    make_replay_buffer,
)

REFERENCE_EPOCH_S = 1.95
REFERENCE_PEAK_GB = 1.1


def build(
    seed: int,
    warmup: int,
    fidelity: str = "reference",
    device: str = "cpu",
    precision: str = "fp32",
    compile_policy: bool = False,
) -> tuple[Any, Iterator[Any], Any, CDDOptimizationStepper]:
    """The paper's agent, its collector (and its episode iterator), a replay pre-filled with ``warmup`` episodes and
    the stepper, after one untimed update (first-call allocations); networks, replay and updates on ``device``,
    as a training run places them (the arena itself always runs on the CPU). With ``compile_policy`` the collector
    compiles the acting step (``torch.compile``) during the warm-up episodes."""
    agent = make_agent(fidelity=fidelity, device=device)
    losses = make_losses(agent, fidelity=fidelity)
    stepper = CDDOptimizationStepper(losses, make_optimizers(losses), fidelity=fidelity, precision=precision)
    factory = make_env_factory(seed=seed, fidelity=fidelity, device=device)
    collector = make_collector(factory, agent.policy, device=device, compile_policy=compile_policy)
    replay = make_replay_buffer(seed=seed, device=device)
    episodes = iter(collector)
    for _ in range(warmup):
        replay.extend(next(episodes))
    stepper.update(replay.sample())
    return collector, episodes, replay, stepper


def one_epoch(episodes: Iterator[Any], replay: Any, stepper: CDDOptimizationStepper) -> tuple[float, float, float, int]:
    """One epoch: seconds collecting, storing + sampling, updating, and the episode's steps."""
    t0 = time.perf_counter()
    episode = next(episodes)
    t1 = time.perf_counter()
    replay.extend(episode)
    batch = replay.sample()
    t2 = time.perf_counter()
    stepper.update(batch)
    if torch.cuda.is_available():
        torch.cuda.synchronize()  # the update's kernels are done before the clock stops
    t3 = time.perf_counter()
    return t1 - t0, t2 - t1, t3 - t2, int(episode["collector", "mask"].sum())


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--epochs", type=positive_int, default=40, help="timed epochs")
    parser.add_argument("--warmup", type=positive_int, default=32, help="untimed epochs that fill the replay first")
    args = parser.parse_args()
    apply_threads_and_seed(args)

    collector, episodes, replay, stepper = build(args.seed, args.warmup)
    walls = [one_epoch(episodes, replay, stepper) for _ in range(args.epochs)]
    collector.shutdown()
    collect, sample, update, steps = ([w[i] for w in walls] for i in range(4))
    steps = sum(steps)

    total = [a + b + c for a, b, c in zip(collect, sample, update, strict=True)]
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    med = statistics.median
    batch_shape = tuple(replay.sample().batch_size)
    print(f"epochs timed: {args.epochs} (batch {batch_shape}, torch threads {args.threads})")
    print(f"collect  median {med(collect):.3f} s/epoch  ({steps / sum(collect):.0f} env steps/s incl. the policy)")
    print(f"sample   median {med(sample):.4f} s/epoch")
    print(f"update   median {med(update):.3f} s/epoch")
    print(f"epoch    median {med(total):.3f} s  mean {statistics.mean(total):.3f} s  (target 0.4 s)")
    print(f"ratio to the reference's {REFERENCE_EPOCH_S} s/epoch: {REFERENCE_EPOCH_S / med(total):.2f}x faster")
    print(f"peak RSS {peak_gb:.2f} GB (reference {REFERENCE_PEAK_GB} GB)")
    print(f"60,000 epochs at this speed: {60_000 * med(total) / 3600:.1f} h")


if __name__ == "__main__":
    main()
