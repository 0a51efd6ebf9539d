"""Learning of a run of the ``paper`` preset, per block of epochs, against a random policy on the same goals.

For a run folder of ``examples/train_cdd.py`` (the paper's condition: all curiosity, full vocabulary), it prints
and writes, per block of ``--block`` epochs (default 1,000):

* the training-episode success on the **learned** goals (the 60 training goals; exception goals left out), with its
  95% Wilson interval and the one-sided binomial p-value against the random policy (the upper end of the random
  rate's 95% interval, so the random estimate's own noise cannot favour the agent);
* the every-50-epochs generalisation test on the **unlearned** goals (20 episodes per 1,000 epochs), and the full
  sweeps of every unlearned goal (stochastic and deterministic actions) where the block has one;
* the random policy's rates on the same learned and unlearned goals, measured here (``--random-episodes`` each);

and draws the curves with the random rates (PNG). ``--pack`` also writes the run's ``episodes.csv`` and
``scalars.csv`` gzip-compressed next to the figure, so that it can be redrawn from the repository.

    python benchmarks/paper_run_report.py outputs/paper/seed0 --out docs/_static/paper_run --pack
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import shutil
from pathlib import Path

import numpy as np
from _cli import positive_int
from learning_check import binomial_tail, random_policy_success, wilson_interval

from torchrl_cdd.fidelity import FIDELITY_MODES
from torchrl_cdd.language import vocabulary


def _open(path: Path):
    return io.TextIOWrapper(gzip.open(path, "rb"), newline="") if path.suffix == ".gz" else path.open(newline="")


def read_rows(run: Path, name: str) -> list[dict[str, str]]:
    for candidate in (run / name, run / f"{name}.gz"):
        if candidate.exists():
            with _open(candidate) as f:
                return list(csv.DictReader(f))
    raise FileNotFoundError(f"no {name} (or {name}.gz) in {str(run)!r}")


def block_table(rows: list[dict[str, str]], block: int, p_learned: float, p_unlearned: float) -> list[dict]:
    train = [r for r in rows if r["phase"] == "train" and r["is_exception"] == "0"]
    last = max(int(r["epoch"]) for r in train)
    out = []
    for start in range(0, last, block):
        end = min(start + block, last)
        b = [int(r["success"]) for r in train if start < int(r["epoch"]) <= end]
        tests = [int(r["success"]) for r in rows if r["phase"] == "test" and start < int(r["epoch"]) <= end]
        sweeps = {}
        for mode in ("stochastic", "deterministic"):
            s = [
                int(r["success"])
                for r in rows
                if r["phase"] == f"sweep_{mode}" and r["split"] == "test" and start < int(r["epoch"]) <= end
            ]
            sweeps[mode] = (sum(s), len(s))
        wins = sum(b)
        lo, hi = wilson_interval(wins, len(b))
        t_wins = sum(tests)
        out.append(
            {
                "epochs": f"{start + 1}-{end}",
                "end": end,
                "learned": wins / len(b),
                "learned_lo": lo,
                "learned_hi": hi,
                "p_learned": binomial_tail(wins, len(b), p_learned),
                "unlearned_test": t_wins / len(tests) if tests else float("nan"),
                "unlearned_tests": len(tests),
                "p_unlearned": binomial_tail(t_wins, len(tests), p_unlearned) if tests else float("nan"),
                "sweep_stochastic": sweeps["stochastic"],
                "sweep_deterministic": sweeps["deterministic"],
            }
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run folder (episodes.csv, scalars.csv)")
    parser.add_argument("--block", type=positive_int, default=1000)
    parser.add_argument("--random-episodes", type=positive_int, default=600)
    parser.add_argument("--fidelity", choices=FIDELITY_MODES, default="reference")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random policy's episodes")
    parser.add_argument("--out", type=Path, default=None, help="folder for the table, the figure and --pack")
    parser.add_argument("--pack", action="store_true", help="also copy the run's CSVs there, gzip-compressed")
    args = parser.parse_args()
    if not args.run.is_dir():
        parser.error(f"no run folder {str(args.run)!r}")
    rows = read_rows(args.run, "episodes.csv")
    vocab = vocabulary(3)
    rates = {
        split: random_policy_success(
            args.random_episodes, seed=args.seed + 7 + i, vocabulary=vocab, fidelity=args.fidelity, split=split
        )
        for i, split in enumerate(("train", "test"))
    }
    p = {split: float(np.mean(list(r.values()))) for split, r in rates.items()}  # verbs are sampled uniformly
    p_high = {s: wilson_interval(round(v * args.random_episodes), args.random_episodes)[1] for s, v in p.items()}
    table = block_table(rows, args.block, p_high["train"], p_high["test"])

    lines = [
        f"random policy ({args.random_episodes} episodes per split): learned goals {p['train']:.3f} "
        f"(95% upper bound {p_high['train']:.3f}), unlearned goals {p['test']:.3f} (upper {p_high['test']:.3f})",
        "",
        "| epochs | learned goals | 95% CI | p vs random | unlearned (test every 50) | p vs random | "
        "unlearned sweep, stochastic | unlearned sweep, deterministic |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        sweep = {
            m: (f"{r[f'sweep_{m}'][0] / r[f'sweep_{m}'][1]:.3f} of {r[f'sweep_{m}'][1]}" if r[f"sweep_{m}"][1] else "")
            for m in ("stochastic", "deterministic")
        }
        lines.append(
            f"| {r['epochs']} | {r['learned']:.3f} | {r['learned_lo']:.3f}-{r['learned_hi']:.3f} | "
            f"{r['p_learned']:.2g} | {r['unlearned_test']:.3f} of {r['unlearned_tests']} | {r['p_unlearned']:.2g} | "
            f"{sweep['stochastic']} | {sweep['deterministic']} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.out is None:
        return
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "blocks.md").write_text(text + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ends = [r["end"] for r in table]
    ax.plot(ends, [r["learned"] for r in table], "o-", label="learned goals (training episodes)")
    ax.fill_between(ends, [r["learned_lo"] for r in table], [r["learned_hi"] for r in table], alpha=0.2)
    ax.plot(ends, [r["unlearned_test"] for r in table], "s-", label="unlearned goals (test every 50 epochs)")
    ax.axhline(p["train"], color="C0", ls="--", lw=1, label="random policy, learned goals")
    ax.axhline(p["test"], color="C1", ls=":", lw=1, label="random policy, unlearned goals")
    ax.set_xlabel("epoch (end of block)")
    ax.set_ylabel(f"success per {args.block}-epoch block")
    ax.set_ylim(0, max(0.3, max(r["learned_hi"] for r in table) * 1.1))
    ax.set_title("paper preset (all curiosity, full vocabulary), fidelity=reference, seed 0", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "blocks.png", dpi=110)
    plt.close(fig)
    if args.pack:
        for name in ("episodes.csv", "scalars.csv"):
            src = args.run / name
            if src.exists():
                with src.open("rb") as f_in, gzip.open(args.out / f"{name}.gz", "wb", compresslevel=9) as f_out:
                    shutil.copyfileobj(f_in, f_out)
    print(f"wrote {args.out / 'blocks.md'} and {args.out / 'blocks.png'}")


if __name__ == "__main__":
    main()
