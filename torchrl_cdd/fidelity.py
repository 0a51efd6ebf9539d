"""The two fidelity modes of the package (:doc:`/differences`).

* ``"reference"``: everything that changes what the agent sees, does or learns follows the authors' code, its
  quirks included. Every preset of the paper's experiments uses it, and the components default to it.
* ``"improved"``: this package's corrections (a proper tanh log-density, losses averaged over valid steps only,
  bootstrapping through the time limit, one SAC pass, ...), each listed in ``docs/differences.rst``.
"""

from __future__ import annotations

from typing import Literal

__all__ = ["FIDELITY_MODES", "Fidelity", "check_fidelity"]

Fidelity = Literal["reference", "improved"]
#: The accepted values of every ``fidelity`` argument.
FIDELITY_MODES: tuple[str, ...] = ("reference", "improved")


def check_fidelity(fidelity: str) -> Fidelity:
    """``fidelity`` itself if it names a mode; otherwise a ``ValueError`` that lists the modes."""
    if fidelity not in FIDELITY_MODES:
        raise ValueError(f"fidelity must be one of {', '.join(FIDELITY_MODES)}, got {fidelity!r}")
    return fidelity  # type: ignore[return-value]
