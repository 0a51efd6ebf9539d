"""Plain results files for every run, so that analysis needs no TensorBoard.

* ``episodes.csv``: one row per episode run (training, the periodic generalisation test, full sweeps), with
  columns :data:`EPISODE_COLUMNS`.
* ``scalars.csv``: ``epoch,tag,value`` for losses, curiosity, alpha, timings...

On resume, :meth:`ResultsWriter.truncate` drops the rows written after the checkpoint's epoch, so the files stay
consistent with the resumed state.
"""

from __future__ import annotations

import csv
import os
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import astuple, dataclass, fields
from pathlib import Path

__all__ = ["EpisodeRecord", "EPISODE_COLUMNS", "ResultsWriter", "RollingSuccess"]


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode's outcome (the commanded goal's indices; ``split`` is the commanded goal's split)."""

    epoch: int
    phase: str  # "train", "test", "sweep_deterministic", "sweep_stochastic"
    verb: int
    colour: int
    shape: int
    split: str  # "train" or "test"
    is_exception: int
    success: int
    reward: float
    steps: int


EPISODE_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(EpisodeRecord))
SCALAR_COLUMNS: tuple[str, ...] = ("epoch", "tag", "value")


class ResultsWriter:
    """Appends episode and scalar rows to CSV files in a run directory."""

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.episodes_path = self.run_dir / "episodes.csv"
        self.scalars_path = self.run_dir / "scalars.csv"
        for path, header in ((self.episodes_path, EPISODE_COLUMNS), (self.scalars_path, SCALAR_COLUMNS)):
            if not path.exists():
                with path.open("w", newline="") as f:
                    csv.writer(f).writerow(header)

    def episodes(self, records: Iterable[EpisodeRecord]) -> None:
        with self.episodes_path.open("a", newline="") as f:
            writer = csv.writer(f)
            for r in records:
                writer.writerow(astuple(r))

    def scalars(self, epoch: int, values: Mapping[str, float]) -> None:
        with self.scalars_path.open("a", newline="") as f:
            writer = csv.writer(f)
            for tag, value in values.items():
                writer.writerow((epoch, tag, f"{float(value):.6g}"))

    def sizes(self) -> tuple[int, int]:
        """The byte sizes of ``episodes.csv`` and ``scalars.csv`` now (for :meth:`truncate_to`)."""
        return self.episodes_path.stat().st_size, self.scalars_path.stat().st_size

    def truncate_to(self, sizes: tuple[int, int]) -> None:
        """Drop every row appended since :meth:`sizes` returned ``sizes`` (an interrupted evaluation's)."""
        for path, size in zip((self.episodes_path, self.scalars_path), sizes, strict=True):
            with path.open("r+b") as f:
                f.truncate(size)

    def truncate(self, last_epoch: int) -> None:
        """Keep only rows with ``epoch <= last_epoch`` (used when resuming from a checkpoint)."""
        for path in (self.episodes_path, self.scalars_path):
            with path.open(newline="") as f:
                rows = list(csv.reader(f))
            kept = [rows[0]] + [r for r in rows[1:] if r and int(r[0]) <= last_epoch]
            tmp = path.with_suffix(".csv.tmp")
            with tmp.open("w", newline="") as f:
                csv.writer(f).writerows(kept)
            os.replace(tmp, path)


class RollingSuccess:
    """A rolling success rate over the last ``window`` outcomes (the reference's ``save_dicts`` uses 500)."""

    def __init__(self, window: int = 500) -> None:
        if window <= 0:
            raise ValueError(f"window must be positive, got {window}")
        self._values: deque[int] = deque(maxlen=window)

    def add(self, success: bool | int) -> None:
        self._values.append(int(bool(success)))

    @property
    def count(self) -> int:
        return len(self._values)

    @property
    def rate(self) -> float:
        return sum(self._values) / len(self._values) if self._values else float("nan")

    def state_dict(self) -> dict:
        return {"values": list(self._values), "window": self._values.maxlen}

    def load_state_dict(self, state: Mapping) -> None:
        self._values = deque(state["values"], maxlen=state["window"])
