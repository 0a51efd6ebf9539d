"""Ship a measured development run's final weights as the package's robot (:mod:`torchrl_cdd.pretrained`).

Copies ``<run>/weights.pt`` (the compact weights a complete run writes) to ``torchrl_cdd/pretrained/robot.pt``
unchanged, and writes its card ``robot.json``: the run's preset, seed, epochs and commits (read from the weights'
provenance), the folder of its committed rows, the weights' SHA-256, and the success rates measured in the run,
recounted from those committed rows (``episodes.csv``, as ``development_report.py`` counts them):

* ``learned_training_<first>_<last>``: the training episodes on learned goals over the last ``--block`` epochs
  (``learned_training_9001_10000``);
* ``learned_sweep_deterministic``, ``learned_sweep_stochastic``, ``unlearned_sweep_deterministic`` and
  ``unlearned_sweep_stochastic``: the sweep of every goal of each split once at the last epoch;
* ``per_verb``: the first and the third of these by verb.

Each is ``{"wins": W, "n": N, "rate": W / N}``. The run must have completed its epochs (a ``weights.pt``) and its
committed rows must end at the weights' epoch.

It then plays the shipped weights as ``python -m torchrl_cdd.play --pretrained --split all --deterministic`` and
``--split test --deterministic`` do (:func:`torchrl_cdd.play.replay_split`) and records what they print, with the
machine they ran on, under ``replay``. Both replay the run's full sweep at its last epoch (the second plays the
learned goals first without reporting them), so on the machine that trained it both must equal the deterministic
sweeps above, or the script stops.

    python benchmarks/ship_robot.py <run folder> --rows docs/_static/development/fast/seed4
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
from pathlib import Path
from typing import Any

import torch
from _cli import positive_int
from development_report import read_run

from torchrl_cdd.analysis.curves import load_run
from torchrl_cdd.analysis.verbs import verb_rates
from torchrl_cdd.play import replay_split
from torchrl_cdd.pretrained import ROBOT_CARD, ROBOT_WEIGHTS, file_sha256
from torchrl_cdd.trainers.trained_agent import load_agent
from torchrl_cdd.trainers.weights import load_weights

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DATA = ROOT / "torchrl_cdd" / "pretrained"


def _rate(wins_n: tuple[int, int]) -> dict[str, Any]:
    wins, n = wins_n
    return {"wins": wins, "n": n, "rate": round(wins / n, 4)}


def measured_rates(rows: Path, *, preset: str, seed: int, epochs: int, block: int) -> dict[str, dict[str, Any]]:
    """The success rates of the card (module docstring), recounted from a run's committed rows."""
    run = read_run(rows, preset, seed, block, epochs)
    if run.epochs != epochs:
        raise ValueError(f"the rows in {str(rows)!r} end at epoch {run.epochs:,}, the weights at {epochs:,}")
    sweep = run.sweeps.get(epochs, {})
    missing = [k for k in ("learned_deterministic", "unlearned_deterministic") if k not in sweep]
    if missing:
        raise ValueError(f"the rows in {str(rows)!r} hold no {', '.join(missing)} sweep at epoch {epochs:,}")
    last = run.blocks[-1]
    training = f"learned_training_{last['start']}_{last['end']}"
    out: dict[str, Any] = {training: _rate(last["learned"])}
    out.update({f"{key.split('_')[0]}_sweep_{key.split('_')[1]}": _rate(value) for key, value in sorted(sweep.items())})
    by_verb = verb_rates(load_run(rows), block=block)  # the per-verb table's own counts (analysis/verbs.py)
    if by_verb.last_epoch != epochs or by_verb.sweep_epoch != epochs:
        raise ValueError(f"the rows in {str(rows)!r} do not end with a sweep at epoch {epochs:,}")
    out["per_verb"] = {
        training: {verb: _rate(counts) for verb, counts in by_verb.learned.items()},
        "unlearned_sweep_deterministic": {verb: _rate(counts) for verb, counts in by_verb.unlearned.items()},
    }
    return out


def robot_card(weights: Path, rows: Path, *, block: int = 1000) -> dict[str, Any]:
    """The card of the weights file ``weights`` whose run's rows are committed in ``rows`` (relative to the
    repository's root)."""
    if rows.is_absolute():
        raise ValueError(f"--rows {str(rows)!r}: give the committed rows' folder relative to the repository")
    provenance = load_weights(weights)["provenance"]
    preset, seed, epochs = provenance["preset"], int(provenance["seed"]), int(provenance["epochs"])
    commits = list(dict.fromkeys(launch["commit"] for launch in provenance["launches"] if launch.get("commit")))
    return {
        "preset": preset,
        "seed": seed,
        "epochs": epochs,
        "fidelity": provenance["fidelity"],
        "commits": commits,
        "rows": rows.as_posix(),
        "weights_sha256": file_sha256(weights),
        "measured": measured_rates(ROOT / rows, preset=preset, seed=seed, epochs=epochs, block=block),
    }


def machine() -> str:
    """This machine in words: its CPU model and core count."""
    try:
        cpuinfo = Path("/proc/cpuinfo").read_text()
        model = next(line.split(":", 1)[1].strip() for line in cpuinfo.splitlines() if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor() or platform.machine()
    return f"{model}, {os.cpu_count()} cores, one thread"


def replay_rates(weights: Path) -> dict[str, Any]:
    """What ``play --split all|test --deterministic`` gives for ``weights``, per split (module docstring)."""
    torch.set_num_threads(1)
    loaded = load_agent(weights)
    out: dict[str, Any] = {"machine": machine()}
    for split in ("all", "test"):
        rows = replay_split(loaded, split, deterministic=True)
        for name in ("train", "test"):
            part = [film.success for s, film in rows if s == name]
            if part:
                out[f"{split}/{'learned' if name == 'train' else 'unlearned'}"] = _rate((sum(part), len(part)))
    return out


def check_replay(card: dict[str, Any]) -> None:
    """Stop where a replay differs from the run's recorded sweep (module docstring)."""
    measured, replay = card["measured"], card["replay"]
    for key in ("all/learned", "all/unlearned", "test/unlearned"):
        recorded = measured[f"{key.split('/')[1]}_sweep_deterministic"]
        if replay[key]["wins"] != recorded["wins"]:
            raise SystemExit(
                f"error: the replay {key} gives {replay[key]}, the run recorded {recorded}: another machine or code "
                "that changed a number"
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a complete run's folder (its weights.pt)")
    parser.add_argument("--rows", type=Path, required=True, help="the run's committed rows, relative to the repo")
    parser.add_argument("--block", type=positive_int, default=1000, help="the last block's length in epochs")
    parser.add_argument("--out", type=Path, default=PACKAGE_DATA, help="where robot.pt and robot.json go")
    args = parser.parse_args()
    weights = args.run / "weights.pt"
    if not weights.is_file():
        print(f"error: {str(args.run)!r} holds no weights.pt (the run did not complete)", file=sys.stderr)
        return 2
    card = robot_card(weights, args.rows, block=args.block)
    card["replay"] = replay_rates(weights)
    check_replay(card)
    shutil.copyfile(weights, args.out / ROBOT_WEIGHTS)
    (args.out / ROBOT_CARD).write_text(json.dumps(card, indent=2) + "\n")
    print(json.dumps(card, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
