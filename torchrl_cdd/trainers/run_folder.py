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
import fcntl
import json
import logging
import os
import shutil
import socket
import sys
import tempfile
from pathlib import Path

import torch

from torchrl_cdd.modules.modalities import PAPER_MODALITIES, table_digest
from torchrl_cdd.provenance import CodeVersion
from torchrl_cdd.trainers.checkpoint import (
    TEMPORARY_SUFFIX,
    Checkpointer,
    CheckpointError,
    SettingsMismatchError,
    leftover_files,
)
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
    *("time", "host", "pid", "start_epoch", "epochs", "threads", "checkpoint"),
    *("version", "commit", "dirty", "source", "torch", "torchrl", "tensordict"),
)
#: the code columns of :data:`LAUNCH_COLUMNS` (:class:`~torchrl_cdd.provenance.CodeVersion`'s fields)
CODE_COLUMNS = LAUNCH_COLUMNS[7:]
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
    """An exclusive lock on a run folder for the lifetime of one launch (:meth:`acquire` / :meth:`release`).

    The kernel's own file lock (``flock`` on ``<run>/.lock``): it is held while the launch's process lives and
    released by the kernel when the process ends, however it ends, so a second launch can never hold it at the
    same time and a lock left by a killed launch needs no takeover. The file holds the holder's pid, host and start
    time (for the message that names it); :meth:`release` removes it while still holding the lock, and
    :meth:`acquire` checks that the file it locked is still the one at ``.lock`` (it retries otherwise), so the
    removal opens no window either. On a file system without locks (some network mounts) the launch stops,
    naming the folder."""

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_NAME
        self.held = False
        self._fd: int | None = None

    def _holder(self) -> dict[str, object] | None:
        try:
            holder = json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None
        return holder if isinstance(holder, dict) else None

    def acquire(self) -> None:
        """Take the lock; raise :class:`RunFolderError` if another launch holds it or the folder cannot be
        written."""
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": _dt.datetime.now().isoformat(" ", "seconds")}
        for _ in range(10):
            fd = self._open_locked()
            if fd is None:
                continue  # the file was released and removed between our open and our lock: lock the new one
            left = self._holder()
            if left and (left.get("pid"), left.get("host")) != (me["pid"], me["host"]):
                print(
                    f"the lock of {str(self.run_dir)!r} was left by pid {left.get('pid')} on {left.get('host')} "
                    f"(started {left.get('started')}), which ended without releasing it: this launch holds it now",
                    flush=True,
                )
            os.ftruncate(fd, 0)
            os.write(fd, json.dumps(me).encode())
            self._fd, self.held = fd, True
            return
        raise RunFolderError(f"could not take the lock {str(self.path)!r}")

    def _open_locked(self) -> int | None:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise RunFolderError(
                f"cannot write to the run folder {str(self.run_dir)!r}: {err.strerror or err}"
            ) from err
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            holder = self._holder() or {}
            raise RunFolderError(
                f"run folder {str(self.run_dir)!r} is in use by pid {holder.get('pid')} on {holder.get('host')} "
                f"(started {holder.get('started')}); wait for it to finish, or stop that launch"
            ) from None
        except OSError as err:
            os.close(fd)
            raise RunFolderError(
                f"cannot lock the run folder {str(self.run_dir)!r} ({err.strerror or err}): its file system takes no "
                "file locks; choose a folder on a local disk"
            ) from err
        try:
            same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            return None
        return fd

    def release(self) -> None:
        if self.held and self._fd is not None:
            self.path.unlink(missing_ok=True)  # while still locked: a launch waiting on it then locks a new file
            os.close(self._fd)  # the kernel releases the lock
            self._fd, self.held = None, False


def record_launch(
    run_dir: str | os.PathLike, *, start_epoch: int, epochs: int, code: CodeVersion, checkpoint: str = ""
) -> None:
    """Append this launch, with the checkpoint it resumed from (its file name; empty for a fresh start) and the
    code it runs, to ``<run>/launches.csv`` (:data:`LAUNCH_COLUMNS`; a file written before a column existed is
    rewritten with the full header, its old rows empty there)."""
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
    row = [now, socket.gethostname(), os.getpid(), start_epoch, epochs, torch.get_num_threads(), checkpoint]
    row += ["" if c[k] is None else c[k] for k in CODE_COLUMNS]
    with path.open("a", newline="") as f:
        writer = csv.writer(f)
        if not rows:
            writer.writerow(LAUNCH_COLUMNS)
        writer.writerow(row)


def _write_atomically(path: Path, rows: list[list[str]]) -> None:
    tmp = path.with_name(f".{path.name}{TEMPORARY_SUFFIX}")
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


#: What a fresh start replaces in a folder whose only results are a launch's stopped before its first checkpoint:
#: the rows it wrote, which the new run writes again (``launches.csv`` and the log keep their record of it).
PARTIAL_RESULTS: tuple[str, ...] = ("episodes.csv", "scalars.csv", "tb", "config.yaml")
#: Files whose presence shows a run that can be resumed or that completed (never replaced without ``overwrite``).
KEPT_RESULTS: tuple[str, ...] = ("weights.pt",)


def _has_checkpoint(run_dir: Path) -> bool:
    folder = run_dir / "checkpoints"
    return folder.is_dir() and any(p.suffix == ".pt" and not p.name.startswith(".") for p in folder.iterdir())


def prepare_fresh_start(run_dir: str | os.PathLike, *, overwrite: bool) -> Path | None:
    """Make sure a run that starts from scratch in ``run_dir`` overwrites nothing it should not.

    * A folder without results: nothing to do.
    * A folder whose results hold no checkpoint and no ``weights.pt``: a launch stopped (killed) before its first
      checkpoint. There is nothing to resume, so its partial rows (:data:`PARTIAL_RESULTS`) are removed, one line
      says so, and the run starts afresh in its own folder: the same command relaunched does what an
      uninterrupted launch does.
    * Otherwise (a checkpoint, or a completed run's weights): refused, unless ``overwrite`` moves the old results
      into ``<run>/previous/<time>/``.

    Returns the folder the old results were moved into (with ``overwrite``), or ``None``.

    Raises:
        RunFolderError: the folder holds a checkpoint or a completed run's weights and ``overwrite`` is false.
    """
    run_dir = Path(run_dir)
    found = [
        name
        for name in (*RESULT_ENTRIES, *KEPT_RESULTS)
        if (run_dir / name).exists() and (name != "checkpoints" or _has_checkpoint(run_dir))
    ]
    if not found:
        return None
    if not overwrite:
        if not _has_checkpoint(run_dir) and not any((run_dir / name).exists() for name in KEPT_RESULTS):
            partial = [name for name in PARTIAL_RESULTS if (run_dir / name).exists()]
            for name in partial:
                path = run_dir / name
                shutil.rmtree(path) if path.is_dir() else path.unlink()
            if partial:
                print(
                    f"run folder {str(run_dir)!r} holds the partial results of a launch stopped before its first "
                    f"checkpoint ({', '.join(partial)}): with nothing to resume they are replaced and the run starts "
                    "afresh",
                    flush=True,
                )
            return None
        what = "a checkpoint" if _has_checkpoint(run_dir) else "a completed run's weights.pt"
        raise RunFolderError(
            f"run folder {str(run_dir)!r} already holds results ({', '.join(found)}, with {what}) and this run would "
            "start from scratch: resume it (checkpoint.resume=auto, or checkpoint.resume=<one of its "
            "checkpoints/*.pt>), use another folder, or pass checkpoint.overwrite=true to move the old results aside"
        )
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    aside = run_dir / PREVIOUS_DIR / stamp
    aside.mkdir(parents=True)
    for name in found:
        os.replace(run_dir / name, aside / name)
    print(f"moved the previous results of {str(run_dir)!r} to {str(aside)!r}", flush=True)
    return aside


def check_writable(folder: Path) -> None:
    """Create ``folder`` if needed and write, ``fsync`` and remove a probe file there; :class:`RunFolderError`
    naming the folder and the cause where that fails (so a launch stops before it trains, not at its first
    checkpoint)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-probe.", suffix=".tmp") as probe:
            probe.write(b"0")
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as err:
        raise RunFolderError(
            f"cannot write to {str(folder)!r} ({err.strerror or err}): the run's checkpoints go there; make it "
            "writable, or choose another run folder"
        ) from err


#: Fingerprint entries that older checkpoints lack: every checkpoint from before the baseline is the paper's model.
LEGACY = {
    "architecture": "cdd",
    "hindsight": 0.0,
    "alpha_lr": None,
    "sac_updates": 1,
    "td_lambda": None,
    "fidelity_flags": {},
    "modalities": "paper",
    "modality_digest": table_digest(PAPER_MODALITIES),
}


def open_checkpoints(run_dir: Path, config: TrainConfig, *, hidden_size: int) -> tuple[Checkpointer, dict | None]:
    """The run's :class:`~torchrl_cdd.trainers.checkpoint.Checkpointer` and the checkpoint to resume from
    (``checkpoint.resume``; with ``auto``, ``previous.pt`` where ``last.pt`` is unreadable), refused naming each
    setting that differs from the run's; with none, a clean folder (:func:`prepare_fresh_start`).

    Call it holding the folder's lock: it first removes the temporary and link files a killed launch left in
    ``checkpoints/`` (saying so) and checks that the folder can be written."""
    c = config.checkpoint
    checkpointer = Checkpointer(
        Path(run_dir) / "checkpoints",
        config.fingerprint(hidden_size=hidden_size),
        keep_every=c.keep_every,
        defaults=LEGACY,
        names=TrainConfig.fingerprint_names(),
    )
    for folder in (Path(run_dir), checkpointer.directory):
        removed = leftover_files(folder)
        for path in removed:
            path.unlink(missing_ok=True)
        if removed:
            names = ", ".join(p.name for p in removed)
            print(f"removed {len(removed)} file(s) a stopped launch left in {str(folder)!r}: {names}", flush=True)
    check_writable(checkpointer.directory)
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
