"""Rolling success curves from training runs: per verb, learned vs unlearned goals, exception goals, across seeds.

The input is a run directory's ``episodes.csv`` (one row per episode; header
``epoch,phase,verb,colour,shape,split,is_exception,success,reward,steps``). The curves follow the reference's
logging and plotting (reference_code.rst §4.8):

* **Learned goals** are the training episodes (``phase == "train"``), **unlearned goals** the generalisation
  tests (``phase == "test"``, one every 50 epochs). Per verb, the exception goals are left out (the reference
  logs them to ``wins_exception``, not to ``wins_<VERB>``); the ``"all"`` curve keeps them (``wins_all``).
* **Rolling window.** The reference keeps one list per verb with one entry per episode of the phase (``None``
  for the other verbs) and averages the non-``None`` entries among the last ``window`` entries; at a ``None``
  entry it repeats the previous value, and before the verb's first episode the value is 0. So the window counts
  *episodes of the phase*, all verbs together: 500 training episodes (= 500 epochs), or 500 generalisation tests
  (about 25,000 epochs). :func:`rolling_success` does exactly that and then reads the curve on a common epoch
  axis, holding the last value (``window_over="subset"`` instead counts only the subset's own episodes).
* **Windows.** 500 for the success curves, 3,000 for the exception curves of the figures, 10,000 for the
  exception curves fed to the U-shape score (reference_code.rst §4.8, §5.1).
* **Across seeds**, the median and a 99% band: the 0.5% and 99.5% quantiles over robots, NaN-aware
  (``np.nanquantile``), as the reference's ``get_quantiles`` with ``levels=[99]``.
* **Combined curve** = (1 x learned + 2 x unlearned) / 3, because the test set is twice the training set. By
  default it is formed per robot and its band taken across robots; ``combine="quantiles"`` reproduces the
  reference, which averaged the two curves' quantiles instead (a weighted mean of quantiles is not a quantile
  of the weighted mean, so the two bands differ slightly). The reference also interpolated the test curve
  linearly between tests; here every curve is a step function that holds its last value.

After a run's last recorded epoch its curves are NaN, so robots of unequal length (a run still in progress) can
share one axis.
"""

from __future__ import annotations

import csv
import gzip
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from torchrl_cdd.language import COLOURS, SHAPES, VERBS, verb_index

__all__ = [
    "EPISODE_COLUMNS",
    "PHASES",
    "Episodes",
    "Run",
    "SuccessCurves",
    "Band",
    "ConditionCurves",
    "read_episodes",
    "write_episodes",
    "load_run",
    "find_runs",
    "load_runs",
    "load_conditions",
    "epoch_axis",
    "rolling_success",
    "combine_train_test",
    "success_curves",
    "quantile_band",
    "condition_curves",
    "exception_curves",
]

#: Columns of ``episodes.csv`` (docs/training.rst).
EPISODE_COLUMNS: tuple[str, ...] = (
    "epoch",
    "phase",
    "verb",
    "colour",
    "shape",
    "split",
    "is_exception",
    "success",
    "reward",
    "steps",
)
#: Values of the ``phase`` column.
PHASES: tuple[str, ...] = ("train", "test", "sweep_deterministic", "sweep_stochastic")
_SPLITS = ("train", "test")

Subset = int | str  # a verb index, a verb name, "all" or "exception"
Group = Literal["learned", "unlearned", "combined", "exception"]


@dataclass(frozen=True)
class Episodes:
    """The columns of an ``episodes.csv`` as numpy arrays of one length (docs/training.rst).

    ``verb``, ``colour``, ``shape`` are the commanded goal's indices; ``is_exception`` and ``success`` are bool.
    Build one with :meth:`from_columns` (which checks every column) or :func:`read_episodes`.
    """

    epoch: np.ndarray
    phase: np.ndarray
    verb: np.ndarray
    colour: np.ndarray
    shape: np.ndarray
    split: np.ndarray
    is_exception: np.ndarray
    success: np.ndarray
    reward: np.ndarray
    steps: np.ndarray

    def __len__(self) -> int:
        return int(self.epoch.shape[0])

    @classmethod
    def from_columns(cls, *, source: str = "episodes", **columns: Sequence | np.ndarray) -> Episodes:
        """Check and convert the columns; ``source`` names the data in error messages.

        Raises:
            ValueError: for a missing or unknown column, columns of different lengths, or a bad value.
        """
        missing = [c for c in EPISODE_COLUMNS if c not in columns]
        unknown = [c for c in columns if c not in EPISODE_COLUMNS]
        if missing or unknown:
            raise ValueError(f"{source}: missing columns {missing}, unknown columns {unknown}")
        lengths = {name: len(columns[name]) for name in EPISODE_COLUMNS}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"{source}: columns have different lengths {lengths}")

        def ints(name: str, low: int, high: int | None) -> np.ndarray:
            try:
                arr = np.asarray(columns[name], dtype=np.float64)
            except (TypeError, ValueError) as err:
                raise ValueError(f"{source}: column {name!r} is not numeric ({err})") from None
            if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr))):
                raise ValueError(f"{source}: column {name!r} must hold integers")
            arr = arr.astype(np.int64)
            bad = (arr < low) | ((arr >= high) if high is not None else False)
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                bounds = f"[{low}, {high})" if high is not None else f">= {low}"
                raise ValueError(f"{source}: row {i}: {name}={arr[i]} is outside {bounds}")
            return arr

        def words(name: str, allowed: Sequence[str]) -> np.ndarray:
            arr = np.asarray([str(v).strip() for v in columns[name]], dtype=object)
            bad = ~np.isin(arr, np.asarray(allowed, dtype=object))
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise ValueError(f"{source}: row {i}: {name}={arr[i]!r} is not one of {list(allowed)}")
            return arr

        reward = np.asarray(columns["reward"], dtype=np.float64)
        if np.any(np.isnan(reward)):
            raise ValueError(f"{source}: column 'reward' holds NaN at row {int(np.flatnonzero(np.isnan(reward))[0])}")
        return cls(
            epoch=ints("epoch", 0, None),
            phase=words("phase", PHASES),
            verb=ints("verb", 0, len(VERBS)),
            colour=ints("colour", 0, len(COLOURS)),
            shape=ints("shape", 0, len(SHAPES)),
            split=words("split", _SPLITS),
            is_exception=ints("is_exception", 0, 2).astype(bool),
            success=ints("success", 0, 2).astype(bool),
            reward=reward,
            steps=ints("steps", 0, None),
        )

    def select(self, mask: np.ndarray) -> Episodes:
        """The rows where ``mask`` is True, in order."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(self),):
            raise ValueError(f"mask must have shape ({len(self)},), got {mask.shape}")
        return Episodes(**{name: getattr(self, name)[mask] for name in EPISODE_COLUMNS})

    @property
    def last_epoch(self) -> int:
        """The largest epoch recorded (-1 when empty)."""
        return int(self.epoch.max()) if len(self) else -1

    def verbs(self, phases: Iterable[str] = ("train", "test")) -> tuple[int, ...]:
        """The verb indices commanded in the given phases, sorted."""
        mask = np.isin(self.phase, np.asarray(tuple(phases), dtype=object))
        return tuple(int(v) for v in np.unique(self.verb[mask]))

    @property
    def has_exceptions(self) -> bool:
        return bool(np.any(self.is_exception))


def _parse_flag(value: str) -> int:
    v = value.strip().lower()
    if v in ("1", "true"):
        return 1
    if v in ("0", "false"):
        return 0
    raise ValueError(f"expected 0/1, got {value!r}")


def read_episodes(path: str | Path) -> Episodes:
    """Read an ``episodes.csv`` (docs/training.rst), plain or gzip-compressed (``episodes.csv.gz``, as the
    committed runs under ``docs/_static/development/`` are). Column order is free; every column must be there.

    Raises:
        FileNotFoundError: if the file does not exist.
        ValueError: for a bad header or a bad value (the message names the file and line), or when the epochs of
            one phase go back (a file that holds a second run appended to the first, e.g. by a rerun without its
            checkpoint): such a file is refused rather than averaged.
    """
    path = Path(path)
    with gzip.open(path, "rt", newline="") if path.suffix == ".gz" else path.open(newline="") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path}: empty file, expected the header {','.join(EPISODE_COLUMNS)}") from None
        if sorted(header) != sorted(EPISODE_COLUMNS):
            raise ValueError(f"{path}: header {header} does not match {list(EPISODE_COLUMNS)}")
        index = {name: header.index(name) for name in EPISODE_COLUMNS}
        columns: dict[str, list] = {name: [] for name in EPISODE_COLUMNS}
        last_epoch: dict[str, int] = {}
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise ValueError(f"{path}:{line_no}: expected {len(header)} fields, got {len(row)}")
            try:
                for name in EPISODE_COLUMNS:
                    raw = row[index[name]]
                    if name in ("phase", "split"):
                        columns[name].append(raw)
                    elif name in ("is_exception", "success"):
                        columns[name].append(_parse_flag(raw))
                    elif name == "reward":
                        columns[name].append(float(raw))
                    else:
                        columns[name].append(int(raw))
            except ValueError as err:
                raise ValueError(f"{path}:{line_no}: column {name!r}: {err}") from None
            phase, epoch = columns["phase"][-1], columns["epoch"][-1]
            if epoch < last_epoch.get(phase, epoch):
                raise ValueError(
                    f"{path}:{line_no}: {phase!r} epochs go back from {last_epoch[phase]} to {epoch}: the file holds "
                    "more than one run (appended by a rerun?); refusing to mix them"
                )
            last_epoch[phase] = epoch
    return Episodes.from_columns(source=str(path), **columns)


def write_episodes(path: str | Path, episodes: Episodes) -> None:
    """Write ``episodes`` as an ``episodes.csv`` (docs/training.rst), e.g. for tests and examples."""
    with Path(path).open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(EPISODE_COLUMNS)
        for i in range(len(episodes)):
            writer.writerow(
                [
                    int(episodes.epoch[i]),
                    episodes.phase[i],
                    int(episodes.verb[i]),
                    int(episodes.colour[i]),
                    int(episodes.shape[i]),
                    episodes.split[i],
                    int(episodes.is_exception[i]),
                    int(episodes.success[i]),
                    repr(float(episodes.reward[i])),
                    int(episodes.steps[i]),
                ]
            )


@dataclass(frozen=True)
class Run:
    """One training run: its directory, a name (the directory name) and its episodes."""

    path: Path
    name: str
    episodes: Episodes


#: The names of a run's episodes file, in the order a folder is searched: a live run's, then a committed one's.
EPISODE_FILES: tuple[str, ...] = ("episodes.csv", "episodes.csv.gz")


def episodes_file(run_dir: str | Path) -> Path | None:
    """A run directory's episodes file (:data:`EPISODE_FILES`), or None."""
    return next((Path(run_dir) / n for n in EPISODE_FILES if (Path(run_dir) / n).is_file()), None)


def load_run(run_dir: str | Path) -> Run:
    """Load a run directory (it must hold ``episodes.csv`` or ``episodes.csv.gz``)."""
    run_dir = Path(run_dir)
    csv_path = episodes_file(run_dir)
    if csv_path is None:
        raise FileNotFoundError(f"{run_dir} is not a run directory: it has no episodes.csv")
    return Run(path=run_dir, name=run_dir.name, episodes=read_episodes(csv_path))


def find_runs(folder: str | Path) -> list[Path]:
    """Every run directory under ``folder`` (any directory holding an episodes file, :data:`EPISODE_FILES`,
    ``folder`` included), sorted.

    This finds the runs of a Hydra multirun (``<sweep_dir>/<job>/episodes.csv``) as well as hand-made layouts.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} is not a directory")
    return sorted({p.parent for name in EPISODE_FILES for p in folder.rglob(name) if p.is_file()})


def load_runs(folder: str | Path) -> list[Run]:
    """Load every run under ``folder`` (see :func:`find_runs`)."""
    runs = [load_run(p) for p in find_runs(folder)]
    if not runs:
        raise FileNotFoundError(f"no episodes.csv found under {folder}")
    return runs


def load_conditions(folder: str | Path) -> dict[str, list[Run]]:
    """Runs grouped by condition: each subfolder of ``folder`` is a condition, holding its runs at any depth.

    Runs that sit directly in ``folder`` (``folder/<run>/episodes.csv`` or ``folder/episodes.csv``) form one
    condition named after ``folder``. Conditions come back sorted by name.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} is not a directory")
    conditions: dict[str, list[Run]] = {}
    direct: list[Run] = []
    if episodes_file(folder) is not None:
        direct.append(load_run(folder))
    for child in sorted(p for p in folder.iterdir() if p.is_dir()):
        if episodes_file(child) is not None:
            direct.append(load_run(child))
            continue
        paths = find_runs(child)
        if paths:
            conditions[child.name] = [load_run(p) for p in paths]
    if direct:
        if folder.name in conditions:
            raise ValueError(f"{folder}: a condition subfolder is named like the folder itself ({folder.name!r})")
        conditions[folder.name] = direct
    if not conditions:
        raise FileNotFoundError(f"no episodes.csv found under {folder}")
    return dict(sorted(conditions.items()))


def epoch_axis(last_epoch: int) -> np.ndarray:
    """The common epoch axis 0, 1, ..., ``last_epoch``."""
    if last_epoch < 0:
        raise ValueError(f"last_epoch must be >= 0, got {last_epoch}")
    return np.arange(last_epoch + 1, dtype=np.int64)


def _phase_episodes(episodes: Episodes, phase: str, subset: Subset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The episodes of ``phase`` in epoch order (stable): their epochs, their success as float64 and whether each
    belongs to ``subset`` (see :func:`rolling_success`)."""
    in_phase = episodes.phase == phase
    order = np.argsort(episodes.epoch[in_phase], kind="stable")
    ep_epoch = episodes.epoch[in_phase][order]
    success = episodes.success[in_phase][order].astype(np.float64)
    exc = episodes.is_exception[in_phase][order]
    if subset == "all":
        member = np.ones(ep_epoch.shape, dtype=bool)
    elif subset == "exception":
        member = exc.copy()
    else:
        member = (episodes.verb[in_phase][order] == verb_index(subset)) & ~exc
    return ep_epoch, success, member


def _rolling_mean(
    success: np.ndarray, member: np.ndarray, window: int, window_over: Literal["phase", "subset"]
) -> np.ndarray:
    """The rolling success rate at each member episode (reference_code.rst §4.8), NaN at the others: the mean over
    the members among the last ``window`` episodes of the phase (``window_over="phase"``) or over the last
    ``window`` members (``"subset"``)."""
    if window_over == "phase":
        c_member = np.concatenate([[0.0], np.cumsum(member.astype(np.float64))])
        c_success = np.concatenate([[0.0], np.cumsum(success * member)])
        pos = np.arange(member.size)
        start = np.maximum(0, pos + 1 - window)
        count = c_member[pos + 1] - c_member[start]
        total = c_success[pos + 1] - c_success[start]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(member, total / np.where(count > 0, count, 1.0), np.nan)
    s = success[member]
    c = np.concatenate([[0.0], np.cumsum(s)])
    j = np.arange(s.size)
    start = np.maximum(0, j + 1 - window)
    at_pos = np.full(member.shape, np.nan)
    at_pos[member] = (c[j + 1] - c[start]) / (j + 1 - start)
    return at_pos


def rolling_success(
    episodes: Episodes,
    *,
    phase: str = "train",
    subset: Subset = "all",
    window: int = 500,
    epochs: np.ndarray | None = None,
    window_over: Literal["phase", "subset"] = "phase",
    initial: float = 0.0,
) -> np.ndarray:
    """One rolling success curve on an epoch axis (reference_code.rst §4.8, ``save_dicts``; see the module docstring).

    Args:
        episodes: the run's episodes.
        phase: which episodes ("train" for learned goals, "test" for unlearned goals, or a sweep phase).
        subset: "all" (every episode of the phase, exception goals included), "exception" (the exception goals
            only), or a verb index / name (that verb's episodes, exception goals left out).
        window: the rolling window, counted in episodes of the phase (``window_over="phase"``, the reference) or
            in episodes of the subset (``window_over="subset"``).
        epochs: the epoch axis to read the curve on (default: 0 ... the run's last epoch).
        window_over: what the window counts, see above.
        initial: the value before the subset's first episode (the reference's 0).

    Returns:
        float64 array, one value per entry of ``epochs``: the rolling success rate in [0, 1] of the last episode
        of the subset at or before that epoch; ``initial`` before the first; NaN after the run's last epoch.
    """
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 1:
        raise ValueError(f"window must be a positive int, got {window!r}")
    if phase not in PHASES:
        raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
    if window_over not in ("phase", "subset"):
        raise ValueError(f"window_over must be 'phase' or 'subset', got {window_over!r}")
    last = episodes.last_epoch
    axis = epoch_axis(max(last, 0)) if epochs is None else np.asarray(epochs)
    if axis.ndim != 1:
        raise ValueError(f"epochs must be 1-D, got shape {axis.shape}")
    if axis.size > 1 and np.any(np.diff(axis) < 0):
        raise ValueError("epochs must be sorted")

    ep_epoch, success, member = _phase_episodes(episodes, phase, subset)
    at_pos = _rolling_mean(success, member, window, window_over)

    # Hold the last value between member episodes.
    member_pos = np.flatnonzero(member)
    held = np.full(ep_epoch.shape, float(initial))
    if member_pos.size:
        last_member = np.searchsorted(member_pos, np.arange(ep_epoch.size), side="right") - 1
        seen = last_member >= 0
        held[seen] = at_pos[member_pos[last_member[seen]]]

    # Read on the epoch axis: the value after the last episode of the phase at or before each epoch.
    idx = np.searchsorted(ep_epoch, axis, side="right") - 1
    out = np.full(axis.shape, float(initial))
    out[idx >= 0] = held[idx[idx >= 0]]
    out[axis > last] = np.nan
    return out


def combine_train_test(
    train: np.ndarray | float, test: np.ndarray | float, *, train_weight: float = 1.0, test_weight: float = 2.0
) -> np.ndarray:
    """The combined success curve (1 x learned + 2 x unlearned) / 3 (reference_code.rst §4.8: the test set is twice as
    large as the training set)."""
    if train_weight < 0 or test_weight < 0 or train_weight + test_weight <= 0:
        raise ValueError(f"weights must be >= 0 with a positive sum, got {train_weight}, {test_weight}")
    train, test = np.asarray(train, dtype=np.float64), np.asarray(test, dtype=np.float64)
    if train.shape != test.shape:
        raise ValueError(f"train and test curves differ in shape: {train.shape} vs {test.shape}")
    return (train_weight * train + test_weight * test) / (train_weight + test_weight)


@dataclass(frozen=True)
class SuccessCurves:
    """One robot's rolling success curves on an epoch axis.

    ``learned``, ``unlearned`` and ``combined`` map a verb name (:data:`torchrl_cdd.language.VERBS`) or
    ``"all"`` to a curve; ``exception`` is the exception goals' curve (None when the run has none).
    """

    epochs: np.ndarray
    learned: dict[str, np.ndarray]
    unlearned: dict[str, np.ndarray]
    combined: dict[str, np.ndarray]
    exception: np.ndarray | None
    name: str = ""

    def group(self, group: Group) -> Mapping[str, np.ndarray]:
        """The curves of a group; ``"exception"`` gives ``{"exception": curve}`` (empty if there is none)."""
        if group == "exception":
            return {} if self.exception is None else {"exception": self.exception}
        if group not in ("learned", "unlearned", "combined"):
            raise ValueError(f"group must be learned, unlearned, combined or exception, got {group!r}")
        return getattr(self, group)


def success_curves(
    run: Run | Episodes,
    *,
    window: int = 500,
    exception_window: int = 3000,
    epochs: np.ndarray | None = None,
    window_over: Literal["phase", "subset"] = "phase",
    verbs: Sequence[int] | None = None,
) -> SuccessCurves:
    """Every curve of one run: per verb and "all", learned (phase train) and unlearned (phase test), their
    combination, and the exception goals (reference_code.rst §4.8; windows 500 and 3,000).

    ``verbs`` defaults to the verbs commanded in the run's train and test episodes.
    """
    episodes = run.episodes if isinstance(run, Run) else run
    name = run.name if isinstance(run, Run) else ""
    if len(episodes) == 0:
        raise ValueError(f"run {name!r} has no episodes")
    axis = epoch_axis(episodes.last_epoch) if epochs is None else np.asarray(epochs)
    verb_ids = episodes.verbs() if verbs is None else tuple(verb_index(v) for v in verbs)
    keys: list[Subset] = [*verb_ids, "all"]
    kwargs = {"window": window, "epochs": axis, "window_over": window_over}
    learned, unlearned, combined = {}, {}, {}
    for key in keys:
        label = key if isinstance(key, str) else VERBS[key]
        learned[label] = rolling_success(episodes, phase="train", subset=key, **kwargs)
        unlearned[label] = rolling_success(episodes, phase="test", subset=key, **kwargs)
        combined[label] = combine_train_test(learned[label], unlearned[label])
    exception = None
    if episodes.has_exceptions:
        exception = rolling_success(
            episodes, phase="train", subset="exception", window=exception_window, epochs=axis, window_over=window_over
        )
    return SuccessCurves(axis, learned, unlearned, combined, exception, name=name)


@dataclass(frozen=True)
class Band:
    """Median and a central quantile band of curves across robots (reference_code.rst §4.8: 99%, i.e. the 0.5% and
    99.5% quantiles)."""

    epochs: np.ndarray
    median: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    level: float
    n_seeds: int


def quantile_band(
    curves: np.ndarray | Sequence[np.ndarray], *, epochs: np.ndarray | None = None, level: float = 0.99
) -> Band:
    """The across-robot median and the central ``level`` band of ``curves`` [seeds, T] (NaN-aware).

    ``level=0.99`` gives the reference's 0.5% and 99.5% quantiles (``np.nanquantile``, linear interpolation).
    Where every robot is NaN the band is NaN.
    """
    arr = np.asarray(curves, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] < 1:
        raise ValueError(f"curves must be [seeds, T] with at least one seed, got shape {arr.shape}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    axis = np.arange(arr.shape[1]) if epochs is None else np.asarray(epochs)
    if axis.shape != (arr.shape[1],):
        raise ValueError(f"epochs has shape {axis.shape}, the curves have {arr.shape[1]} points")
    tail = (1.0 - level) / 2.0
    lower, median, upper = _nanquantile_columns(arr, (tail, 0.5, 1.0 - tail))
    return Band(axis, median, lower, upper, level, int(arr.shape[0]))


def _nanquantile_columns(arr: np.ndarray, qs: Sequence[float]) -> list[np.ndarray]:
    """``np.nanquantile(arr, q, axis=0)`` with the default linear method, vectorised (numpy's NaN path loops
    over columns, which is slow for 60,000-epoch curves). All-NaN columns give NaN."""
    ordered = np.sort(arr, axis=0)  # NaN sorts last
    valid = np.sum(~np.isnan(arr), axis=0)
    cols = np.arange(arr.shape[1])
    out = []
    for q in qs:
        pos = q * np.maximum(valid - 1, 0)
        lo = np.floor(pos).astype(np.int64)
        hi = np.minimum(lo + 1, np.maximum(valid - 1, 0))
        frac = pos - lo
        a, b = ordered[lo, cols], ordered[hi, cols]
        with np.errstate(invalid="ignore"):
            value = a + frac * (b - a)
        out.append(np.where(valid > 0, value, np.nan))
    return out


@dataclass(frozen=True)
class ConditionCurves:
    """The curves of every robot of one condition on one epoch axis."""

    name: str
    epochs: np.ndarray
    seeds: list[SuccessCurves] = field(repr=False)

    @property
    def verbs(self) -> tuple[str, ...]:
        """The curve keys every robot has (verb names, then "all")."""
        keys = [k for k in self.seeds[0].learned if all(k in s.learned for s in self.seeds)]
        return tuple(keys)

    @property
    def has_exceptions(self) -> bool:
        return any(s.exception is not None for s in self.seeds)

    def stack(self, group: Group, key: str = "all") -> np.ndarray:
        """The robots' curves of a group and key, [seeds, T] (for ``"exception"``, robots without one are
        left out)."""
        if group == "exception":
            rows = [s.exception for s in self.seeds if s.exception is not None]
            if not rows:
                raise ValueError(f"condition {self.name!r} has no exception episodes")
            return np.stack(rows)
        rows = []
        for s in self.seeds:
            curves = s.group(group)
            if key not in curves:
                raise ValueError(f"condition {self.name!r}, robot {s.name!r} has no {group} curve {key!r}")
            rows.append(curves[key])
        return np.stack(rows)

    def band(
        self,
        group: Group,
        key: str = "all",
        *,
        level: float = 0.99,
        combine: Literal["seeds", "quantiles"] = "seeds",
    ) -> Band:
        """Median and ``level`` band across robots. For ``group="combined"``, ``combine="quantiles"`` combines
        the learned and unlearned quantile curves as the reference's ``combine_quantile_dicts`` does."""
        if group == "combined" and combine == "quantiles":
            lb, ub = self.band("learned", key, level=level), self.band("unlearned", key, level=level)
            return Band(
                self.epochs,
                combine_train_test(lb.median, ub.median),
                combine_train_test(lb.lower, ub.lower),
                combine_train_test(lb.upper, ub.upper),
                level,
                lb.n_seeds,
            )
        if combine not in ("seeds", "quantiles"):
            raise ValueError(f"combine must be 'seeds' or 'quantiles', got {combine!r}")
        return quantile_band(self.stack(group, key), epochs=self.epochs, level=level)


def condition_curves(
    runs: Sequence[Run],
    *,
    name: str = "",
    window: int = 500,
    exception_window: int = 3000,
    window_over: Literal["phase", "subset"] = "phase",
) -> ConditionCurves:
    """The curves of every robot of a condition on the common axis 0 ... the longest run's last epoch."""
    if not runs:
        raise ValueError(f"condition {name!r} has no runs")
    empty = [str(r.path) for r in runs if len(r.episodes) == 0]
    if empty:
        raise ValueError(f"condition {name!r}: runs without episodes (only a header in episodes.csv): {empty}")
    axis = epoch_axis(max(r.episodes.last_epoch for r in runs))
    verbs = sorted(set().union(*(r.episodes.verbs() for r in runs)))
    seeds = [
        success_curves(
            r, window=window, exception_window=exception_window, epochs=axis, window_over=window_over, verbs=verbs
        )
        for r in runs
    ]
    return ConditionCurves(name=name, epochs=axis, seeds=seeds)


def exception_curves(
    runs: Sequence[Run], *, window: int = 10_000, window_over: Literal["phase", "subset"] = "phase"
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Each robot's exception-goal success curve, the U-shape score's input (reference_code.rst §5.1: window 10,000).

    Every curve runs from epoch 0 to that run's own last epoch (no NaN padding), so it can go straight into
    :func:`torchrl_cdd.analysis.u_shape.u_shape_score`; the first return value is the longest axis.

    Raises:
        ValueError: if a run has no exception episodes.
    """
    curves = []
    for r in runs:
        if len(r.episodes) == 0:
            raise ValueError(f"run {r.name!r} ({r.path}) has no episodes (only a header in episodes.csv)")
        if not r.episodes.has_exceptions:
            raise ValueError(f"run {r.name!r} ({r.path}) has no exception episodes (is_exception is 0 everywhere)")
        axis = epoch_axis(r.episodes.last_epoch)
        curves.append(
            rolling_success(
                r.episodes, phase="train", subset="exception", window=window, epochs=axis, window_over=window_over
            )
        )
    longest = epoch_axis(max(r.episodes.last_epoch for r in runs)) if runs else np.zeros(0, dtype=np.int64)
    return longest, curves
