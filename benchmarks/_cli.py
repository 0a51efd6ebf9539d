"""Argument types shared by the benchmark scripts (a bad value stops the script with a message naming it), and
the worktree of another commit that the ``--against`` benchmarks run beside this checkout."""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: this checkout's root (the benchmarks' parent folder)
CHECKOUT = Path(__file__).resolve().parent.parent


def positive_int(value: str) -> int:
    """An ``argparse`` type: an integer >= 1."""
    return _int_at_least(value, 1)


def nonnegative_int(value: str) -> int:
    """An ``argparse`` type: an integer >= 0."""
    return _int_at_least(value, 0)


def _int_at_least(value: str, low: int) -> int:
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {value!r}") from None
    if n < low:
        raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value!r}")
    return n


def benchmark_parser(doc: str | None, *, threads: int = 2) -> argparse.ArgumentParser:
    """A parser with the module docstring as its help and the ``--threads`` and ``--seed`` every benchmark takes."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=positive_int, default=threads, help="torch intra-op threads")
    parser.add_argument("--seed", type=nonnegative_int, default=0)
    return parser


def apply_threads_and_seed(args: argparse.Namespace) -> None:
    """Set torch's thread count and seed torch from ``--threads`` and ``--seed``."""
    import torch

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)


@contextlib.contextmanager
def worktree_of(ref: str) -> Iterator[Path]:
    """A temporary ``git worktree`` of ``ref`` (this checkout's repository), removed on exit: put it first on a
    worker process's ``PYTHONPATH`` to run that commit's package."""
    with tempfile.TemporaryDirectory(prefix="against_") as tmp:
        tree = Path(tmp) / "worktree"
        subprocess.run(
            ["git", "-C", str(CHECKOUT), "worktree", "add", "--detach", str(tree), ref], check=True, capture_output=True
        )
        try:
            yield tree
        finally:
            subprocess.run(
                ["git", "-C", str(CHECKOUT), "worktree", "remove", "--force", str(tree)], capture_output=True
            )
