"""Where an epoch's time goes at the paper's defaults: collection (environment against policy) and the update (world
model forward, backward and optimiser, curiosity, SAC), with the update's FLOPs set against this CPU's own matmul
rate (the rest is Python and per-op overhead).

One epoch is what :mod:`epoch_speed` times: one training episode through the TorchRL Collector, storing it, sampling
32 episodes and one update. Two passes over the same warm set-up:

1. ``--epochs`` epochs timed with ``time.perf_counter`` only (the wall times: collect, replay, update);
2. ``--profiled`` epochs under ``torch.profiler`` (with FLOP counting), whose ``record_function`` labels
   (``cdd/env_step``, ``cdd/policy``, ``torchrl_cdd.trainers.stepper.PROFILE_LABELS``) split collection and update.
   The profiler slows every op down, so the split is reported as shares, applied to pass 1's wall times.

    python benchmarks/epoch_profile.py --threads 2 --epochs 40 --profiled 10 [--precision fp32 bf16]
        [--compile-policy] [--cpu-time] [--json FILE]

With several ``--precision`` values each gets its own fresh set-up in the same process; pass 1 takes their epochs in
turn (A, B, A, B, ...), so that a slow spell of the machine falls on all of them alike, and the last lines give each
one's speed against the first. ``--compile-policy`` adds one more set-up: the first
precision with the acting step compiled (``collector.compile_policy``; it compiles during the warm-up). Its
``cdd/policy`` label is not recorded inside the compiled graph, so its policy time shows under "other".

The last two lines give the floor under the update: the self time of its matrix kernels (mm, addmm, bmm and the
convolutions, forward and backward) at the update's own shapes, which no removal of overhead goes below while the
arithmetic stays the same, and an epoch of nothing but the environment step and those kernels. ``--cpu-time``
times everything in the process's CPU seconds (one thread), which a busy machine's other processes do not inflate.

The matmul rate is a 1024 × 1024 fp32 ``torch.mm`` at the same thread count, the best this CPU does on one large
product; the update's achieved GFLOP/s over it is the share of the update that is arithmetic at that rate.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import torch
from _cli import apply_threads_and_seed, benchmark_parser, positive_int
from epoch_speed import CLOCK, build, one_epoch
from torch.profiler import ProfilerActivity, profile

from torchrl_cdd.bench import matmul_gflops
from torchrl_cdd.devices import device_argument
from torchrl_cdd.trainers.stepper import PROFILE_LABELS

COLLECTION_LABELS = {"environment step": "cdd/env_step", "policy": "cdd/policy"}
#: the update's matrix kernels: their own (self) time is the update's arithmetic at its shapes, the floor that no
#: removal of overhead goes below while the arithmetic stays the same
MATRIX_KERNELS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::mkldnn_convolution", "aten::convolution_backward")
UPDATE_LABELS = {name.replace("_", " "): label for name, label in PROFILE_LABELS.items()}


def time_interleaved(setups: list[tuple[Any, ...]], epochs: int) -> list[list[tuple[float, float, float, int]]]:
    """Pass 1: ``epochs`` epochs of each set-up, taken in turn (A, B, A, B, ...), so that the machine's slow spells
    fall on every set-up alike and their ratio holds even where their absolute times drift."""
    walls: list[list[tuple[float, float, float, int]]] = [[] for _ in setups]
    for _ in range(epochs):
        for i, (_, episodes, replay, stepper) in enumerate(setups):
            walls[i].append(one_epoch(episodes, replay, stepper))
    return walls


def profile_epochs(
    args: argparse.Namespace, setup: tuple[Any, ...], walls: list[tuple[float, float, float, int]], label: str
) -> dict[str, Any]:
    """Pass 2 (profiled shares, FLOPs) for one set-up, on top of its pass-1 wall times; shuts its collector."""
    collector, episodes, replay, stepper = setup
    collect, store, update = (statistics.median(w[i] for w in walls) for i in range(3))
    epoch = statistics.median(sum(w[:3]) for w in walls)

    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if args.device.startswith("cuda") else [])
    # the profiler's op times are wall times: the profiled epochs are timed in wall time too, so that each share is
    # a ratio of like to like (applied to pass 1's times, in either clock)
    clock, CLOCK[0] = CLOCK[0], time.perf_counter
    try:
        with profile(activities=activities, with_flops=True) as prof:
            prof_walls = [one_epoch(episodes, replay, stepper) for _ in range(args.profiled)]
    finally:
        CLOCK[0] = clock
    batch = replay.sample()
    with profile(activities=activities, with_flops=True) as update_prof:
        for _ in range(args.profiled):
            stepper.update(batch.clone())
    collector.shutdown()
    events = {e.key: e for e in prof.key_averages()}
    update_events = update_prof.key_averages()
    flops = sum(e.flops for e in update_events) / args.profiled
    self_total = sum(e.self_cpu_time_total for e in update_events)
    matrix = sum(e.self_cpu_time_total for e in update_events if e.key in MATRIX_KERNELS)

    def share(labels: dict[str, str], total: float) -> dict[str, float]:
        return {
            name: events[label].cpu_time_total / 1e6 / total if label in events else 0.0
            for name, label in labels.items()
        }

    return {
        "fidelity": args.fidelity,
        "precision": stepper.precision,
        "setup": label,
        "device": args.device,
        "threads": torch.get_num_threads(),
        "epochs": args.epochs,
        "epoch_s": epoch,
        "collect_s": collect,
        "replay_s": store,
        "update_s": update,
        "collect_shares": share(COLLECTION_LABELS, sum(w[0] for w in prof_walls)),
        "update_shares": share(UPDATE_LABELS, sum(w[2] for w in prof_walls)),
        "update_gflop": flops / 1e9,
        "update_gflops": flops / update / 1e9,
        "update_matrix_share": matrix / self_total if self_total else 0.0,
        "clock": "CPU seconds" if args.cpu_time else "wall seconds",
    }


def print_profile(r: dict[str, Any], peak: float) -> None:
    print(
        f"epoch_profile: fidelity={r['fidelity']}, {r['setup']}, device={r['device']}, "
        f"{r['threads']} thread(s), median of {r['epochs']} epochs, {r['clock']}"
    )
    epoch = r["epoch_s"]
    print(f"{'part':<42}{'s/epoch':>9}{'share':>8}")
    print(f"{'epoch':<42}{epoch:>9.3f}{1:>8.0%}")
    rows = {"collect": "collect_s", "replay (store + sample)": "replay_s", "update": "update_s"}
    for name, key in rows.items():
        value = r[key]
        print(f"{'  ' + name:<42}{value:>9.3f}{value / epoch:>8.0%}")
        parts = r["collect_shares"] if name == "collect" else r["update_shares"] if name == "update" else {}
        for part, fraction in parts.items():
            print(f"{'    ' + part:<42}{fraction * value:>9.3f}{fraction * value / epoch:>8.0%}")
        if parts:
            rest = max(0.0, 1 - sum(parts.values()))
            print(f"{'    other (TorchRL, tensordict, Python)':<42}{rest * value:>9.3f}{rest * value / epoch:>8.0%}")
    print(f"update FLOPs: {r['update_gflop']:.1f} GFLOP per update (torch.profiler's count: mm, addmm, conv, ...)")
    print(f"update rate: {r['update_gflops']:.1f} GFLOP/s; a 1024x1024 fp32 matmul here: {peak:.1f} GFLOP/s")
    print(f"share of the update at that matmul rate: {r['update_gflops'] / peak:.0%} (the rest: small ops, overhead)")
    matrix = r["update_matrix_share"] * r["update_s"]
    env = r["collect_shares"].get("environment step", 0.0) * r["collect_s"]
    print(
        f"the update's matrix kernels (mm, addmm, bmm, conv forward and backward) at its shapes: "
        f"{r['update_matrix_share']:.0%} of its self time, {matrix:.3f} s; the rest {r['update_s'] - matrix:.3f} s"
    )
    print(f"an epoch of nothing but the environment step and those kernels: {env + matrix:.3f} s (the floor)")


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--epochs", type=positive_int, default=40, help="epochs timed without the profiler")
    parser.add_argument("--profiled", type=positive_int, default=10, help="epochs under torch.profiler")
    parser.add_argument("--warmup", type=positive_int, default=32, help="untimed epochs that fill the replay first")
    parser.add_argument("--fidelity", choices=("reference", "improved"), default="reference")
    parser.add_argument(
        "--device", type=device_argument, default="cpu", help="where the networks, the replay and the updates run"
    )
    parser.add_argument(
        "--precision",
        nargs="+",
        choices=("fp32", "bf16"),
        default=["fp32"],
        help="the world model's forward; several are measured one after the other and compared",
    )
    parser.add_argument(
        "--compile-policy", action="store_true", help="also measure the first precision with the policy compiled"
    )
    parser.add_argument(
        "--cpu-time",
        action="store_true",
        help="time in the process's CPU seconds (one thread; what a busy machine's other processes do not inflate), "
        "the matmul rate too",
    )
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    apply_threads_and_seed(args)
    clock = time.process_time if args.cpu_time else time.perf_counter
    CLOCK[0] = clock

    choices = [(precision, False) for precision in args.precision]
    choices += [(args.precision[0], True)] if args.compile_policy else []
    setups = [
        build(args.seed, args.warmup, args.fidelity, args.device, precision, compiled)
        for precision, compiled in choices
    ]
    walls = time_interleaved(setups, args.epochs)
    labels = [precision + (", compiled policy" if compiled else "") for precision, compiled in choices]
    results = [profile_epochs(args, *item) for item in zip(setups, walls, labels, strict=True)]
    peak = matmul_gflops(args.device, clock=clock)
    for r in results:
        print_profile(r, peak)
        print()
    base = results[0]
    for r in results[1:]:
        print(
            f"{r['setup']} against {base['setup']}: epoch {base['epoch_s'] / r['epoch_s']:.2f}x faster, "
            f"collect {base['collect_s'] / r['collect_s']:.2f}x, update {base['update_s'] / r['update_s']:.2f}x"
        )
    if args.json is not None:
        args.json.write_text(json.dumps({"matmul_gflops": peak, "runs": results}, indent=1))


if __name__ == "__main__":
    main()
