"""The README's two set-up commands work as written on a fresh machine: each creates its own virtual environment,
installs into it and runs. Slow (a fresh venv and installs, a few minutes); ``make test-all`` runs it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_readme_commands_work_in_a_clean_venv(tmp_path: Path) -> None:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    readme = (ROOT / "README.md").read_text()
    assert "make train" in readme and "make test" in readme and "make smoke" in readme
    venv = tmp_path / "venv"
    base = [f"VENV={venv}", f"PYTHON_BASE={sys.executable}"]
    # The test command as written (one test file, to keep it short), then the train command on the smoke preset.
    test = subprocess.run(
        ["make", "-C", str(ROOT), "test", *base, "ARGS=tests/test_language.py"],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert test.returncode == 0, test.stdout[-3000:] + test.stderr[-3000:]
    assert (venv / "bin" / "python").exists() and " passed" in test.stdout
    run_dir = tmp_path / "run"
    train = subprocess.run(
        ["make", "-C", str(ROOT), "smoke", *base, f"ARGS=epochs=2 hydra.run.dir={run_dir}"],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert train.returncode == 0, train.stdout[-3000:] + train.stderr[-3000:]
    assert (run_dir / "episodes.csv").exists() and (run_dir / "checkpoints" / "last.pt").exists()
