"""Seconds per training epoch at the paper's defaults, split into collect, replay sample and update, plus peak memory.

One epoch = one training episode through the TorchRL Collector + storing it + sampling 32 episodes + one update
(free energy, critics, soft update, actor and α every 2nd update). The replay is pre-filled with 32 episodes so
every update sees a full batch of 32 × 30 steps, as in the bulk of a run.

    python benchmarks/epoch_speed.py --epochs 40 --threads 2

``--against <git-ref>`` times this checkout against another commit on the same machine: it checks the commit out
in a temporary ``git worktree``, then runs a fresh worker process per side and round, alternating (A B A B, at
least 3 rounds), each timing ``--epochs`` epochs at ``--threads`` threads (default 1 there) with the same code (this
file's worker, on each side's package). It prints each side's median CPU seconds (the process's CPU time, which
other processes on a busy machine do not add to) of the epoch and its collect, policy and update parts, the
update's GFLOP/s against this CPU's 1024² matmul rate, and last the ratio::

    python benchmarks/epoch_speed.py --against 343956d --epochs 30 --rounds 3
    ...
    speed-up vs 343956d: 1.23

The policy time is the time spent inside the collector's policy (the lean acting step where the side has one).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import torch
from _cli import CHECKOUT, apply_threads_and_seed, benchmark_parser, positive_int, worktree_of
from tensordict.nn import TensorDictModuleBase

from torchrl_cdd.trainers import (
    CDDOptimizationStepper,
    make_agent,
    make_collector,
    make_env_factory,
    make_losses,
    make_optimizers,
    make_replay_buffer,
)

#: the clock of :func:`one_epoch` and :class:`TimedPolicy`: wall time, or (``--against``) the process's CPU time,
#: which a busy machine's other processes do not inflate
CLOCK = [time.perf_counter]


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
    collector = make_collector(factory, training_policy(agent), device=device, compile_policy=compile_policy)
    replay = make_replay_buffer(seed=seed, device=device)
    episodes = iter(collector)
    for _ in range(warmup):
        replay.extend(next(episodes))
    stepper.update(replay.sample())
    return collector, episodes, replay, stepper


def training_policy(agent: Any) -> torch.nn.Module:
    """The policy a training run's collector acts with: the lean acting step where the package has one (a commit
    from before it: the full policy)."""
    try:
        from torchrl_cdd.modules import LeanActingStep
    except ImportError:
        return agent.policy
    return LeanActingStep(agent.world_model, agent.actor)


class TimedPolicy(TensorDictModuleBase):
    """Wraps the collector's policy and adds up the seconds spent in it (its primers are found through it)."""

    def __init__(self, policy: torch.nn.Module) -> None:
        super().__init__()
        self.policy = policy
        self.in_keys, self.out_keys = policy.in_keys, policy.out_keys
        self.seconds = 0.0

    def forward(self, tensordict: Any) -> Any:
        t0 = CLOCK[0]()
        out = self.policy(tensordict)
        self.seconds += CLOCK[0]() - t0
        return out


def one_epoch(episodes: Iterator[Any], replay: Any, stepper: CDDOptimizationStepper) -> tuple[float, float, float, int]:
    """One epoch: seconds collecting, storing + sampling, updating, and the episode's steps."""
    clock = CLOCK[0]
    t0 = clock()
    episode = next(episodes)
    t1 = clock()
    replay.extend(episode)
    batch = replay.sample()
    t2 = clock()
    stepper.update(batch)
    if torch.cuda.is_available():
        torch.cuda.synchronize()  # the update's kernels are done before the clock stops
    t3 = clock()
    return t1 - t0, t2 - t1, t3 - t2, int(episode["collector", "mask"].sum())


def worker(args: argparse.Namespace) -> dict[str, float]:
    """Time ``args.epochs`` epochs of the package on ``sys.path`` (one side of ``--against``); medians in seconds."""
    from torch.profiler import ProfilerActivity, profile

    agent = make_agent(fidelity=args.fidelity)
    losses = make_losses(agent, fidelity=args.fidelity)
    stepper = CDDOptimizationStepper(losses, make_optimizers(losses), fidelity=args.fidelity)
    policy = TimedPolicy(training_policy(agent))
    collector = make_collector(make_env_factory(seed=args.seed, fidelity=args.fidelity), policy)
    replay = make_replay_buffer(seed=args.seed)
    episodes = iter(collector)
    for _ in range(args.warmup):
        replay.extend(next(episodes))
    stepper.update(replay.sample())
    rows = []
    for _ in range(args.epochs):
        before = policy.seconds
        collect, sample, update, steps = one_epoch(episodes, replay, stepper)
        rows.append((collect, policy.seconds - before, update, collect + sample + update))
    with profile(activities=[ProfilerActivity.CPU], with_flops=True) as prof:
        stepper.update(replay.sample())
    collector.shutdown()
    med = statistics.median
    return {
        "collect_s": med(r[0] for r in rows),
        "policy_s": med(r[1] for r in rows),
        "update_s": med(r[2] for r in rows),
        "epoch_s": med(r[3] for r in rows),
        "update_gflop": sum(e.flops for e in prof.key_averages()) / 1e9,
    }


def against(args: argparse.Namespace) -> None:
    """This checkout (B) against ``args.against`` (A), alternating fresh worker processes (module docstring)."""
    with worktree_of(args.against) as tree:
        sides = {"A": tree, "B": CHECKOUT}
        results: dict[str, list[dict[str, float]]] = {"A": [], "B": []}
        for r in range(args.rounds):
            for side in ("A", "B"):
                command = [
                    sys.executable,
                    __file__,
                    "--worker",
                    "--epochs",
                    str(args.epochs),
                    "--warmup",
                    str(args.warmup),
                    "--threads",
                    str(args.threads),
                    "--seed",
                    str(args.seed),
                    "--fidelity",
                    args.fidelity,
                ]
                env = {**os.environ, "PYTHONPATH": str(sides[side]), "OMP_NUM_THREADS": str(args.threads)}
                done = subprocess.run(command, env=env, check=True, capture_output=True, text=True)
                result = json.loads(done.stdout.strip().splitlines()[-1])
                results[side].append(result)
                print(f"round {r + 1} {side}: epoch {result['epoch_s']:.3f} s", flush=True)
    from torchrl_cdd.bench import matmul_gflops

    torch.set_num_threads(args.threads)
    # per CPU second, as the sides' update rates are (on one thread; the process's CPU time, like theirs)
    peak = matmul_gflops(clock=time.process_time)
    med = statistics.median
    summary = {side: {k: med(r[k] for r in rs) for k in rs[0]} for side, rs in results.items()}
    names = {"A": args.against, "B": "this checkout"}
    print(
        f"{args.rounds} rounds A B, {args.epochs} epochs each, {args.threads} thread(s), fidelity={args.fidelity};"
        f" 1024x1024 fp32 matmul here: {peak:.1f} GFLOP/s per CPU second; {os.cpu_count()} cores"
    )
    for side, m in summary.items():
        print(
            f"{side} ({names[side]}): epoch {m['epoch_s']:.3f} s, collect {m['collect_s']:.3f} s (policy "
            f"{m['policy_s']:.3f} s), update {m['update_s']:.3f} s at {m['update_gflop'] / m['update_s']:.1f} GFLOP/s "
            f"({m['update_gflop'] / m['update_s'] / peak:.0%} of the matmul rate)"
        )
    print(f"speed-up vs {args.against}: {summary['A']['epoch_s'] / summary['B']['epoch_s']:.2f}")


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--epochs", type=positive_int, default=40, help="timed epochs")
    parser.add_argument("--warmup", type=positive_int, default=32, help="untimed epochs that fill the replay first")
    parser.add_argument("--against", default=None, help="a git ref to time this checkout against (A B A B)")
    parser.add_argument("--rounds", type=positive_int, default=3, help="with --against: rounds of A B (>= 3)")
    parser.add_argument("--fidelity", choices=("reference", "improved"), default="reference")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.against is not None and args.rounds < 3:
        parser.error("--rounds must be at least 3 with --against")
    if args.worker:
        CLOCK[0] = time.process_time
        apply_threads_and_seed(args)
        print(json.dumps(worker(args)))
        return
    if args.against is not None:
        if "--threads" not in sys.argv:
            args.threads = 1
        against(args)
        return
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
    print(f"epoch    median {med(total):.3f} s  mean {statistics.mean(total):.3f} s")
    print(f"peak RSS {peak_gb:.2f} GiB")
    print(f"60,000 epochs at this speed: {60_000 * med(total) / 3600:.1f} h")


if __name__ == "__main__":
    main()
