"""Where an epoch's time goes at the paper's defaults: collection (environment against policy) and the update (world
model forward, backward and optimiser, curiosity, SAC), with the update's FLOPs set against this CPU's own matmul
rate (the rest is Python and per-op overhead).

One epoch is what :mod:`epoch_speed` times: one training episode through the TorchRL Collector, storing it, sampling
32 episodes and one update. Two passes over the same warm set-up:

1. ``--epochs`` epochs timed with ``time.perf_counter`` only (the wall times: collect, replay, update);
2. ``--profiled`` epochs under ``torch.profiler`` (with FLOP counting), whose ``record_function`` labels
   (``cdd/env_step``, ``cdd/policy``, ``torchrl_cdd.trainers.stepper.PROFILE_LABELS``) split collection and update.
   The profiler slows every op down, so the split is reported as shares, applied to pass 1's wall times.

    python benchmarks/epoch_profile.py --threads 2 --epochs 40 --profiled 10 [--fidelity reference] [--json FILE]

The matmul rate is a 1024 × 1024 fp32 ``torch.mm`` at the same thread count, the best this CPU does on one large
product; the update's achieved GFLOP/s over it is the share of the update that is arithmetic at that rate.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import torch
from _cli import apply_threads_and_seed, benchmark_parser, positive_int
from epoch_speed import build, one_epoch
from torch.profiler import ProfilerActivity, profile

from torchrl_cdd.trainers.stepper import PROFILE_LABELS

COLLECTION_LABELS = {"environment step": "cdd/env_step", "policy": "cdd/policy"}
UPDATE_LABELS = {name.replace("_", " "): label for name, label in PROFILE_LABELS.items()}


def matmul_gflops(device: str = "cpu", size: int = 1024, repeats: int = 20) -> float:
    """The best of ``repeats`` fp32 ``size``² products on ``device`` (at the current thread count), in GFLOP/s."""
    a, b = torch.randn(size, size, device=device), torch.randn(size, size, device=device)
    cuda = torch.device(device).type == "cuda"
    torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        if cuda:
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        torch.mm(a, b)
        if cuda:
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t0)
    return 2 * size**3 / best / 1e9


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--epochs", type=positive_int, default=40, help="epochs timed without the profiler")
    parser.add_argument("--profiled", type=positive_int, default=10, help="epochs under torch.profiler")
    parser.add_argument("--warmup", type=positive_int, default=32, help="untimed epochs that fill the replay first")
    parser.add_argument("--fidelity", choices=("reference", "improved"), default="reference")
    parser.add_argument("--device", default="cpu", help="where the networks, the replay and the updates run")
    parser.add_argument("--precision", choices=("fp32", "bf16"), default="fp32", help="the world model's forward")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    apply_threads_and_seed(args)
    threads = torch.get_num_threads()

    collector, episodes, replay, stepper = build(args.seed, args.warmup, args.fidelity, args.device, args.precision)
    walls = [one_epoch(episodes, replay, stepper) for _ in range(args.epochs)]
    collect, store, update = (statistics.median(w[i] for w in walls) for i in range(3))
    epoch = statistics.median(sum(w[:3]) for w in walls)

    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if args.device.startswith("cuda") else [])
    with profile(activities=activities, with_flops=True) as prof:
        prof_walls = [one_epoch(episodes, replay, stepper) for _ in range(args.profiled)]
    batch = replay.sample()
    with profile(activities=activities, with_flops=True) as update_prof:
        for _ in range(args.profiled):
            stepper.update(batch.clone())
    collector.shutdown()
    events = {e.key: e for e in prof.key_averages()}
    flops_per_epoch = sum(e.flops for e in update_prof.key_averages()) / args.profiled

    def share(labels: dict[str, str], total: float) -> dict[str, float]:
        return {
            name: events[label].cpu_time_total / 1e6 / total if label in events else 0.0
            for name, label in labels.items()
        }

    prof_collect = sum(w[0] for w in prof_walls)
    prof_update = sum(w[2] for w in prof_walls)
    collection = share(COLLECTION_LABELS, prof_collect)
    updating = share(UPDATE_LABELS, prof_update)
    peak = matmul_gflops(args.device)
    achieved = flops_per_epoch / update / 1e9

    print(
        f"epoch_profile: fidelity={args.fidelity}, precision={args.precision}, device={args.device}, "
        f"{threads} thread(s), median of {args.epochs} epochs"
    )
    print(f"{'part':<42}{'s/epoch':>9}{'share':>8}")
    print(f"{'epoch':<42}{epoch:>9.3f}{1:>8.0%}")
    rows = {"collect": collect, "replay (store + sample)": store, "update": update}
    for name, value in rows.items():
        print(f"{'  ' + name:<42}{value:>9.3f}{value / epoch:>8.0%}")
        parts = collection if name == "collect" else updating if name == "update" else {}
        for part, fraction in parts.items():
            print(f"{'    ' + part:<42}{fraction * value:>9.3f}{fraction * value / epoch:>8.0%}")
        if parts:
            rest = max(0.0, 1 - sum(parts.values()))
            print(f"{'    other (TorchRL, tensordict, Python)':<42}{rest * value:>9.3f}{rest * value / epoch:>8.0%}")
    print(f"update FLOPs: {flops_per_epoch / 1e9:.1f} GFLOP per update (torch.profiler's count: mm, addmm, conv, ...)")
    print(f"update rate: {achieved:.1f} GFLOP/s; a 1024x1024 matmul here: {peak:.1f} GFLOP/s")
    print(f"share of the update at that matmul rate: {achieved / peak:.0%} (the rest is small ops and overhead)")
    if args.json is not None:
        args.json.write_text(
            json.dumps(
                {
                    "fidelity": args.fidelity,
                    "precision": args.precision,
                    "device": args.device,
                    "threads": threads,
                    "epoch_s": epoch,
                    "collect_s": collect,
                    "replay_s": store,
                    "update_s": update,
                    "collect_shares": collection,
                    "update_shares": updating,
                    "update_gflop": flops_per_epoch / 1e9,
                    "update_gflops": achieved,
                    "matmul_gflops": peak,
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
