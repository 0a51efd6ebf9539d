"""Memory soak: a training run at the paper's defaults, with its resident memory (RSS) every 250 epochs.

The run is the one ``examples/train_cdd.py`` makes with no overrides (all curiosity, full vocabulary, replay of
256 episodes, checkpoints every 1,000 epochs, the generalisation test every 50 and the sweep every 5,000), for
``--epochs`` epochs. A TorchRL ``post_steps`` hook reads the process's RSS after every ``--every``-th epoch. The
target (issue: no unbounded growth): RSS at the end within 10% of RSS at epoch 500, when the replay has been full
for 244 epochs. Not a test (the machines are noisy, and it takes about an hour)::

    python benchmarks/soak.py --epochs 5000 --threads 1 --out soak_run

It prints one line per sample, then the summary, and writes ``rss.csv`` (epoch, RSS in MiB, peak RSS in MiB, seconds
since the start) and ``rss.png`` (with matplotlib) in the run folder. Linux only (it reads ``/proc/self/statm``).
``--replot FOLDER`` redraws ``rss.png`` from a finished soak's ``rss.csv``.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import sys
import time
from pathlib import Path

import torch
from _cli import nonnegative_int, positive_int

from torchrl_cdd.trainers import CDDTrainingRun

PAGE_MB = os.sysconf("SC_PAGE_SIZE") / 2**20 if hasattr(os, "sysconf") else None
GROWTH_TARGET = 0.10
BASE_EPOCH = 500


def rss_mb() -> float:
    """The current resident set size of this process, in MiB (the second field of ``/proc/self/statm``)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
    except OSError as err:
        raise SystemExit(f"soak.py reads /proc/self/statm (Linux only): {err}") from err
    return pages * PAGE_MB


def peak_mb() -> float:
    """The peak resident set size so far, in MiB (``ru_maxrss`` is in kB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def plot(run_dir: Path) -> Path:
    """Draw ``rss.png`` (RSS and peak RSS against the epoch, the target band from epoch 500) from ``rss.csv``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(run_dir / "rss.csv", newline="") as f:
        rows = [(int(r["epoch"]), float(r["rss_mb"]), float(r["peak_rss_mb"])) for r in csv.DictReader(f)]
    epochs, rss, peak = zip(*rows, strict=True)
    base = dict(zip(epochs, rss, strict=True)).get(BASE_EPOCH)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(epochs, rss, marker="o", label="RSS")
    ax.plot(epochs, peak, linestyle="--", label="peak RSS")
    if base is not None:
        ax.axhspan(base, base * (1 + GROWTH_TARGET), color="green", alpha=0.12, label=f"epoch {BASE_EPOCH} + 10%")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MiB")
    ax.set_title("Memory at the paper's defaults (benchmarks/soak.py)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    out = run_dir / "rss.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--epochs", type=positive_int, default=5000)
    parser.add_argument("--every", type=positive_int, default=250, help="epochs between RSS samples")
    parser.add_argument("--threads", type=positive_int, default=1)
    parser.add_argument("--seed", type=nonnegative_int, default=0)
    parser.add_argument("--out", type=Path, help="the run folder (must not hold a run)")
    parser.add_argument("--replot", type=Path, metavar="FOLDER", help="only redraw FOLDER/rss.png from its rss.csv")
    args = parser.parse_args()
    if args.replot is not None:
        print(plot(args.replot))
        return
    if args.out is None:
        parser.error("--out is required (or --replot FOLDER)")
    if args.epochs < BASE_EPOCH:
        parser.error(f"--epochs must be at least {BASE_EPOCH} (the growth is measured from epoch {BASE_EPOCH})")
    torch.set_num_threads(args.threads)

    run = CDDTrainingRun(args.out, epochs=args.epochs, seed=args.seed, progress_bar=False, resume="never")
    start = time.perf_counter()
    samples: list[tuple[int, float, float, float]] = []

    def sample() -> None:
        epoch = run.counter.epoch
        if epoch % args.every == 0 or epoch == BASE_EPOCH:
            row = (epoch, rss_mb(), peak_mb(), time.perf_counter() - start)
            samples.append(row)
            print(f"epoch {row[0]:>6}  rss {row[1]:8.1f} MiB  peak {row[2]:8.1f} MiB  {row[3]:8.0f} s", flush=True)

    run.trainer.register_op("post_steps", sample)
    run.train()

    with open(args.out / "rss.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["epoch", "rss_mb", "peak_rss_mb", "seconds"])
        writer.writerows((e, f"{r:.1f}", f"{p:.1f}", f"{s:.1f}") for e, r, p, s in samples)
    try:
        plot(args.out)
    except ImportError:
        print("matplotlib is not installed: no rss.png")
    by_epoch = {e: r for e, r, _, _ in samples}
    if BASE_EPOCH not in by_epoch or not samples:
        sys.exit(f"no sample at epoch {BASE_EPOCH}: the run stopped early")
    end_epoch, end_rss = samples[-1][0], samples[-1][1]
    growth = end_rss / by_epoch[BASE_EPOCH] - 1
    verdict = "meets" if growth <= GROWTH_TARGET else "misses"
    print(
        f"RSS at epoch {BASE_EPOCH}: {by_epoch[BASE_EPOCH]:.1f} MiB; at epoch {end_epoch}: {end_rss:.1f} MiB; "
        f"growth {growth:+.1%} ({verdict} the target of +{GROWTH_TARGET:.0%}); peak {samples[-1][2]:.1f} MiB; "
        f"{(samples[-1][3]) / max(end_epoch, 1):.3f} s per epoch"
    )


if __name__ == "__main__":
    main()
