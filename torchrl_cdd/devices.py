"""Where a run computes: ``"cpu"``, ``"cuda"`` or ``"cuda:N"``, checked against the machine before anything is built.

Torch's own errors for a bad device come late and far from the setting that caused them (a malformed string fails
inside ``torch.device``; ``"cuda"`` on a machine without one fails at the first tensor moved, with "Torch not
compiled with CUDA enabled"). :func:`parse_device` checks the setting once, up front, and names it.
"""

from __future__ import annotations

import argparse

import torch

__all__ = ["device_argument", "device_name_is_valid", "parse_device"]


def device_name_is_valid(name: object) -> bool:
    """Whether ``name`` is spelled as a device this package runs on: ``"cpu"``, ``"cuda"`` or ``"cuda:N"``."""
    return isinstance(name, str) and (name in ("cpu", "cuda") or (name.startswith("cuda:") and name[5:].isdigit()))


def parse_device(name: str | torch.device, *, setting: str = "device") -> torch.device:
    """``name`` as a :class:`torch.device`, or a :class:`ValueError` naming ``setting`` and what is wrong.

    Refused: another spelling than ``"cpu"``/``"cuda"``/``"cuda:N"``; CUDA on a machine where torch sees none; a
    CUDA index beyond the devices present.
    """
    if isinstance(name, torch.device):
        name = str(name)
    if not device_name_is_valid(name):
        raise ValueError(f"{setting} must be 'cpu', 'cuda' or 'cuda:N', got {name!r}")
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"{setting} is {name!r}, but torch sees no CUDA device on this machine; use 'cpu'")
        count = torch.cuda.device_count()
        if device.index is not None and device.index >= count:
            raise ValueError(f"{setting} is {name!r}, but this machine has {count} CUDA device(s) (cuda:0-{count - 1})")
    return device


def device_argument(value: str) -> str:
    """An ``argparse`` type for a ``--device`` option: ``value`` if :func:`parse_device` accepts it, else the error
    as an :class:`argparse.ArgumentTypeError`, so that the command line prints the reason."""
    try:
        parse_device(value, setting="--device")
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return value
