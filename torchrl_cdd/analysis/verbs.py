"""Success by verb at the end of a run, per robot and over the robots of a condition (the per-verb table that
``python -m torchrl_cdd.analysis figures`` writes beside paper Fig. 3 and Fig. 4 ("Rolling success-rates for
unlearned goals", per action category)).

Two measures per verb, each counted from the run's ``episodes.csv`` (docs/training.rst):

* **learned**: the training episodes on learned goals (exception goals left out) over the run's last ``block``
  epochs, the episodes the run itself played;
* **unlearned**: the deterministic sweep of every unlearned goal at the run's last sweep epoch (every goal once,
  20 per verb in the paper's vocabulary), the measure that does not depend on which goals the run happened to draw.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from torchrl_cdd.analysis.curves import Run
from torchrl_cdd.language import VERBS

__all__ = ["VerbRates", "verb_rates", "verb_table"]


@dataclass(frozen=True)
class VerbRates:
    """One robot's per-verb success at the end of its run: verb name -> (wins, episodes)."""

    name: str
    last_epoch: int
    learned: dict[str, tuple[int, int]]
    unlearned: dict[str, tuple[int, int]]
    #: the epoch of the unlearned sweep counted (None where the run has none)
    sweep_epoch: int | None


def _count(verbs: np.ndarray, success: np.ndarray) -> dict[str, tuple[int, int]]:
    return {VERBS[v]: (int(success[verbs == v].sum()), int((verbs == v).sum())) for v in np.unique(verbs).tolist()}


def verb_rates(run: Run, *, block: int = 1000) -> VerbRates:
    """The per-verb measures of one run (module docstring)."""
    if block < 1:
        raise ValueError(f"block must be positive, got {block}")
    e = run.episodes
    train = (e.phase == "train") & ~e.is_exception
    if not train.any():
        raise ValueError(f"{run.path}: no training episodes on learned goals")
    last = int(e.epoch[train].max())
    recent = train & (e.epoch > last - block)
    sweep = (e.phase == "sweep_deterministic") & (e.split == "test")
    sweep_epoch = int(e.epoch[sweep].max()) if sweep.any() else None
    final = sweep & (e.epoch == sweep_epoch)
    return VerbRates(
        name=run.name,
        last_epoch=last,
        learned=_count(e.verb[recent], e.success[recent]),
        unlearned=_count(e.verb[final], e.success[final]) if sweep_epoch is not None else {},
        sweep_epoch=sweep_epoch,
    )


def _cell(rates: Sequence[tuple[int, int] | None]) -> str:
    """``52 % (41-63)``: the mean over robots of each robot's rate, and the lowest and highest robot."""
    values = [100 * w / n for w, n in (r for r in rates if r is not None) if n]
    if not values:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.0f} %"
    return f"{np.mean(values):.0f} % ({min(values):.0f}-{max(values):.0f})"


def verb_table(conditions: dict[str, Sequence[Run]], *, block: int = 1000) -> str:
    """A markdown table: per condition and verb, the learned and unlearned measures' mean over robots and their
    range (module docstring), and a last row over all verbs."""
    lines = [
        f"| condition | robots | verb | learned, last {block:,} epochs | unlearned, last sweep |",
        "|---|---|---|---|---|",
    ]
    for name, runs in conditions.items():
        robots = [verb_rates(run, block=block) for run in runs]
        epochs = sorted({r.last_epoch for r in robots})
        sweeps = sorted({r.sweep_epoch for r in robots if r.sweep_epoch is not None})
        where = f"{len(robots)} (epochs {'/'.join(f'{x:,}' for x in epochs)}; sweeps at {'/'.join(f'{x:,}' for x in sweeps) or '–'})"
        verbs = [v for v in VERBS if any(v in r.learned for r in robots)]
        for verb in [*verbs, "all"]:
            if verb == "all":
                learned = [_total(r.learned) for r in robots]
                unlearned = [_total(r.unlearned) if r.unlearned else None for r in robots]
            else:
                learned = [r.learned.get(verb) for r in robots]
                unlearned = [r.unlearned.get(verb) for r in robots]
            lines.append(f"| {name} | {where} | {verb} | {_cell(learned)} | {_cell(unlearned)} |")
            where = ""
    return "\n".join(lines) + "\n"


def _total(counts: dict[str, tuple[int, int]]) -> tuple[int, int]:
    return sum(w for w, _ in counts.values()), sum(n for _, n in counts.values())
