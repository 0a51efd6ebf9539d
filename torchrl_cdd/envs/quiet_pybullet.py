"""PyBullet, imported without its banner.

PyBullet's C module prints ``pybullet build time: <date>`` (to standard error) when it loads, so every command of
the package (``--help`` too) began with it. :func:`import_pybullet` loads the module with file descriptors 1 and 2
pointed at the null device, C's output buffers flushed before they are restored; an import error is still raised
(and shown) as usual, and nothing PyBullet prints later is hidden. Where the descriptors cannot be redirected, it
imports PyBullet as it is.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import os
import sys
from types import ModuleType

__all__ = ["import_pybullet"]

#: the descriptors the banner could go to: standard output and standard error
_QUIETED = (1, 2)


def _flush_c_stdio() -> None:
    with contextlib.suppress(OSError, AttributeError, TypeError):  # no C library to ask (not a POSIX build)
        ctypes.CDLL(None).fflush(None)


def import_pybullet() -> ModuleType:
    """The ``pybullet`` module, loaded without printing its build-time banner (see the module docstring)."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        saved = [os.dup(fd) for fd in _QUIETED]
    except (OSError, ValueError, AttributeError):
        return importlib.import_module("pybullet")
    try:
        with open(os.devnull, "w") as devnull:
            for fd in _QUIETED:
                os.dup2(devnull.fileno(), fd)
            try:
                return importlib.import_module("pybullet")
            finally:
                _flush_c_stdio()
    finally:
        for fd, copy in zip(_QUIETED, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
