"""What code a run ran: the package's version, its commit, and a digest of its own source.

A long run crosses sessions and machines; a resume on other code goes on from the same checkpoint with other
rules, and its numbers are no longer those of one run. :func:`current_code` describes the code in this process:

* ``version``: :data:`torchrl_cdd.__version__`;
* ``commit`` and ``dirty``: the git commit of the checkout the package was imported from, and whether its tracked
  files differ from that commit (``None`` for both where the package is not in a git checkout, e.g. a wheel);
* ``source``: a SHA-256 over the package's own files (every ``.py``, ``.yaml``, ``.urdf`` and ``.obj`` under
  ``torchrl_cdd/``, by relative path and content). It is the package's identity: two launches run the same code
  exactly where their digests are equal, committed or not;
* ``torch``, ``torchrl``, ``tensordict``: the versions of the libraries whose kernels and losses the numbers come
  from.

:meth:`CodeVersion.differences` names what differs between two; the commit and the dirty mark are for people (a
commit that only changes the docs runs the same code).
"""

from __future__ import annotations

import hashlib
import subprocess
from dataclasses import asdict, dataclass, fields
from functools import cache
from pathlib import Path
from typing import Any

import tensordict
import torch
import torchrl

import torchrl_cdd

__all__ = ["CodeVersion", "current_code", "source_digest", "SOURCE_SUFFIXES"]

#: The files of the package that make up its code (its modules, configs and robot assets).
SOURCE_SUFFIXES: tuple[str, ...] = (".py", ".yaml", ".urdf", ".obj")
PACKAGE_DIR = Path(torchrl_cdd.__file__).resolve().parent


def source_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 (hex) over the package's source files, each by its path relative to ``package_dir`` and content."""
    digest = hashlib.sha256()
    files = sorted(
        p
        for p in package_dir.rglob("*")
        if p.suffix in SOURCE_SUFFIXES and p.is_file() and "__pycache__" not in p.parts
    )
    for path in files:
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def _git(package_dir: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(package_dir), *args], capture_output=True, text=True, timeout=30, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout


def _git_commit(package_dir: Path) -> tuple[str | None, bool | None]:
    """The commit of the git checkout holding ``package_dir`` and whether its tracked files differ from it; ``(None,
    None)`` outside a checkout (an installed wheel)."""
    top = _git(package_dir, "rev-parse", "--show-toplevel")
    if top is None or not (Path(top.strip()) / "pyproject.toml").is_file():
        return None, None
    commit = _git(package_dir, "rev-parse", "HEAD")
    status = _git(package_dir, "status", "--porcelain", "--untracked-files=no")
    if commit is None or status is None:
        return None, None
    return commit.strip(), bool(status.strip())


@dataclass(frozen=True)
class CodeVersion:
    """The code of one launch (module docstring)."""

    version: str
    commit: str | None
    dirty: bool | None
    source: str
    torch: str
    torchrl: str
    tensordict: str

    #: the fields that make two launches' code the same (the commit and the dirty mark are for people)
    IDENTITY = ("version", "source", "torch", "torchrl", "tensordict")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> CodeVersion:
        """The inverse of :meth:`as_dict`; a missing field reads as ``None`` (a record written by other code)."""
        return cls(**{f.name: values.get(f.name) for f in fields(cls)})

    def differences(self, other: CodeVersion) -> list[str]:
        """``["source 1a2b3c4d5e6f -> 9f8e7d6c5b4a", ...]``: the identity fields where ``other`` differs."""
        out = []
        for name in self.IDENTITY:
            mine, theirs = getattr(self, name), getattr(other, name)
            if mine != theirs:
                shorten = name == "source"
                out.append(f"{name} {_short(mine, shorten)} -> {_short(theirs, shorten)}")
        return out

    def describe(self) -> str:
        """One phrase: ``torchrl-cdd 0.1.0 at 1a2b3c4d5e6f (with uncommitted changes), source 9f8e7d6c5b4a``."""
        if self.commit is None:
            where = "outside a git checkout"
        else:
            where = f"at {self.commit[:12]}" + (" (with uncommitted changes)" if self.dirty else "")
        return f"torchrl-cdd {self.version} {where}, source {_short(self.source, True)}"


def _short(value: object, digest: bool) -> str:
    if value is None:
        return "unrecorded"
    return str(value)[:12] if digest else str(value)


@cache
def current_code() -> CodeVersion:
    """The code of this process (computed once: the files a process imported do not change under it)."""
    commit, dirty = _git_commit(PACKAGE_DIR)
    return CodeVersion(
        version=str(torchrl_cdd.__version__),
        commit=commit,
        dirty=dirty,
        source=source_digest(),
        # plain strings (torch's is a TorchVersion, which a weights_only load refuses)
        torch=str(torch.__version__),
        torchrl=str(torchrl.__version__),
        tensordict=str(tensordict.__version__),
    )
