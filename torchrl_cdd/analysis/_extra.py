"""Imported first by :mod:`torchrl_cdd.analysis`: the check that the ``analysis`` extra is installed.

Without scipy, scikit-learn or matplotlib, importing the package raises one ``ModuleNotFoundError`` that names what
is missing and how to install it; run as ``python -m torchrl_cdd.analysis`` (which imports the package before its
``__main__``), it prints that line and exits with code 2 instead of a traceback.
"""

from __future__ import annotations

import importlib
import sys

__all__ = ["EXTRA_MODULES", "missing_packages"]

#: the analysis extra's modules and their packages (``pyproject.toml``: ``[project.optional-dependencies] analysis``)
EXTRA_MODULES: dict[str, str] = {"scipy": "scipy", "sklearn": "scikit-learn", "matplotlib": "matplotlib"}


def missing_packages() -> list[str]:
    """The analysis extra's packages that cannot be imported here."""
    missing = []
    for module, package in EXTRA_MODULES.items():
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(package)
    return missing


def _check() -> None:
    missing = missing_packages()
    if not missing:
        return
    message = (
        f"torchrl_cdd.analysis needs the 'analysis' extra, and {', '.join(missing)} is not installed: "
        'pip install -e ".[analysis]" in a clone (or "<wheel>[analysis]")'
    )
    if sys.orig_argv[1:3] == ["-m", "torchrl_cdd.analysis"]:  # the command line tool itself: one line, exit 2
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(2)
    raise ModuleNotFoundError(message)


_check()
