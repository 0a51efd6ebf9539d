"""Command-line argument types shared by the package's commands (``play``, ``analysis``, ``bench``): each refuses
a bad value with argparse's one-line usage error that names the option."""

from __future__ import annotations

import argparse

__all__ = ["positive_int", "seed_int", "SEED_LIMIT"]

#: Seeds are below 2**32: NumPy's and the arenas' generators take any such integer, and every seed derived from
#: one (:func:`~torchrl_cdd.trainers.evaluation.sweep_seed`) stays in range.
SEED_LIMIT = 2**32


def _int(value: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {value!r}") from None


def positive_int(value: str) -> int:
    """An integer of at least 1."""
    n = _int(value)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return n


def seed_int(value: str) -> int:
    """A random seed: an integer in [0, 2**32)."""
    n = _int(value)
    if not 0 <= n < SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"must be a seed in [0, 2**32), got {value}")
    return n
