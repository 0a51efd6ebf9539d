"""Seconds per epoch of the SAC-GRU baseline next to the paper's model, split into collect, replay sample and update.

Both architectures run the same loop (:class:`~torchrl_cdd.trainers.CDDTrainingRun` pieces: the collector's one
30-step episode, the episode replay, one update on 32 sampled episodes). The replay is first filled with
``--fill`` episodes (no updates), so that every timed update sees the paper's full batch of 32. It also times one
evaluation episode (the generalisation test and the sweeps are made of them), which ``docs/reproducing.rst`` uses
for the wall time of a whole run. Prints medians, the baseline/model ratios and the load average (the machine may be
shared; a busy machine inflates every figure).

    python benchmarks/sac_gru_speed.py --epochs 30 --threads 1
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time

import torch
from _cli import positive_int

from torchrl_cdd.devices import device_argument
from torchrl_cdd.playback.episode import run_episode
from torchrl_cdd.trainers import CDDTrainingRun


def _measure(architecture: str, *, epochs: int, fill: int, eval_episodes: int, device: str) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        run = CDDTrainingRun(
            tmp,
            architecture=architecture,
            curiosity="all" if architecture == "cdd" else "none",
            epochs=fill + epochs,
            logger=None,
            progress_bar=False,
            test_every=0,
            sweep_every=0,
            checkpoint_every=0,
            device=device,
        )
        batches = iter(run.collector)
        for _ in range(fill):
            run.replay.extend(next(batches))
        times: dict[str, list[float]] = {"collect": [], "sample": [], "update": []}
        for _ in range(epochs):
            t0 = time.perf_counter()
            episode = next(batches)
            t1 = time.perf_counter()
            run.replay.extend(episode)
            batch = run.replay.sample()
            t2 = time.perf_counter()
            run.stepper.update(batch)
            batch_size = batch.batch_size[0]
            if device.startswith("cuda"):
                torch.cuda.synchronize()
            t3 = time.perf_counter()
            times["collect"].append(t1 - t0)
            times["sample"].append(t2 - t1)
            times["update"].append(t3 - t2)
        env = run.evaluator.envs["test"]
        episode_times = []
        for _ in range(eval_episodes):
            t0 = time.perf_counter()
            out = run_episode(env, run.agent.policy, max_steps=run.max_steps)
            episode_times.append((time.perf_counter() - t0) * 30 / max(out.steps, 1))
        run.close()
    out = {k: statistics.median(v) for k, v in times.items()}
    out["epoch"] = out["collect"] + out["sample"] + out["update"]
    out["eval_episode"] = statistics.median(episode_times)
    out["batch"] = batch_size
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=positive_int, default=30, help="timed epochs per architecture (30)")
    parser.add_argument(
        "--fill", type=positive_int, default=40, help="episodes stored before timing (40 >= the batch of 32)"
    )
    parser.add_argument("--eval-episodes", type=positive_int, default=10, help="timed evaluation episodes (10)")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch intra-op threads (1)")
    parser.add_argument("--device", type=device_argument, default="cpu")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"threads {args.threads}, device {args.device}, load average before {os.getloadavg()}")
    results = {}
    for architecture in ("cdd", "sac_gru"):
        results[architecture] = r = _measure(
            architecture, epochs=args.epochs, fill=args.fill, eval_episodes=args.eval_episodes, device=args.device
        )
        print(
            f"{architecture:8s} epoch {r['epoch']:.3f} s = collect {r['collect']:.3f} + sample {r['sample']:.4f} + "
            f"update {r['update']:.3f}  (medians over {args.epochs} epochs, batch {r['batch']}); "
            f"one 30-step evaluation episode {r['eval_episode']:.3f} s"
        )
    a, b = results["sac_gru"], results["cdd"]
    print(
        f"sac_gru / cdd: epoch {a['epoch'] / b['epoch']:.2f}x, collect {a['collect'] / b['collect']:.2f}x, "
        f"update {a['update'] / b['update']:.2f}x"
    )
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {peak_mib:.0f} MiB; load average after {os.getloadavg()}")


if __name__ == "__main__":
    main()
