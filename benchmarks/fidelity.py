"""Fidelity harness: train the paper's preset for N epochs and compare its per-epoch trace with the authors' code.

The reference trace (``benchmarks/data/reference_all_curiosity_agent1.csv.gz``) is the authors' implementation run
unmodified for the paper's "all curiosity" condition (full vocabulary, learned α, η vision 0.03, touch 1,
proprioception 1, feedback voice 0.3), one torch thread, its own seeding for agent 1; each row holds the values of
that epoch's update, read from the update's own tensors. This script trains the same condition here
(``CDDTrainingRun`` with its defaults, i.e. the ``paper`` preset, ``fidelity="reference"`` unless told otherwise)
for several seeds, writes each seed's trace in the same units, then a table and overlay plots.

Quantities (ours → the reference's column), each the value of the epoch's update:

* ``alpha``: α used in the update, on the reference's scale (ours × 4: the reference's log-prob is a mean over the
  4 action dimensions, ours a sum) → ``alpha_used``;
* ``log_pi``: mean per-dimension log π of the fresh sample drawn for the α loss, mean over valid steps → ``log_pi``;
* ``acc_<m>``: the world model's NLL of modality m, unscaled, mean over valid steps → ``acc_<m>``;
* ``kl_<m>``: KL(q‖p) of modality m averaged over its latent dimensions, mean over the valid frames → ``kl_<m>``;
* ``cur_<m>``, ``cur_total``: curiosity η_m·clamp(KL_{t+1}, 0, 1), mean over valid steps → ``cur_<m>``, ``cur_total``;
* ``q_pi``: min of the twin critics on fresh policy actions, mean over valid steps, actor epochs only → ``q_pi``;
* ``critic_loss``: 0.5·MSE(Q·mask, y·mask) over all B × 30 slots, the mean of the two critics → the mean of
  ``critic_loss_1`` and ``critic_loss_2``;
* ``win``: whether the epoch's training episode succeeded (its window mean is the success rate) → ``win``.

The table gives, at each checkpoint epoch E (50, 100, 250, 500, 1,000), the mean over the window of ``--window``
epochs ending at E (single epochs are one noisy sample; α is exact and read at E): our seeds' mean, the reference,
their ratio, whether the reference lies inside our seeds' band (min..max of the seeds' window means), and whether
it lies inside the 95% prediction interval of one more seed of ours (:func:`prediction_interval`; the min..max band
of 3 seeds holds one more seed only half the time). For α the criterion is |ours / reference − 1| ≤ 2 % per seed.

    python benchmarks/fidelity.py --epochs 1000 --seeds 0 1 2 --threads 1 --out outputs/fidelity
    python benchmarks/fidelity.py --report-only --out outputs/fidelity      # table and plots of finished seeds

Each seed's run folder (``<out>/seed<N>``) checkpoints every 250 epochs and resumes, so an interrupted harness
continues where it stopped.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import math
import time
from collections.abc import Sequence
from pathlib import Path

import torch
from _cli import nonnegative_int, positive_int

from torchrl_cdd.fidelity import FIDELITY_MODES
from torchrl_cdd.trainers import CDDTrainingRun, TrainConfig

HERE = Path(__file__).resolve().parent
REFERENCE_TRACE = HERE / "data" / "reference_all_curiosity_agent1.csv.gz"
#: our modality names → the reference trace's
MODALITIES = {
    "vision": "vision",
    "touch": "touch",
    "proprioception": "prop",
    "command": "command_voice",
    "feedback": "feedback_voice",
}
CHECKPOINTS = (50, 100, 250, 500, 1000)
ACTION_DIMS = 4


def quantities() -> list[str]:
    """The trace's columns besides ``epoch``, in table order."""
    names = ["alpha", "log_pi"]
    names += [f"acc_{m}" for m in MODALITIES.values()]
    names += [f"kl_{m}" for m in MODALITIES.values()]
    names += [f"cur_{m}" for m in ("vision", "touch", "prop", "feedback_voice")] + ["cur_total"]
    return names + ["q_pi", "critic_loss", "win"]


def _float(value: str | None) -> float:
    try:
        return float(value) if value not in (None, "") else math.nan
    except ValueError:
        return math.nan


# ------------------------------------------------------------------------------------------------ traces
def reference_trace(path: Path = REFERENCE_TRACE) -> dict[int, dict[str, float]]:
    """The authors'-code trace, per epoch with an update, in this harness's column names."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as f:
        rows = list(csv.DictReader(f))
    trace: dict[int, dict[str, float]] = {}
    for r in rows:
        if r.get("updated") != "1":
            continue
        row = {name: _float(r.get(name)) for name in quantities() if name in r}
        row["alpha"] = _float(r["alpha_used"])
        if r.get("actor_updated") != "1":
            row["q_pi"] = math.nan
        row["critic_loss"] = (_float(r["critic_loss_1"]) + _float(r["critic_loss_2"])) / 2
        row["win"] = _float(r["win"])
        trace[int(r["epoch"])] = row
    return trace


def our_trace(run_dir: Path, actor_delay: int = TrainConfig().loss.actor_delay) -> dict[int, dict[str, float]]:
    """A run's per-epoch trace from its ``scalars.csv`` (written with ``scalar_every=1``), in the reference's units.

    Q(π) counts on the epochs whose update steps the actor, as in the reference's trace: with one update per epoch,
    the epochs divisible by ``actor_delay`` (:class:`~torchrl_cdd.optimization.DelayedActorStepper`)."""
    values: dict[int, dict[str, float]] = {}
    with (run_dir / "scalars.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            values.setdefault(int(r["epoch"]), {})[r["tag"]] = float(r["value"])
    trace: dict[int, dict[str, float]] = {}
    for epoch, v in sorted(values.items()):
        if "loss/qvalue" not in v:  # no update in this epoch (the reference's epoch 1)
            continue
        row = {
            "alpha": v["train/alpha"] * ACTION_DIMS,
            "log_pi": v.get("train/alpha_log_prob", math.nan) / ACTION_DIMS,
            "q_pi": v["train/q_value"] if epoch % actor_delay == 0 else math.nan,
            "critic_loss": v["loss/qvalue"] / 2,
            "cur_total": v["train/intrinsic_reward"],
        }
        for ours, ref in MODALITIES.items():
            row[f"acc_{ref}"] = v[f"train/nll_{ours}"]
            row[f"kl_{ref}"] = v[f"train/kl_{ours}"]
            if ref != "command_voice":
                row[f"cur_{ref}"] = v[f"curiosity/{ours}"]
        trace[epoch] = row
    with (run_dir / "episodes.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            if r["phase"] == "train" and int(r["epoch"]) in trace:
                trace[int(r["epoch"])]["win"] = float(r["success"])
    return trace


def write_trace(trace: dict[int, dict[str, float]], path: Path) -> None:
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["epoch", *quantities()])
        for epoch, row in sorted(trace.items()):
            writer.writerow([epoch, *(f"{row.get(q, math.nan):.6g}" for q in quantities())])


# ------------------------------------------------------------------------------------------------ comparison
def window_mean(trace: dict[int, dict[str, float]], name: str, end: int, window: int) -> float:
    """Mean of ``name`` over the epochs ``end - window + 1 .. end`` that have it (NaN if none)."""
    vals = [trace[e][name] for e in range(end - window + 1, end + 1) if e in trace and not math.isnan(trace[e][name])]
    return sum(vals) / len(vals) if vals else math.nan


def compare(
    ours: Sequence[dict[int, dict[str, float]]],
    reference: dict[int, dict[str, float]],
    *,
    checkpoints: Sequence[int] = CHECKPOINTS,
    window: int = 50,
    alpha_tolerance: float = 0.02,
) -> list[dict[str, object]]:
    """One row per (quantity, checkpoint): our seeds' mean, band, the reference, ratio and whether it is inside."""
    rows: list[dict[str, object]] = []
    for name in quantities():
        for end in checkpoints:
            w = 1 if name == "alpha" else window
            seeds = [window_mean(t, name, end, w) for t in ours]
            seeds = [s for s in seeds if not math.isnan(s)]
            ref = window_mean(reference, name, end, w)
            if not seeds or math.isnan(ref):
                continue
            mean = sum(seeds) / len(seeds)
            ratio = mean / ref if ref != 0 else math.nan
            pi_low, pi_high = prediction_interval(seeds)
            if name == "alpha":
                inside = in_interval = all(abs(s / ref - 1) <= alpha_tolerance for s in seeds)
            else:
                inside = min(seeds) <= ref <= max(seeds)
                in_interval = pi_low <= ref <= pi_high
            rows.append(
                {
                    "quantity": name,
                    "epoch": end,
                    "ours": mean,
                    "low": min(seeds),
                    "high": max(seeds),
                    "reference": ref,
                    "ratio": ratio,
                    "inside": inside,
                    "pi_low": pi_low,
                    "pi_high": pi_high,
                    "in_interval": in_interval,
                    "seeds": len(seeds),
                }
            )
    return rows


#: Student's t, two-sided 95%, by degrees of freedom (1..10)
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)


def prediction_interval(values: Sequence[float]) -> tuple[float, float]:
    """The 95% prediction interval of one more seed, from ``values`` (mean ± t·s·sqrt(1 + 1/n)).

    It answers "could the reference's value be one more seed of ours?". The min..max band of n seeds holds an
    exchangeable new value with probability (n − 1)/(n + 1) only, i.e. half the time for 3 seeds.
    """
    n = len(values)
    if n < 2:
        return math.nan, math.nan
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    t = _T975[min(n - 1, len(_T975)) - 1]
    half = t * sd * math.sqrt(1 + 1 / n)
    return mean - half, mean + half


def markdown_table(rows: Sequence[dict[str, object]]) -> str:
    lines = [
        "| quantity | epoch | ours (seed mean) | our band (min..max) | reference | ratio | in band | "
        "95% prediction interval | in it |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['quantity']} | {r['epoch']} | {r['ours']:.4g} | {r['low']:.4g}..{r['high']:.4g} | "
            f"{r['reference']:.4g} | {r['ratio']:.3f} | {'yes' if r['inside'] else 'NO'} | "
            f"{r['pi_low']:.4g}..{r['pi_high']:.4g} | {'yes' if r['in_interval'] else 'NO'} |"
        )
    return "\n".join(lines)


def rst_table(rows: Sequence[dict[str, object]]) -> str:
    """The comparison as a reST ``csv-table`` (for the docs)."""
    lines = [
        ".. csv-table::",
        '   :header: "quantity", "epoch", "ours (mean)", "our band", "reference", "ratio", "in band", '
        '"95% prediction interval", "in it"',
        "",
    ]
    for r in rows:
        lines.append(
            f'   "{r["quantity"]}", {r["epoch"]}, {r["ours"]:.4g}, "{r["low"]:.4g}..{r["high"]:.4g}", '
            f"{r['reference']:.4g}, {r['ratio']:.3f}, {'yes' if r['inside'] else 'no'}, "
            f'"{r["pi_low"]:.4g}..{r["pi_high"]:.4g}", {"yes" if r["in_interval"] else "no"}'
        )
    return "\n".join(lines)


def plot(
    ours: Sequence[dict[int, dict[str, float]]],
    reference: dict[int, dict[str, float]],
    path: Path,
    *,
    smooth: int = 25,
) -> None:
    """Overlay plots (PNG): each quantity, our seeds (thin) and the reference (black), rolling mean of ``smooth``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = quantities()
    cols = 4
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.6 * rows), squeeze=False)

    def curve(trace: dict[int, dict[str, float]], name: str) -> tuple[list[int], list[float]]:
        epochs = sorted(e for e in trace if not math.isnan(trace[e].get(name, math.nan)))
        ys = [trace[e][name] for e in epochs]
        out = []
        for i in range(len(ys)):
            chunk = ys[max(0, i - smooth + 1) : i + 1]
            out.append(sum(chunk) / len(chunk))
        return epochs, out

    for ax, name in zip(axes.flat, names, strict=False):
        for i, trace in enumerate(ours):
            x, y = curve(trace, name)
            ax.plot(x, y, lw=0.8, alpha=0.8, label=f"torchrl-cdd seed {i}" if name == names[0] else None)
        x, y = curve(reference, name)
        ax.plot(x, y, color="black", lw=1.4, label="authors' code" if name == names[0] else None)
        ax.set_title(name, fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    fig.legend(loc="lower right", fontsize=8)
    fig.suptitle(f"per-epoch trace, rolling mean of {smooth} epochs", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------ training
def train_seed(out: Path, seed: int, epochs: int, fidelity: str) -> Path:
    run_dir = out / f"seed{seed}"
    run = CDDTrainingRun(
        run_dir,
        epochs=epochs,
        seed=seed,
        fidelity=fidelity,
        logger=None,
        scalar_every=1,
        sweep_every=0,
        strip_every=0,
        checkpoint_every=250,
        keep_every=0,
        progress_bar=False,
    )
    t0, start = time.time(), run.counter.epoch
    run.train()
    print(f"seed {seed}: epochs {start + 1}..{run.counter.epoch} in {time.time() - t0:.0f} s", flush=True)
    return run_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--epochs", type=positive_int, default=1000)
    parser.add_argument("--seeds", type=nonnegative_int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--fidelity", choices=FIDELITY_MODES, default="reference")
    parser.add_argument("--window", type=positive_int, default=50, help="epochs averaged at each checkpoint")
    parser.add_argument("--reference-trace", type=Path, default=REFERENCE_TRACE)
    parser.add_argument("--out", type=Path, default=Path("outputs/fidelity"))
    parser.add_argument("--threads", type=nonnegative_int, default=0, help="torch threads (0: leave the default)")
    parser.add_argument("--report-only", action="store_true", help="do not train: compare the seeds in --out")
    args = parser.parse_args()
    if len(set(args.seeds)) < len(args.seeds):
        parser.error(f"--seeds repeats a seed: {args.seeds}")
    if not args.reference_trace.is_file():
        parser.error(f"--reference-trace: no file {str(args.reference_trace)!r}")
    if args.threads:
        torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)

    traces = []
    for seed in args.seeds:
        run_dir = args.out / f"seed{seed}"
        if not args.report_only:
            train_seed(args.out, seed, args.epochs, args.fidelity)
        elif not (run_dir / "scalars.csv").exists():
            parser.error(f"--report-only: no run in {str(run_dir)!r}")
        trace = our_trace(run_dir)
        write_trace(trace, args.out / f"trace_seed{seed}.csv")
        traces.append(trace)
    reference = reference_trace(args.reference_trace)
    checkpoints = [c for c in CHECKPOINTS if c <= max(max(t) for t in traces)]
    rows = compare(traces, reference, checkpoints=checkpoints, window=args.window)
    table = markdown_table(rows)
    (args.out / "fidelity_table.md").write_text(table + "\n")
    (args.out / "fidelity_table.rst").write_text(rst_table(rows) + "\n")
    with (args.out / "fidelity_table.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plot(traces, reference, args.out / "fidelity_overlay.png")
    print(table)
    outside = [f"{r['quantity']}@{r['epoch']}" for r in rows if not r["inside"]]
    off = [f"{r['quantity']}@{r['epoch']}" for r in rows if not r["in_interval"]]
    n = len(traces)
    print(
        f"\nin our {n} seeds' min..max band: {len(rows) - len(outside)} of {len(rows)} (an extra seed of ours would "
        f"be in it with probability {(n - 1) / (n + 1):.2f}); in the 95% prediction interval: "
        f"{len(rows) - len(off)} of {len(rows)}" + (f"; outside it: {', '.join(off)}" if off else "")
    )
    print(f"wrote {args.out / 'fidelity_table.md'}, {args.out / 'fidelity_overlay.png'} and the seeds' traces")


if __name__ == "__main__":
    main()
