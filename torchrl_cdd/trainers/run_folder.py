"""One owner per run folder, and results that always agree with the checkpoint.

* **Lock.** :class:`RunFolderLock` creates ``<run>/.lock`` atomically (``O_CREAT | O_EXCL``) holding the owner's
  pid, host and start time. A second launch on the same folder is refused with a message that names the holder.
  A lock whose process is gone (same host, pid not running) is stale: it is taken over, with a message.
* **Resume or start.** :func:`open_checkpoints` finds the checkpoint to resume from, verified against the run's
  settings, or prepares a fresh start.
* **Fresh starts.** :func:`prepare_fresh_start` refuses to start a run from scratch in a folder that already holds
  results (``episodes.csv``, ``scalars.csv``, TensorBoard events or a checkpoint), since the new run would append to
  or replace them; with ``overwrite=True`` the old run is moved aside into ``<run>/previous/<time>/``, never
  deleted.
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import logging
import os
import socket
import sys
from pathlib import Path

import torch

from torchrl_cdd.provenance import CodeVersion
from torchrl_cdd.trainers.checkpoint import Checkpointer, CheckpointError, SettingsMismatchError
from torchrl_cdd.trainers.config import TrainConfig

__all__ = [
    "RunFolderError",
    "RunFolderLock",
    "RunLogFileHandler",
    "prepare_fresh_start",
    "record_launch",
    "check_resume_code",
    "OtherCodeError",
    "RESULT_ENTRIES",
]

#: What a run writes into its folder; a folder with any of them holds results.
RESULT_ENTRIES: tuple[str, ...] = ("episodes.csv", "scalars.csv", "tb", "checkpoints", "config.yaml", "launches.csv")
#: One row per launch: when and where, from which epoch, and the code it ran (:mod:`torchrl_cdd.provenance`).
LAUNCH_COLUMNS: tuple[str, ...] = (
    *("time", "host", "pid", "start_epoch", "epochs", "threads"),
    *("version", "commit", "dirty", "source", "torch", "torchrl", "tensordict"),
)
LOCK_NAME = ".lock"
PREVIOUS_DIR = "previous"


class RunFolderError(RuntimeError):
    """The run folder is held by another launch, or holds results a fresh start would overwrite."""


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunLogFileHandler(logging.FileHandler):
    """A :class:`logging.FileHandler` for the run's log file that names the run folder when it cannot be written.

    ``examples/train_cdd.py`` logs to ``<run>/train_cdd.log`` through it (its Hydra ``job_logging`` config): the
    file is the first thing a launch writes into the run folder, and the stock handler's failure reads only
    ``Unable to configure handler 'file'``. Here the launch stops with exit code 2 and a message naming the folder
    (a ``SystemExit``, which the logging configuration does not swallow into that message).
    """

    def __init__(self, filename: str | os.PathLike, mode: str = "a", encoding: str | None = None) -> None:
        try:
            super().__init__(filename, mode=mode, encoding=encoding)
        except OSError as err:
            folder = Path(filename).parent
            print(
                f"error: cannot write to the run folder {str(folder)!r} ({err.strerror or err}): make it writable, or "
                "choose another folder (hydra.run.dir=... or experiment=...)",
                file=sys.stderr,
                flush=True,
            )
            raise SystemExit(2) from err


class RunFolderLock:
    """An exclusive lock on a run folder for the lifetime of one launch (:meth:`acquire` / :meth:`release`)."""

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_NAME
        self.held = False

    def _holder(self) -> dict[str, object] | None:
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None

    def acquire(self) -> None:
        """Take the lock, taking over a stale one; raise :class:`RunFolderError` if another launch holds it."""
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": _dt.datetime.now().isoformat(" ", "seconds")}
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self._holder()
                if holder is None:  # unreadable: a launch that died while writing it
                    self.path.unlink(missing_ok=True)
                    continue
                same_host = holder.get("host") == me["host"]
                if same_host and not _process_alive(int(holder.get("pid", -1))):
                    print(
                        f"taking over the stale lock of {str(self.run_dir)!r} (pid {holder.get('pid')} on "
                        f"{holder.get('host')}, started {holder.get('started')}, is gone)",
                        flush=True,
                    )
                    self.path.unlink(missing_ok=True)
                    continue
                raise RunFolderError(
                    f"run folder {str(self.run_dir)!r} is in use by pid {holder.get('pid')} on {holder.get('host')} "
                    f"(started {holder.get('started')}); wait for it to finish, or remove {str(self.path)!r} if "
                    "that process is gone"
                ) from None
            except OSError as err:
                raise RunFolderError(f"cannot write to the run folder {str(self.run_dir)!r}: {err}") from err
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            self.held = True
            return
        raise RunFolderError(f"could not take the lock {str(self.path)!r}")

    def release(self) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False


def record_launch(run_dir: str | os.PathLike, *, start_epoch: int, epochs: int, code: CodeVersion) -> None:
    """Append this launch, with the code it runs, to ``<run>/launches.csv`` (:data:`LAUNCH_COLUMNS`; a file
    written before a column existed is rewritten with the full header, its old rows empty there)."""
    path = Path(run_dir) / "launches.csv"
    rows: list[list[str]] = []
    if path.exists():
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    if rows and tuple(rows[0]) != LAUNCH_COLUMNS:
        old = rows[0]
        body = [[dict(zip(old, row, strict=False)).get(c, "") for c in LAUNCH_COLUMNS] for row in rows[1:]]
        _write_atomically(path, [list(LAUNCH_COLUMNS), *body])
    now = _dt.datetime.now().isoformat(" ", "seconds")
    c = code.as_dict()
    row = [now, socket.gethostname(), os.getpid(), start_epoch, epochs, torch.get_num_threads()]
    row += ["" if c[k] is None else c[k] for k in LAUNCH_COLUMNS[6:]]
    with path.open("a", newline="") as f:
        writer = csv.writer(f)
        if not rows:
            writer.writerow(LAUNCH_COLUMNS)
        writer.writerow(row)


def _write_atomically(path: Path, rows: list[list[str]]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as f:
        csv.writer(f).writerows(rows)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class OtherCodeError(CheckpointError):
    """A checkpoint was written by other code than this launch's, and ``checkpoint.allow_other_code`` is false."""


def check_resume_code(
    checkpoint: str | os.PathLike, launches: list[dict] | None, code: CodeVersion, *, allow: bool
) -> str | None:
    """Compare the code of the checkpoint's last launch (its ``launches`` record) with this launch's ``code``.

    Returns ``None`` on the same code, or the one line to say where the user allowed other code (``allow``).

    Raises:
        OtherCodeError: the code differs (or the checkpoint recorded none) and ``allow`` is false.
    """
    saved = CodeVersion.from_dict(launches[-1]) if launches else None
    diffs = ["the checkpoint recorded no code"] if saved is None else saved.differences(code)
    if not diffs:
        return None
    was = "unrecorded code" if saved is None else saved.describe()
    line = (
        f"checkpoint {str(checkpoint)!r} was written by other code ({'; '.join(diffs)}): {was}, this launch "
        f"{code.describe()}"
    )
    if allow:
        return f"resuming on other code (checkpoint.allow_other_code=true): {line}"
    raise OtherCodeError(
        f"{line}; a resume on other code goes on from the same state under other rules, so the run is no longer one "
        "code's: run the checkpoint's code, or pass checkpoint.allow_other_code=true to resume anyway"
    )


def prepare_fresh_start(run_dir: str | os.PathLike, *, overwrite: bool) -> Path | None:
    """Make sure a run that starts from scratch in ``run_dir`` overwrites nothing.

    Returns the folder the old results were moved into (with ``overwrite``), or ``None`` when there were none.

    Raises:
        RunFolderError: the folder holds results and ``overwrite`` is false.
    """
    run_dir = Path(run_dir)
    found = [name for name in RESULT_ENTRIES if (run_dir / name).exists()]
    if not found:
        return None
    if not overwrite:
        raise RunFolderError(
            f"run folder {str(run_dir)!r} already holds results ({', '.join(found)}) and this run would start from "
            "scratch: resume it (checkpoint.resume=auto, with its checkpoint in checkpoints/last.pt), use another "
            "folder, or pass checkpoint.overwrite=true to move the old results aside"
        )
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    aside = run_dir / PREVIOUS_DIR / stamp
    aside.mkdir(parents=True)
    for name in found:
        os.replace(run_dir / name, aside / name)
    print(f"moved the previous results of {str(run_dir)!r} to {str(aside)!r}", flush=True)
    return aside


#: Fingerprint entries that older checkpoints lack: every checkpoint from before the baseline is the paper's model.
LEGACY = {
    "architecture": "cdd",
    "hindsight": 0.0,
    "alpha_lr": None,
    "sac_updates": 1,
    "td_lambda": None,
    "fidelity_flags": {},
}


def open_checkpoints(run_dir: Path, config: TrainConfig, *, hidden_size: int) -> tuple[Checkpointer, dict | None]:
    """The run's :class:`~torchrl_cdd.trainers.checkpoint.Checkpointer` and the checkpoint to resume from
    (``checkpoint.resume``), refused naming each setting that differs from the run's; with none, a clean folder
    (:func:`prepare_fresh_start`)."""
    c = config.checkpoint
    checkpointer = Checkpointer(
        Path(run_dir) / "checkpoints",
        config.fingerprint(hidden_size=hidden_size),
        keep_every=c.keep_every,
        defaults=LEGACY,
        names=TrainConfig.fingerprint_names(),
    )
    try:
        checkpoint = checkpointer.find(c.resume)
    except SettingsMismatchError as err:
        raise SettingsMismatchError(
            f"{err}. Resume with the checkpoint's values, give another run folder, or start this one afresh with "
            "checkpoint.resume=never checkpoint.overwrite=true (the old results move to previous/)"
        ) from None
    if checkpoint is None:
        prepare_fresh_start(run_dir, overwrite=c.overwrite)
    return checkpointer, checkpoint
