"""Atomic, validated checkpoints and the random-number state they carry.

A checkpoint is one ``torch.save`` file holding a header (format tag, version, a fingerprint of the run's
settings), the epoch, and a ``state`` dict (models, optimisers, replay buffer, every RNG state, logger step).
It is written to a temporary file in the same folder, flushed and ``fsync``-ed, then renamed over the target, so
a crash never leaves a half-written checkpoint behind.

A checkpoint holds only tensors and plain containers (dicts, lists, tuples, strings, numbers), so it loads with
``torch.load(..., weights_only=True)``: opening a checkpoint that someone shared cannot run code. A file whose
pickle holds anything else is refused before any of it runs (:func:`load_checkpoint`). Tensordicts are stored as
plain dicts (:func:`tensordict_to_plain`), NumPy's random state as a tensor.
"""

from __future__ import annotations

import os
import pickle
import random
import shutil
import tempfile
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

if TYPE_CHECKING:  # the registry imports this module
    from torchrl_cdd.trainers.parts import RunParts

__all__ = [
    "CheckpointError",
    "SettingsMismatchError",
    "save_checkpoint",
    "load_checkpoint",
    "capture_rng_state",
    "restore_rng_state",
    "seed_everything",
    "FORMAT",
    "VERSION",
    "tensordict_to_plain",
    "tensordict_from_plain",
    "Checkpointer",
    "leftover_files",
    "warn_if_other_threads",
]

FORMAT = "torchrl-cdd-checkpoint"
VERSION = 1
#: the suffix of a checkpoint being written (``.last.pt.<random>.tmp``); a launch removes those a killed one left
TEMPORARY_SUFFIX = ".tmp"
#: the hard link through which :meth:`Checkpointer.save` turns ``last.pt`` into ``previous.pt``
PREVIOUS_LINK = ".previous.pt.link"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt, of another format, or from a run with different settings."""


class SettingsMismatchError(CheckpointError):
    """The checkpoint was written by a run whose fixed settings (the fingerprint) differ from this run's."""


def _payload(
    epoch: int, state: Mapping[str, Any], fingerprint: Mapping[str, Any], format: str, extra: Mapping[str, Any] | None
) -> dict:
    return {
        **dict(extra or {}),
        "format": format,
        "version": VERSION,
        "epoch": int(epoch),
        "fingerprint": dict(fingerprint),
        "state": dict(state),
    }


def _write_error(path: Path, err: BaseException) -> CheckpointError:
    """One line naming the checkpoint, its folder and the cause (a full disk, a folder that cannot be written)."""
    cause = getattr(err, "strerror", None) or str(err).splitlines()[0]
    if isinstance(err, RuntimeError) and not isinstance(err, OSError):  # torch's zip writer on a full disk
        cause = f"{cause} (is the disk full?)"
    return CheckpointError(
        f"could not write the checkpoint {str(path)!r} in {str(path.parent)!r}: {cause}; the checkpoints already "
        "there are untouched"
    )


def write_temporary(path: Path, payload: Mapping[str, Any]) -> Path:
    """``torch.save`` ``payload`` into a new temporary file beside ``path``, flushed and ``fsync``-ed; the caller
    renames it into place. A failure removes the temporary file and raises :class:`CheckpointError`."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMPORARY_SUFFIX, dir=path.parent)
    except OSError as err:
        raise _write_error(path, err) from err
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(dict(payload), f)
            f.flush()
            os.fsync(f.fileno())
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, (OSError, RuntimeError)):
            raise _write_error(path, err) from err
        raise
    return Path(tmp)


def save_checkpoint(
    path: str | os.PathLike,
    *,
    epoch: int,
    state: Mapping[str, Any],
    fingerprint: Mapping[str, Any],
    format: str = FORMAT,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write a checkpoint atomically (temporary file + fsync + rename) and return its path. ``format`` tags the
    file's kind (a training checkpoint, or :mod:`~torchrl_cdd.trainers.weights`' compact weights), ``extra``
    adds top-level entries."""
    path = Path(path)
    tmp = write_temporary(path, _payload(epoch, state, fingerprint, format, extra))
    try:
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise _write_error(path, err) from err
    return path


def load_checkpoint(
    path: str | os.PathLike,
    *,
    fingerprint: Mapping[str, Any] | None = None,
    defaults: Mapping[str, Any] | None = None,
    names: Mapping[str, str] | None = None,
    formats: tuple[str, ...] = (FORMAT,),
) -> dict[str, Any]:
    """Read and validate a checkpoint.

    Args:
        path: the checkpoint file.
        fingerprint: the settings of the run that wants to resume; every entry must equal the checkpoint's.
        defaults: the value of a fingerprint entry that checkpoints written before it existed lack (e.g. every
            checkpoint from before the baseline was the paper's ``architecture="cdd"``).
        names: how the messages name each fingerprint entry (e.g. ``{"lr": "optim.lr"}``); by default its key.
        formats: the kinds of file accepted (a training checkpoint by default).

    Raises:
        torchrl_cdd.trainers.CheckpointError: the file is missing, unreadable, truncated, of another format or version, or was written
            by a run whose settings differ (the message lists the differing entries).
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    with path.open("rb") as file:
        magic = file.read(4)
    if magic != b"PK\x03\x04":  # torch.save writes a zip archive; a text file or an image is none
        raise CheckpointError(f"{str(path)!r} is not a checkpoint (not a file that torch.save wrote)")
    if not zipfile.is_zipfile(path):  # a zip's start without its central directory: the write was cut short
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt or truncated: the zip archive has no end record")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        raise CheckpointError(
            f"checkpoint {str(path)!r} was refused: it holds objects other than tensors and plain containers, which "
            f"could run code when loaded (a torchrl-cdd checkpoint never does): {str(err).splitlines()[0]}"
        ) from err
    except (EOFError, RuntimeError, zipfile.BadZipFile, ValueError, OSError) as err:
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt or truncated: {err}") from err
    if not isinstance(payload, dict) or payload.get("format") not in formats:
        found = payload.get("format") if isinstance(payload, dict) else None
        kind = f"a {found!r} file" if isinstance(found, str) else "not a torchrl-cdd checkpoint"
        raise CheckpointError(f"{str(path)!r} is {kind}; expected {' or '.join(repr(f) for f in formats)}")
    if payload.get("version") != VERSION:
        raise CheckpointError(
            f"checkpoint {str(path)!r} has format version {payload.get('version')}, this code reads {VERSION}"
        )
    for field in ("epoch", "state", "fingerprint"):
        if field not in payload:
            raise CheckpointError(f"checkpoint {str(path)!r} lacks its {field!r} entry")
    if fingerprint is not None:
        _check_fingerprint(path, payload["fingerprint"], fingerprint, defaults or {}, names or {})
    return payload


def _check_fingerprint(
    path: Path,
    recorded: Mapping[str, Any],
    fingerprint: Mapping[str, Any],
    defaults: Mapping[str, Any],
    names: Mapping[str, str],
) -> None:
    """:class:`SettingsMismatchError` naming every entry of ``fingerprint`` that the checkpoint's ``recorded`` one
    (completed by ``defaults``) does not equal."""
    saved = {**dict(defaults), **recorded}
    diffs = [
        f"{names.get(k, k)}: checkpoint has {saved.get(k, '<missing>')!r}, this run has {v!r}"
        for k, v in fingerprint.items()
        if saved.get(k, "<missing>") != v
    ]
    if diffs:
        raise SettingsMismatchError(
            f"checkpoint {str(path)!r} was written by a run with other settings: " + "; ".join(diffs)
        )


def tensordict_to_plain(td: TensorDictBase | None) -> dict[str, Any] | None:
    """A tensordict as a plain dict (its batch size and nested tensors), for a checkpoint; ``None`` stays ``None``."""
    if td is None:
        return None
    return {"batch_size": list(td.batch_size), "data": td.to_dict()}


def tensordict_from_plain(plain: Mapping[str, Any] | None) -> TensorDictBase | None:
    """The inverse of :func:`tensordict_to_plain`."""
    if plain is None:
        return None
    return TensorDict(dict(plain["data"]), batch_size=list(plain["batch_size"]))


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch (CPU and CUDA): every global random source a run draws from."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def capture_rng_state() -> dict[str, Any]:
    """The global RNG states of Python, NumPy and torch (CPU and, where present, every CUDA device)."""
    name, key, pos, has_gauss, cached_gaussian = np.random.get_state()
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy": {
            "name": str(name),
            "key": torch.from_numpy(np.asarray(key, dtype=np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached_gaussian),
        },
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: Mapping[str, Any]) -> None:
    """Restore what :func:`capture_rng_state` captured."""
    random.setstate(state["python"])
    n = state["numpy"]
    key = n["key"].numpy().astype(np.uint32)
    np.random.set_state((n["name"], key, n["pos"], n["has_gauss"], n["cached_gaussian"]))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def warn_if_other_threads(saved_threads: int | None) -> None:
    """Warn when a run written with another torch thread count resumes: its float results depend on it (about
    1e-5 relative from epoch 2 on CPU), so the resumed run goes on correctly but no longer equals an uninterrupted
    one."""
    if saved_threads is not None and saved_threads != torch.get_num_threads():
        warnings.warn(
            f"resuming a run written with {saved_threads} torch threads on {torch.get_num_threads()}: the run "
            "goes on correctly, but its numbers will not equal an uninterrupted run's (set threads= to match)",
            stacklevel=4,
        )


class Checkpointer:
    """A run's checkpoints: finding and verifying the one to resume from, and writing them.

    * ``last.pt``: at each :meth:`save` (the run's checkpoint clock, a stop request and the end,
      :class:`~torchrl_cdd.trainers.epoch.TrainingEpoch`); the one it replaces is kept as
      ``previous.pt`` (so a bad last write never leaves the run without a good state: the rotation is a hard link
      and two atomic renames, and ``last.pt`` exists throughout);
    * ``epoch_<N>.pt``: a copy every ``keep_every`` epochs (0: none).

    Args:
        directory: ``<run>/checkpoints``.
        fingerprint: the settings a resume may not change; a checkpoint whose entries differ is refused, naming
            them.
        defaults: fingerprint values that older checkpoints lack (:func:`load_checkpoint`).
        names: how a refusal names each fingerprint entry (its config key, e.g. ``optim.lr``).

    :attr:`parts` is the run's registry (:class:`~torchrl_cdd.trainers.parts.RunParts`), assigned once the run
    is built: :meth:`save` writes its ``state_dict``.
    """

    def __init__(
        self,
        directory: str | os.PathLike,
        fingerprint: Mapping[str, Any],
        *,
        keep_every: int = 0,
        defaults: Mapping[str, Any] | None = None,
        names: Mapping[str, str] | None = None,
    ) -> None:
        self.directory = Path(directory)
        self.fingerprint = dict(fingerprint)
        self.keep_every = keep_every
        self.defaults = dict(defaults or {})
        self.names = dict(names or {})
        #: the file the run resumed from (:meth:`find`), or None
        self.resumed_from: Path | None = None
        #: the run's parts, whose state :meth:`save` writes
        self.parts: RunParts | None = None

    @property
    def last_path(self) -> Path:
        return self.directory / "last.pt"

    @property
    def previous_path(self) -> Path:
        return self.directory / "previous.pt"

    def find(self, resume: str | os.PathLike | None) -> dict[str, Any] | None:
        """The verified checkpoint to resume from: ``"auto"`` takes ``last.pt`` when it exists, ``"never"`` (or
        ``None``) none, anything else is a path that must hold a checkpoint of this run's settings.

        With ``"auto"``, a ``last.pt`` that is missing, truncated or corrupt while ``previous.pt`` loads is passed
        over for ``previous.pt``, in one line that says so (the run then redoes the epochs since, exactly). A
        ``last.pt`` of other settings is refused, never passed over. :attr:`resumed_from` names the file."""
        self.resumed_from = None
        if resume in ("never", None, False):
            return None
        if resume != "auto":
            return self._load(Path(resume))
        if not self.last_path.exists() and not self.previous_path.exists():
            return None
        try:
            return self._load(self.last_path)
        except SettingsMismatchError:
            raise
        except CheckpointError as err:
            if not self.previous_path.exists():
                raise
            try:
                checkpoint = self._load(self.previous_path)
            except CheckpointError as second:
                raise CheckpointError(f"{err}; and {str(self.previous_path)!r}: {second}") from None
            print(
                f"{err}: resuming from the checkpoint before it, {str(self.previous_path)!r} (epoch "
                f"{checkpoint['epoch']})",
                flush=True,
            )
            return checkpoint

    def _load(self, path: Path) -> dict[str, Any]:
        checkpoint = load_checkpoint(path, fingerprint=self.fingerprint, defaults=self.defaults, names=self.names)
        self.resumed_from = path
        return checkpoint

    def save(self, epoch: int, state: Mapping[str, Any] | None = None) -> Path:
        """Write ``last.pt`` with ``state`` (default: :attr:`parts`' ``state_dict``), keeping the one it replaces
        as ``previous.pt``, and, every ``keep_every`` epochs, ``epoch_<N>.pt``.

        The new checkpoint is written (and ``fsync``-ed) to a temporary file first; only then does the old
        ``last.pt`` become ``previous.pt`` (a hard link and an atomic rename) and the new one ``last.pt`` (an atomic
        rename). So a failed write (a full disk, a folder that cannot be written: :class:`CheckpointError`, one
        line naming the folder and the cause) leaves both ``last.pt`` and ``previous.pt`` as they were, and a kill
        at any moment leaves a ``last.pt`` that loads (at worst a temporary file, which :func:`leftover_files` finds
        clears)."""
        if state is None:
            if self.parts is None:
                raise RuntimeError("the checkpointer holds no parts to save: assign checkpointer.parts first")
            state = self.parts.state_dict()
        payload = _payload(epoch, state, self.fingerprint, FORMAT, None)
        tmp = write_temporary(self.last_path, payload)
        try:
            if self.last_path.exists():
                link = self.directory / PREVIOUS_LINK
                link.unlink(missing_ok=True)
                try:
                    os.link(self.last_path, link)
                except OSError:  # a file system without hard links
                    shutil.copy2(self.last_path, link)
                os.replace(link, self.previous_path)
            os.replace(tmp, self.last_path)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            (self.directory / PREVIOUS_LINK).unlink(missing_ok=True)
            raise _write_error(self.last_path, err) from err
        if self.keep_every and epoch % self.keep_every == 0:
            kept = self.directory / f"epoch_{epoch}.pt"
            link = self.directory / f".{kept.name}{TEMPORARY_SUFFIX}"
            try:  # the same file under a second name
                link.unlink(missing_ok=True)
                os.link(self.last_path, link)
                os.replace(link, kept)
            except OSError:
                save_checkpoint(kept, epoch=epoch, state=state, fingerprint=self.fingerprint)
        return self.last_path

    def leftovers(self) -> list[Path]:
        """The temporary and link files that a launch killed while writing a checkpoint left behind."""
        return leftover_files(self.directory)


def leftover_files(folder: Path) -> list[Path]:
    """The files a launch killed while writing left in ``folder``: temporary files (``.<name>.<random>.tmp``) and
    the rotation's link (:data:`PREVIOUS_LINK`). Remove them only holding the run folder's lock (no launch is
    writing)."""
    if not folder.is_dir():
        return []
    return sorted(
        p
        for p in folder.iterdir()
        if p.is_file() and p.name.startswith(".") and (p.name.endswith(TEMPORARY_SUFFIX) or p.name == PREVIOUS_LINK)
    )
