"""Every module of the package imports on its own, first: no two modules need each other at import time (a cycle
shows only when one of them is the first to be imported, as a user's script may do)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).parents[1] / "torchrl_cdd"

#: one interpreter: for each module, every torchrl_cdd module is dropped from sys.modules and the module imported
#: first (torch, TorchRL and PyBullet stay loaded, so each import takes a fraction of a second)
SCRIPT = """
import importlib, sys
failed = []
for name in sys.argv[1:]:
    for loaded in [m for m in sys.modules if m == "torchrl_cdd" or m.startswith("torchrl_cdd.")]:
        del sys.modules[loaded]
    try:
        importlib.import_module(name)
    except Exception as err:
        failed.append(f"{name}: {type(err).__name__}: {err}")
print("\\n".join(failed))
sys.exit(1 if failed else 0)
"""


def test_every_module_imports_first() -> None:
    names = sorted(
        ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__")
        for path in PACKAGE.rglob("*.py")
        if path.name != "__main__.py"
    )
    proc = subprocess.run([sys.executable, "-c", SCRIPT, *names], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]


def _subpackage_imports() -> dict[str, set[str]]:
    """Which of the package's subpackages (and top-level modules) each imports, counting imports inside functions."""
    import ast

    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        unit = parts[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("torchrl_cdd."):
                other = node.module.split(".")[1]
                if other != unit:
                    graph.setdefault(unit, set()).add(other)
    return graph


def test_no_two_subpackages_import_each_other_even_inside_a_function() -> None:
    graph = _subpackage_imports()
    assert "trainers" in graph.get("play", set())  # the graph sees the package's real imports

    def reaches(start: str, goal: str, seen: set[str]) -> bool:
        return any(n == goal or (n not in seen and reaches(n, goal, seen | {n})) for n in graph.get(start, ()))

    cycles = sorted(unit for unit in graph if reaches(unit, unit, {unit}))
    assert cycles == [], f"subpackages in an import cycle: {cycles}"
