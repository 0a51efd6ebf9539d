"""Seconds from SIGTERM to a written checkpoint and a clean exit, for ``examples/train_cdd.py`` at the paper's defaults.

Each trial launches the training command in its own run folder, waits until the run has trained the given epoch,
sends the signal and times how long the run takes to write its checkpoint and exit. Two moments are tried by
default: during ordinary training (``--train-epoch``) and during a full sweep (every learned and unlearned goal in
both action modes, about a minute; ``eval.sweep_every`` is set so that a sweep starts right after
``--sweep-epoch``, and the signal comes two seconds into it). The target (issue: preemption): the checkpoint within
10 s. Not a test: it times real processes on a noisy machine::

    python benchmarks/stop_latency.py --out stop_latency --threads 1

It prints, per trial: the epoch reached, the seconds to exit, the exit code (143 = 128 + SIGTERM), the
checkpoint's epoch and size.
"""

from __future__ import annotations

import argparse
import csv
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch
from _cli import positive_int

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 10.0


def trained_epochs(run_dir: Path) -> int:
    """The last epoch with a training episode in ``episodes.csv`` (0 before the first)."""
    path = run_dir / "episodes.csv"
    if not path.exists():
        return 0
    with path.open(newline="") as f:
        epochs = [int(r["epoch"]) for r in csv.DictReader(f) if r.get("phase") == "train" and r.get("epoch")]
    return max(epochs, default=0)


def trial(run_dir: Path, *, epoch: int, delay: float, threads: int, overrides: list[str]) -> dict[str, object]:
    command = [
        sys.executable,
        str(ROOT / "examples" / "train_cdd.py"),
        f"hydra.run.dir={run_dir}",
        f"threads={threads}",
        "logger.progress_bar=false",
        *overrides,
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        while trained_epochs(run_dir) < epoch:
            if process.poll() is not None:
                raise SystemExit(f"the run ended before epoch {epoch}: {process.stderr.read()[-2000:]}")
            time.sleep(0.05)
        time.sleep(delay)
        sent = time.perf_counter()
        process.send_signal(signal.SIGTERM)
        code = process.wait(timeout=600)
        seconds = time.perf_counter() - sent
    finally:
        if process.poll() is None:
            process.kill()
    checkpoint = run_dir / "checkpoints" / "last.pt"
    saved = torch.load(checkpoint, weights_only=True) if checkpoint.exists() else None
    return {
        "signal_after_epoch": epoch,
        "exit_s": seconds,
        "exit_code": code,
        "checkpoint_epoch": None if saved is None else int(saved["epoch"]),
        "checkpoint_mb": checkpoint.stat().st_size / 2**20 if saved is not None else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="a folder for the trials' run folders (new)")
    parser.add_argument("--train-epoch", type=positive_int, default=40)
    parser.add_argument("--sweep-epoch", type=positive_int, default=60)
    parser.add_argument("--threads", type=positive_int, default=1)
    args = parser.parse_args()
    if args.out.exists():
        parser.error(f"--out {str(args.out)!r} exists: pass a new folder")
    trials = {
        "training": trial(args.out / "training", epoch=args.train_epoch, delay=0.0, threads=args.threads, overrides=[]),
        "sweep": trial(
            args.out / "sweep",
            epoch=args.sweep_epoch,
            delay=2.0,
            threads=args.threads,
            overrides=[f"eval.sweep_every={args.sweep_epoch}"],
        ),
    }
    for name, t in trials.items():
        verdict = "within" if t["exit_s"] <= TARGET_S else "OVER"
        print(
            f"{name:>8}: SIGTERM after epoch {t['signal_after_epoch']}; exit in {t['exit_s']:.2f} s ({verdict} "
            f"{TARGET_S:.0f} s), exit code {t['exit_code']}, checkpoint at epoch {t['checkpoint_epoch']} "
            f"({t['checkpoint_mb']:.1f} MB)"
        )


if __name__ == "__main__":
    main()
