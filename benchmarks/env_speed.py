"""Environment speed: arena steps/s split into physics, contacts and camera, then CDDEnv and a 2-worker collector.

Run: ``python benchmarks/env_speed.py`` (``--steps N`` per measurement, ``--repeats R``; the best repeat is kept,
since a shared machine only ever makes a run slower). Random actions, uniform in [-1, 1], held for 5 steps so
that the robot actually travels; a new episode (two objects 4-8 away on opposite sides, reference_code.rst §1.6) every 30
steps. The issue's target is 225 env steps/s for one process, 3x the reference implementation's ~75.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from _cli import positive_int


def _episode(rng: np.random.Generator) -> tuple[list[tuple[int, int]], list[tuple[float, float]]]:
    angle = rng.uniform(0, 2 * math.pi)
    d1, d2 = rng.uniform(4, 8, size=2)
    shapes = rng.choice(5, size=2, replace=True)
    objects = [(int(rng.integers(6)), int(shapes[0])), (int(rng.integers(6)), int(shapes[1]))]
    positions = [(d1 * math.cos(angle), d1 * math.sin(angle)), (-d2 * math.cos(angle), -d2 * math.sin(angle))]
    return objects, positions


def arena_speed(steps: int, seed: int = 0, clock=time.perf_counter) -> dict[str, float]:
    """Seconds per step of the bare arena (physics incl. the kinematic base and arm control, contacts, camera)."""
    from torchrl_cdd.envs.arena import Arena

    arena = Arena()
    rng = np.random.default_rng(seed)
    arena.profile = True
    arena.profile_clock = clock
    arena.timings = dict.fromkeys(arena.timings, 0.0)
    action = np.zeros(4, dtype=np.float32)
    t0 = clock()
    for t in range(steps):
        if t % 30 == 0:
            arena.reset(*_episode(rng))
        if t % 5 == 0:
            action = rng.uniform(-1, 1, 4).astype(np.float32)
        arena.step(action)
        arena.vision()
        arena.touch()
        arena.proprioception()
    total = clock() - t0
    out = {k: v / steps for k, v in arena.timings.items()}
    out["total"] = total / steps
    out["other"] = out["total"] - out["physics"] - out["contacts"] - out["camera"]
    arena.close()
    return out


def cdd_env_speed(steps: int, seed: int = 0, clock=time.perf_counter) -> float:
    """Steps/s of ``CDDEnv.rollout`` with random actions, auto-reset, one process."""
    import torch

    from torchrl_cdd.envs.cdd_env import CDDEnv

    torch.set_num_threads(1)
    env = CDDEnv(seed=seed)
    env.rollout(30, break_when_any_done=False)  # warm-up
    t0 = clock()
    env.rollout(steps, break_when_any_done=False)
    rate = steps / (clock() - t0)
    env.close()
    return rate


def _make_env():
    from torchrl_cdd.envs.cdd_env import CDDEnv

    return CDDEnv()


def collector_speed(frames: int, workers: int = 2, frames_per_batch: int = 300) -> float:
    """Frames/s of a ``MultiSyncCollector`` with ``workers`` processes and a random policy (after one warm-up batch)."""
    from torchrl.collectors import MultiSyncCollector

    frames = max(1, round(frames / frames_per_batch)) * frames_per_batch
    collector = MultiSyncCollector(
        [_make_env] * workers,
        policy=None,
        frames_per_batch=frames_per_batch,
        total_frames=frames + frames_per_batch,
        auto_register_policy_transforms=False,
    )
    it = iter(collector)
    next(it)  # warm-up: worker start-up and the first episodes
    t0 = time.perf_counter()
    n = 0
    for batch in it:
        n += batch.numel()
    rate = n / (time.perf_counter() - t0)
    collector.shutdown()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=1500)
    parser.add_argument("--repeats", type=positive_int, default=3)
    parser.add_argument("--no-collector", action="store_true", help="skip the 2-worker collector")
    args = parser.parse_args()

    import os

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} CPUs, load average {load:.1f}. 'wall' is elapsed time; 'cpu' is this process's CPU time")
    print("(what an otherwise idle core would take; it excludes time lost to other processes).")
    for label, clock in (("wall", time.perf_counter), ("cpu", time.process_time)):
        runs = [arena_speed(args.steps, seed=r, clock=clock) for r in range(args.repeats)]
        best = min(runs, key=lambda r: r["total"])
        print(f"Arena [{label}] (one process, random actions, {args.steps} steps, best of {args.repeats}):")
        print(f"  {1 / best['total']:7.1f} steps/s   ({best['total'] * 1e3:.2f} ms/step)")
        for part in ("physics", "contacts", "camera", "other"):
            print(f"    {part:<9} {best[part] * 1e3:6.2f} ms  ({best[part] / best['total']:5.1%})")
    try:
        import torchrl_cdd.envs.cdd_env  # noqa: F401
    except ImportError as err:  # the env helper's module may not exist yet
        print(f"CDDEnv not available ({err}); skipping the TorchRL figures")
        return
    rates = {}
    for label, clock in (("wall", time.perf_counter), ("cpu", time.process_time)):
        rates[label] = max(cdd_env_speed(args.steps, seed=r, clock=clock) for r in range(args.repeats))
        print(f"CDDEnv.rollout [{label}] (one process): {rates[label]:7.1f} steps/s  (target >= 225; reference ~75)")
    if not args.no_collector:
        rate = collector_speed(2 * args.steps, workers=2)
        ratio = rate / rates["wall"]
        print(f"MultiSyncCollector, 2 workers [wall]:  {rate:7.1f} frames/s ({ratio:.2f}x one process [wall])")


if __name__ == "__main__":
    main()
