"""The development of several presets side by side: success per block, the sweeps, a random policy, the cost.

Reads a folder laid out as ``<root>/<preset>/seed<N>/`` (each a run's ``episodes.csv`` and ``scalars.csv``, plain
or gzip-compressed, and the ``time.txt`` that ``/usr/bin/time -v`` wrote for the run's command, one record per launch when the run
was stopped and resumed), and writes
``<root>/development.md`` and ``<root>/development.png``:

* per run and per block of ``--block`` epochs (default 1,000): the training-episode success on the **learned**
  goals with its 95% Wilson interval, and the every-50-epochs test on the **unlearned** goals;
* per run, at each full sweep (every goal once; epochs 5,000 and 10,000 by default): learned and unlearned
  success, deterministic and stochastic, with intervals;
* a uniformly random policy's success on the same learned and unlearned goals, in each preset's arena (the
  fidelity modes render differently), measured once and kept in ``<root>/random_policy.json``;
* per run: wall time, CPU time and epochs per second (from ``time.txt``), and the first block at 30% and at 50% on
  the learned goals and on the unlearned goals' sweep, with the core-hours to it at the run's own speed;
* curiosity against none, paired by seed (H1): for each preset ``P`` with a twin ``P_no_curiosity``, the runs of
  both that reached ``--epochs``, paired by seed, with the code each ran (``launches.csv``); per measure (the
  learned goals over the last block and over all blocks, the unlearned sweep at the end and its curve's mean) the
  per-pair differences, their mean with a 95% t interval, the paired t-test and the exact sign-flip test
  (:mod:`torchrl_cdd.analysis.paired`), over all pairs and over the pairs of each commit;
* each launch of each run (``launches.csv``): its start epoch, the checkpoint it resumed from, its commit.

Rows after ``--epochs`` (default 10,000, the measurement's span) are left out: a run of a longer preset (``paper``
has 60,000) stopped by SIGTERM after its sweep at 10,000 still finishes the epoch it is in.

``--pack RUN --preset NAME --seed N`` first copies a run folder's CSVs (gzip-compressed), its ``config.yaml``, its
``launches.csv`` (the code of each launch) and its ``time.txt`` (each absolute path in it reduced to its last part)
into ``<root>/NAME/seedN/``.

    python benchmarks/development_report.py docs/_static/development --pack <run folder> --preset fast --seed 0
    python benchmarks/development_report.py docs/_static/development
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import re
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from _cli import nonnegative_int, positive_int
from learning_check import random_policy_success, wilson_interval
from paper_run_report import read_rows

from torchrl_cdd.analysis.paired import PairedComparison, paired_comparison
from torchrl_cdd.language import vocabulary

#: The presets in the order the report shows them, with the arena (fidelity) each runs in.
PRESET_FIDELITY = {"fast": "improved", "fast_no_curiosity": "improved", "paper": "reference"}


@dataclass
class Run:
    """One run's results, read from its folder."""

    preset: str
    seed: int
    rows: list[dict[str, str]]
    wall_s: float | None = None
    cpu_s: float | None = None
    epochs: int = 0
    blocks: list[dict] = field(default_factory=list)
    sweeps: dict[int, dict[str, tuple[int, int]]] = field(default_factory=dict)
    #: its launches (``launches.csv``; empty where the run recorded none)
    launches: list[dict[str, str]] = field(default_factory=list)

    @property
    def commits(self) -> tuple[str, ...]:
        """The distinct commits its launches ran, in launch order."""
        return tuple(dict.fromkeys(launch["commit"] for launch in self.launches if launch.get("commit")))


def rate(wins: int, n: int) -> str:
    """``0.412 (0.37-0.45, n=600)``: a success rate with its 95% Wilson interval."""
    if n == 0:
        return "–"
    lo, hi = wilson_interval(wins, n)
    return f"{wins / n:.3f} ({max(lo, 0.0):.2f}-{min(hi, 1.0):.2f}, n={n})"


def parse_time_file(path: Path) -> tuple[float | None, float | None]:
    """(wall seconds, user + system seconds) from ``/usr/bin/time -v`` output, summed over its records.

    A run stopped by SIGTERM and resumed with the same command has one record per launch, appended in order to
    one ``time.txt``; its cost is their sum. A file with no complete record gives ``(None, None)``.
    """
    if not path.exists():
        return None, None
    text = path.read_text()
    walls = re.findall(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", text)
    users = re.findall(r"User time \(seconds\): ([\d.]+)", text)
    systems = re.findall(r"System time \(seconds\): ([\d.]+)", text)
    if not walls or not len(walls) == len(users) == len(systems):
        return None, None
    wall_s = sum(sum(float(p) * 60**i for i, p in enumerate(reversed(w.split(":")))) for w in walls)
    cpu_s = sum(float(u) + float(s) for u, s in zip(users, systems, strict=True))
    return wall_s, cpu_s


def read_run(folder: Path, preset: str, seed: int, block: int, last_epoch: int) -> Run:
    rows = [r for r in read_rows(folder, "episodes.csv") if int(r["epoch"]) <= last_epoch]
    run = Run(preset, seed, rows)
    run.wall_s, run.cpu_s = parse_time_file(folder / "time.txt")
    run.launches = read_launches(folder / "launches.csv")
    train = [(int(r["epoch"]), int(r["success"])) for r in rows if r["phase"] == "train" and r["is_exception"] == "0"]
    run.epochs = max(e for e, _ in train)
    tests = [(int(r["epoch"]), int(r["success"])) for r in rows if r["phase"] == "test"]
    for start in range(0, run.epochs, block):
        end = min(start + block, run.epochs)
        b = [s for e, s in train if start < e <= end]
        t = [s for e, s in tests if start < e <= end]
        run.blocks.append({"start": start + 1, "end": end, "learned": (sum(b), len(b)), "test": (sum(t), len(t))})
    for r in rows:
        if r["phase"].startswith("sweep_"):
            epoch, mode = int(r["epoch"]), r["phase"].removeprefix("sweep_")
            entry = run.sweeps.setdefault(epoch, {})
            key = f"{'learned' if r['split'] == 'train' else 'unlearned'}_{mode}"
            wins, n = entry.get(key, (0, 0))
            entry[key] = (wins + int(r["success"]), n + 1)
    for b in run.blocks:  # the unlearned curve at the block's end, where the run swept there
        b["curve"] = run.sweeps.get(b["end"], {}).get("unlearned_deterministic")
    return run


def read_launches(path: Path) -> list[dict[str, str]]:
    """A run's launches (``launches.csv``: start epoch, the checkpoint it resumed from, the commit), in order; none
    where the file is missing."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def launches_section(runs: list[Run]) -> list[str]:
    """Each launch of each run that recorded them: where it started, from which checkpoint, with which code."""
    lines = ["", "## Launches"]
    recorded = [run for run in runs if run.launches]
    if recorded:
        lines += ["", "| run | start epoch | resumed from | commit |", "|---|---|---|---|"]
    for run in recorded:
        for launch in run.launches:
            dirty = " (uncommitted changes)" if launch.get("dirty") == "True" else ""
            lines.append(
                f"| {run.preset} seed {run.seed} | {int(launch['start_epoch']):,} | "
                f"{launch.get('checkpoint') or '(fresh start)'} | {launch.get('commit', '')[:7]}{dirty} |"
            )
    unrecorded = [f"{run.preset} seed {run.seed}" for run in runs if not run.launches]
    if unrecorded:
        lines += ["", f"Ran before launches were recorded: {', '.join(unrecorded)}."]
    return lines


def pair_measures(run: Run, last_epoch: int) -> dict[str, float] | None:
    """The per-run numbers H1 compares (see the module docstring), or None where the run did not reach
    ``last_epoch`` or has no unlearned sweep at it."""
    if run.epochs < last_epoch or not run.blocks:
        return None
    end = run.sweeps.get(last_epoch, {}).get("unlearned_deterministic")
    if end is None or not end[1]:
        return None
    curve = [s["unlearned_deterministic"] for e, s in sorted(run.sweeps.items()) if "unlearned_deterministic" in s]
    last = run.blocks[-1]["learned"]
    blocks = [b["learned"][0] / b["learned"][1] for b in run.blocks if b["learned"][1]]
    return {
        f"learned, epochs {run.blocks[-1]['start']:,}-{run.blocks[-1]['end']:,}": last[0] / last[1],
        "learned, mean over blocks": float(np.mean(blocks)),
        f"unlearned sweep at {last_epoch:,}": end[0] / end[1],
        "unlearned curve, mean over its sweeps": float(np.mean([w / n for w, n in curve if n])),
    }


def paired_section(runs: list[Run], last_epoch: int) -> list[str]:
    """The H1 section of the report: each preset against its ``_no_curiosity`` twin, paired by seed."""
    lines = ["", "## Curiosity against none, paired by seed", ""]
    by_key = {(r.preset, r.seed): r for r in runs}
    twins = sorted({r.preset for r in runs if (f"{r.preset}_no_curiosity", r.seed) in by_key})
    if not twins:
        return [*lines, "No preset has runs of its `_no_curiosity` twin on the same seeds."]
    for preset in twins:
        twin = f"{preset}_no_curiosity"
        pairs = []
        for seed in sorted(s for p, s in by_key if p == preset and (twin, s) in by_key):
            a, b = by_key[(preset, seed)], by_key[(twin, seed)]
            ma, mb = pair_measures(a, last_epoch), pair_measures(b, last_epoch)
            if ma is not None and mb is not None:
                pairs.append((seed, a, b, ma, mb))
        lines += [f"### {preset} against {twin}", ""]
        if not pairs:
            lines += [f"No pair in which both runs reached epoch {last_epoch:,} with a sweep there.", ""]
            continue
        measures = list(pairs[0][3])
        lines += [
            "| seed | code (curiosity / none) | " + " | ".join(measures) + " |",
            "|---" * (len(measures) + 2) + "|",
        ]
        for seed, a, b, ma, mb in pairs:
            code = f"{'+'.join(c[:7] for c in a.commits) or '–'} / {'+'.join(c[:7] for c in b.commits) or '–'}"
            cells = [f"{ma[m]:.3f} − {mb[m]:.3f} = {ma[m] - mb[m]:+.3f}" for m in measures]
            lines.append(f"| {seed} | {code} | " + " | ".join(cells) + " |")
        groups = {"all pairs": pairs}
        for commit in sorted({a.commits for _, a, b, _, _ in pairs if a.commits and a.commits == b.commits}):
            groups[f"pairs whose both runs ran {'+'.join(c[:7] for c in commit)}"] = [
                p for p in pairs if p[1].commits == commit and p[2].commits == commit
            ]
        for name, group in groups.items():
            lines += ["", f"Over {name} ({len(group)}):", ""]
            if len(group) < 2:
                lines.append("- one pair: no test (the seed is the unit)")
                continue
            for m in measures:
                result: PairedComparison = paired_comparison(
                    {seed: ma[m] for seed, _, _, ma, _ in group},
                    {seed: mb[m] for seed, _, _, _, mb in group},
                    measure=m,
                )
                lines.append(f"- {result.summary()}")
        lines.append("")
    return lines


def core_hours_to(blocks: list[dict], level: float, which: str, cpu_per_epoch: float | None) -> str:
    """The first block at ``level`` on the ``learned`` goals (its training episodes) or the ``unlearned`` ones (the
    deterministic sweep at its end, ``curve``: (wins, goals) or None), with the core-hours to its end at
    ``cpu_per_epoch``; "not reached" where none is."""
    for b in blocks:
        wins, n = b["learned"] if which == "learned" else (b["curve"] or (0, 0))
        if n and wins / n >= level:
            hours = "" if cpu_per_epoch is None else f", {cpu_per_epoch * b['end'] / 3600:.2f} core-h"
            return f"{b['start']:,}-{b['end']:,}{hours}"
    return "not reached"


def random_rates(root: Path, fidelities: Sequence[str], episodes: int, seed: int) -> dict[str, dict[str, float]]:
    """A random policy's success per fidelity and split (learned = the training goals), kept in a JSON file."""
    path = root / "random_policy.json"
    saved = json.loads(path.read_text()) if path.exists() else {}
    vocab = vocabulary(3)
    for fidelity in fidelities:
        entry = saved.get(fidelity)
        if entry is not None and entry.get("episodes") == episodes and entry.get("seed") == seed:
            continue
        rates = {}
        for i, split in enumerate(("train", "test")):
            per_verb = random_policy_success(
                episodes, seed=seed + 7 + i, vocabulary=vocab, fidelity=fidelity, split=split
            )
            rates[split] = float(np.mean(list(per_verb.values())))  # the verbs are sampled uniformly
        saved[fidelity] = {"episodes": episodes, "seed": seed, **rates}
        path.write_text(json.dumps(saved, indent=1) + "\n")
    return saved


def pack(run_dir: Path, target: Path) -> None:
    """Copy a run's CSVs (gzip), config and time file into ``target``."""
    target.mkdir(parents=True, exist_ok=True)
    for name in ("episodes.csv", "scalars.csv"):
        src = run_dir / name
        if not src.exists():
            raise FileNotFoundError(f"{str(src)!r} is missing")
        with src.open("rb") as f_in, gzip.open(target / f"{name}.gz", "wb", compresslevel=9) as f_out:
            shutil.copyfileobj(f_in, f_out)
    for name in ("config.yaml", "launches.csv"):
        if (run_dir / name).exists():
            shutil.copyfile(run_dir / name, target / name)
    if (run_dir / "time.txt").exists():  # its command line names the machine's folders: keep the last parts only
        text = (run_dir / "time.txt").read_text()
        (target / "time.txt").write_text(strip_local_paths(text))


def strip_local_paths(text: str) -> str:
    """``/a/b/python -m x hydra.run.dir=/c/d/run`` -> ``python -m x hydra.run.dir=run``: every absolute path in
    ``text`` reduced to its last part."""
    return re.sub(r"(?<![\w.])/(?:[^\s/\"']+/)+([^\s/\"']+)", r"\1", text)


def report(runs: list[Run], random: dict[str, dict[str, float]], block: int, last_epoch: int = 10_000) -> str:
    lines = ["# Development per preset", ""]
    lines.append("A uniformly random policy on the same goals (its arena per fidelity):")
    lines.append("")
    for fidelity, r in random.items():
        n = r["episodes"]
        lines.append(
            f"- {fidelity}: learned goals {rate(round(r['train'] * n), n)}, unlearned goals {rate(round(r['test'] * n), n)}"
        )
    lines += ["", f"## Success on the learned goals per {block:,}-epoch block (training episodes)", ""]
    ends = sorted({b["end"] for run in runs for b in run.blocks})
    header = "| epochs | " + " | ".join(f"{run.preset} seed {run.seed}" for run in runs) + " |"
    lines += [header, "|---" * (len(runs) + 1) + "|"]
    for end in ends:
        cells = []
        for run in runs:
            b = next((b for b in run.blocks if b["end"] == end), None)
            cells.append(rate(*b["learned"]) if b else "")
        start = next(b["start"] for run in runs for b in run.blocks if b["end"] == end)
        lines.append(f"| {start:,}-{end:,} | " + " | ".join(cells) + " |")
    lines += ["", f"## The unlearned goals' test (one episode every 50 epochs) per {block:,}-epoch block", ""]
    lines += [header, "|---" * (len(runs) + 1) + "|"]
    for end in ends:
        cells = []
        for run in runs:
            b = next((b for b in run.blocks if b["end"] == end), None)
            cells.append(f"{b['test'][0]}/{b['test'][1]}" if b else "")
        start = next(b["start"] for run in runs for b in run.blocks if b["end"] == end)
        lines.append(f"| {start:,}-{end:,} | " + " | ".join(cells) + " |")
    lines += ["", "## Sweeps: every goal once", ""]
    lines += [
        "| run | epoch | learned, deterministic | learned, stochastic | unlearned, deterministic | unlearned, stochastic |",
        "|---|---|---|---|---|---|",
    ]
    for run in runs:
        for epoch, s in sorted(run.sweeps.items()):
            cells = [
                rate(*s.get(k, (0, 0)))
                for k in (
                    "learned_deterministic",
                    "learned_stochastic",
                    "unlearned_deterministic",
                    "unlearned_stochastic",
                )
            ]
            lines.append(f"| {run.preset} seed {run.seed} | {epoch:,} | " + " | ".join(cells) + " |")
    lines += ["", "## Cost", ""]
    levels = [(which, level) for which in ("learned", "unlearned") for level in (0.3, 0.5)]
    lines += [
        "Each level: the first block at it (the learned goals' training episodes, or the unlearned goals' "
        "deterministic sweep at the block's end), and the core-hours to the block's end at the run's mean CPU time "
        "per epoch (from its own `time.txt`). A run that swept the unlearned goals only every 5,000 epochs "
        "(those before the unlearned curve) gives the first swept block at the level, which may lie after the first "
        "block that reached it.",
        "",
        "| run | epochs | wall time | CPU time | epochs/s | "
        + " | ".join(f"{which} ≥ {level}" for which, level in levels)
        + " |",
        "|---" * (5 + len(levels)) + "|",
    ]
    for run in runs:
        eps = run.epochs / run.wall_s if run.wall_s else None
        cpu_per_epoch = run.cpu_s / run.epochs if run.cpu_s else None
        reached = [core_hours_to(run.blocks, level, which, cpu_per_epoch) for which, level in levels]
        lines.append(
            f"| {run.preset} seed {run.seed} | {run.epochs:,} | "
            f"{f'{run.wall_s / 3600:.2f} h' if run.wall_s else '–'} | {f'{run.cpu_s / 3600:.2f} h' if run.cpu_s else '–'} | "
            f"{f'{eps:.2f}' if eps else '–'} | " + " | ".join(reached) + " |"
        )
    lines += launches_section(runs)
    lines += paired_section(runs, last_epoch)
    return "\n".join(lines) + "\n"


def figure(runs: list[Run], random: dict[str, dict[str, float]], block: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = [p for p in PRESET_FIDELITY if any(r.preset == p for r in runs)]
    presets += sorted({r.preset for r in runs} - set(presets))
    fig, axes = plt.subplots(1, len(presets), figsize=(4.2 * len(presets), 3.8), sharey=True, squeeze=False)
    colour = {seed: i for i, seed in enumerate(sorted({r.seed for r in runs}))}
    for ax, preset in zip(axes[0], presets, strict=True):
        for run in (r for r in runs if r.preset == preset):
            i = colour[run.seed]
            ends = [b["end"] for b in run.blocks]
            learned = [b["learned"][0] / max(1, b["learned"][1]) for b in run.blocks]
            test = [b["test"][0] / max(1, b["test"][1]) for b in run.blocks]
            ax.plot(ends, learned, "o-", color=f"C{i}", ms=3, label=f"seed {run.seed}: learned goals")
            ax.plot(ends, test, "s:", color=f"C{i}", ms=3, alpha=0.7, label=f"seed {run.seed}: unlearned (test)")
            for epoch, s in sorted(run.sweeps.items()):
                wins, n = s.get("unlearned_deterministic", (0, 0))
                if n:
                    ax.plot([epoch], [wins / n], "*", color=f"C{i}", ms=10)
        fidelity = PRESET_FIDELITY.get(preset)
        if fidelity in random:
            ax.axhline(random[fidelity]["train"], color="grey", ls="--", lw=1, label="random policy, learned")
        ax.set_title(f"{preset} ({fidelity})", fontsize=10)
        ax.set_xlabel("epoch (end of block)")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[0][0].set_ylabel(f"success per {block:,}-epoch block")
    fig.text(0.5, 0.005, "stars: deterministic sweep of the unlearned goals", ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("root", type=Path, help="the folder of <preset>/seed<N>/ runs")
    parser.add_argument("--block", type=positive_int, default=1000)
    parser.add_argument("--epochs", type=positive_int, default=10_000, help="the last epoch the report reads")
    parser.add_argument("--random-episodes", type=positive_int, default=600)
    parser.add_argument("--random-seed", type=nonnegative_int, default=0)
    parser.add_argument("--pack", type=Path, default=None, help="a run folder to copy into the layout first")
    parser.add_argument("--preset", default=None, help="with --pack: the preset's folder name")
    parser.add_argument("--seed", type=nonnegative_int, default=None, help="with --pack: the run's seed")
    args = parser.parse_args()
    if args.pack is not None:
        if args.preset is None or args.seed is None:
            parser.error("--pack needs --preset and --seed")
        if not args.pack.is_dir():
            parser.error(f"no run folder {str(args.pack)!r}")
        pack(args.pack, args.root / args.preset / f"seed{args.seed}")
    folders = sorted(args.root.glob("*/seed*"))
    if not folders:
        parser.error(f"no <preset>/seed<N>/ folders under {str(args.root)!r}")
    order = {p: i for i, p in enumerate(PRESET_FIDELITY)}
    runs = [
        read_run(f, f.parent.name, int(f.name.removeprefix("seed")), args.block, args.epochs)
        for f in sorted(folders, key=lambda f: (order.get(f.parent.name, 99), f.parent.name, f.name))
    ]
    fidelities = sorted({PRESET_FIDELITY.get(r.preset, "improved") for r in runs})
    random = random_rates(args.root, fidelities, args.random_episodes, args.random_seed)
    random = {f: random[f] for f in fidelities}
    text = report(runs, random, args.block, args.epochs)
    print(text)
    (args.root / "development.md").write_text(text)
    figure(runs, random, args.block, args.root / "development.png")
    print(f"wrote {args.root / 'development.md'} and {args.root / 'development.png'}")


if __name__ == "__main__":
    main()
