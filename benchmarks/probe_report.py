"""Why the development flattens, per probe: one table of what each probe learned, what it cost, and what its learner
saw.

Reads ``<root>/<probe>/`` folders (as ``development_report.py --pack`` writes them: ``episodes.csv.gz``,
``scalars.csv.gz``, ``config.yaml``, ``time.txt``, ``launches.csv``) and writes ``<root>/probes.md``:

* per probe and block of ``--block`` epochs: the training episodes' success on the learned goals, and the unlearned
  curve (the deterministic sweep of every unlearned goal at the block's end, where the run has one);
* per block and verb, the learned goals' success (does a verb the policy fails on ever start?), and per verb, per
  colour and per shape over the probe's last block;
* at each block's end: α, the policy's entropy, the critics' spread over actions (``train/q_action_spread``), the
  curiosity's and the reward's size per step (``train/intrinsic_reward``, ``train/extrinsic_reward``) and the
  batch's winning episodes (``train/batch_wins``), each the mean of the block's last logged 100 epochs;
* the cost: CPU hours (``time.txt``), and the core-hours to the first block at 0.3 and at 0.5 on the learned goals
  and on the unlearned curve, at the run's mean CPU time per epoch.

    python benchmarks/probe_report.py docs/_static/development/probes --pack <run folder> --name fast_te0 --keys "..."
    python benchmarks/probe_report.py docs/_static/development/probes

``--verbs-of`` prints, for measured run folders instead, only the per-verb table of each (no ``probes.md``)::

    python benchmarks/probe_report.py --verbs-of docs/_static/development/fast/seed* --block 2500

``--pack`` copies a probe's folder first (as ``development_report.py --pack`` does, local paths stripped from
``time.txt``) and records its keys in ``<root>/<name>/keys.txt``.
"""

from __future__ import annotations

import argparse
import shutil
from collections import defaultdict
from pathlib import Path

from _cli import positive_int
from development_report import core_hours_to, pack, parse_time_file, rate
from paper_run_report import read_rows

from torchrl_cdd.language import COLOURS, SHAPES, VERBS

#: the diagnostics of each block's end, by their dashboard tag
DIAGNOSTICS = {
    "α": "train/alpha",
    "entropy": "train/entropy",
    "Q spread": "train/q_action_spread",
    "curiosity/step": "train/intrinsic_reward",
    "reward/step": "train/extrinsic_reward",
    "batch wins": "train/batch_wins",
}
LEVELS = (0.3, 0.5)


def _blocks(rows: list[dict[str, str]], block: int) -> tuple[int, list[dict]]:
    train = [(int(r["epoch"]), int(r["success"])) for r in rows if r["phase"] == "train" and r["is_exception"] == "0"]
    last = max(e for e, _ in train)
    curve: dict[int, list[int]] = defaultdict(list)
    for r in rows:
        if r["phase"] == "sweep_deterministic" and r["split"] == "test":
            curve[int(r["epoch"])].append(int(r["success"]))
    out = []
    for start in range(0, last, block):
        end = min(start + block, last)
        b = [s for e, s in train if start < e <= end]
        sweep = curve.get(end)
        out.append(
            {"start": start + 1, "end": end, "learned": (sum(b), len(b)), "curve": sweep and (sum(sweep), len(sweep))}
        )
    return last, out


def _diagnostics(scalars: list[dict[str, str]], end: int) -> dict[str, float | None]:
    out = {}
    for name, tag in DIAGNOSTICS.items():
        values = [float(r["value"]) for r in scalars if r["tag"] == tag and end - 100 < int(r["epoch"]) <= end]
        out[name] = sum(values) / len(values) if values else None
    return out


def _per_word(rows: list[dict[str, str]], start: int, end: int) -> dict[str, dict[str, tuple[int, int]]]:
    out: dict[str, dict[str, tuple[int, int]]] = {"verb": {}, "colour": {}, "shape": {}}
    names = {"verb": VERBS, "colour": COLOURS, "shape": SHAPES}
    for r in rows:
        if r["phase"] != "train" or r["is_exception"] != "0" or not start <= int(r["epoch"]) <= end:
            continue
        for kind in out:
            word = names[kind][int(r[kind])]
            wins, n = out[kind].get(word, (0, 0))
            out[kind][word] = (wins + int(r["success"]), n + 1)
    return {kind: {w: counts[w] for w in names[kind] if w in counts} for kind, counts in out.items()}


def verb_table(rows: list[dict[str, str]], blocks: list[dict]) -> list[str]:
    """A Markdown table: per block, the training episodes' success on the learned goals of each verb."""
    lines = ["| epochs | " + " | ".join(VERBS) + " |", "|" + "---|" * (len(VERBS) + 1)]
    for b in blocks:
        counts = _per_word(rows, b["start"], b["end"])["verb"]
        cells = [f"{counts[v][0] / counts[v][1]:.2f}" if v in counts else "–" for v in VERBS]
        lines.append(f"| {b['start']:,}-{b['end']:,} | " + " | ".join(cells) + " |")
    return lines


def probe_section(folder: Path, block: int) -> str:
    rows, scalars = read_rows(folder, "episodes.csv"), read_rows(folder, "scalars.csv")
    last, blocks = _blocks(rows, block)
    _, cpu_s = parse_time_file(folder / "time.txt")
    cpu_per_epoch = None if cpu_s is None else cpu_s / last
    keys = (folder / "keys.txt").read_text().strip() if (folder / "keys.txt").exists() else "?"
    cost = "no complete time record" if cpu_s is None else f"{cpu_s / 3600:.2f} CPU h for {last:,} epochs"
    lines = [f"## {folder.name}", "", f"Keys: `{keys}`; {last:,} epochs; {cost}.", ""]
    header = ["epochs", "learned (training episodes)", "unlearned curve", *DIAGNOSTICS]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for b in blocks:
        d = _diagnostics(scalars, b["end"])
        curve = "–" if b["curve"] is None else rate(*b["curve"])
        cells = [f"{b['start']:,}-{b['end']:,}", rate(*b["learned"]), curve]
        cells += ["–" if v is None else f"{v:.4g}" for v in d.values()]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Learned goals per block, by verb (a verb at 0.00 block after block is one the policy never found):",
        "",
    ]
    lines += verb_table(rows, blocks)
    start = blocks[-1]["start"]
    lines += ["", f"Learned goals over epochs {start:,}-{last:,}, by word:", ""]
    for kind, counts in _per_word(rows, start, last).items():
        lines.append(f"- {kind}: " + ", ".join(f"{w} {wins / n:.2f} (n={n})" for w, (wins, n) in counts.items()))
    lines += ["", "First block at each level (core-hours at the run's mean CPU time per epoch):", ""]
    for level in LEVELS:
        for which in ("learned", "unlearned"):
            lines.append(f"- {which} ≥ {level}: {core_hours_to(blocks, level, which, cpu_per_epoch)}")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("root", type=Path, nargs="?", help="the folder of probe folders")
    parser.add_argument("--block", type=positive_int, default=1000)
    parser.add_argument("--pack", type=Path, help="a probe's run folder to copy in first")
    parser.add_argument("--name", help="the probe's name (with --pack)")
    parser.add_argument("--keys", default="", help="the probe's config keys (with --pack)")
    parser.add_argument("--verbs-of", type=Path, nargs="+", help="run folders: print each one's per-verb table only")
    args = parser.parse_args()
    if args.verbs_of:
        for folder in args.verbs_of:
            try:
                rows = read_rows(folder, "episodes.csv")
            except FileNotFoundError as err:
                parser.error(str(err))
            print(f"{folder}:", *verb_table(rows, _blocks(rows, args.block)[1]), "", sep="\n")
        return
    if args.root is None:
        parser.error("give the folder of probe folders (or --verbs-of)")
    if args.pack is not None:
        if not args.name:
            parser.error("--pack needs --name")
        target = args.root / args.name
        pack(args.pack, target)
        if (args.pack / "launches.csv").exists():
            shutil.copyfile(args.pack / "launches.csv", target / "launches.csv")
        (target / "keys.txt").write_text(args.keys + "\n")
    folders = sorted(p for p in args.root.iterdir() if p.is_dir() and list(p.glob("episodes.csv*")))
    if not folders:
        parser.error(f"no probe folders under {str(args.root)!r}")
    text = "# Probes\n\n" + "\n".join(probe_section(f, args.block) for f in folders)
    (args.root / "probes.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
