"""Argument types shared by the benchmark scripts: a bad value stops the script with a message naming it."""

from __future__ import annotations

import argparse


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
