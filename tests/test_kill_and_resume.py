"""A run stopped any way resumes as if never stopped (``benchmarks/kill_test.py``): the same command relaunched
after SIGTERM, SIGKILL, SIGINT and SIGHUP at seeded random moments gives the uninterrupted run's episodes, scalars
and final parameters, and leaves no file behind. Three stops in the default suite; twenty in each preset's slow
test."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "kill_test.py"
CHECKS = (
    "episodes.csv byte-identical",
    "scalars.csv equal but time/*",
    "TensorBoard scalars equal but time/*",
    "final parameters equal",
    "the same files, none left over",
)


def _kill_test(out: Path, stops: int, seed: int, *overrides: str) -> str:
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(out), "--stops", str(stops), "--seed", str(seed), "--", *overrides],
        capture_output=True,
        text=True,
        timeout=3600,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    for check in CHECKS:
        assert f"ok   {check}" in done.stdout, done.stdout
    assert f"; {stops} stops" in done.stdout, done.stdout
    return done.stdout


def test_three_stops_of_a_short_run_resume_exactly(tmp_path: Path) -> None:
    out = _kill_test(tmp_path, 3, 2, "epochs=12", "checkpoint.every=2")
    # seed 2 draws a SIGTERM in the start-up and two SIGINTs, one during training (exit 130 after a checkpoint)
    assert "SIGTERM" in out and "exit  130" in out


@pytest.mark.slow
@pytest.mark.parametrize(
    "overrides",
    [
        (),  # the smoke preset: fidelity=reference
        ("fidelity=improved", "replay.hindsight=1.0", "loss.sac_updates=8"),  # the fast presets' levers
        ("preset=exp3_exceptions", "replay.batch_size=8"),  # Experiment 3's exception map
        # the SAC-GRU baseline: its run has a win (an episode ending early) at epoch 51, after which a collector
        # that acted ahead into the next episode left steps that no checkpoint held (docs/training.rst)
        ("preset=baseline_sac_gru", "env.vocabulary=1", "replay.batch_size=8"),
    ],
    ids=["reference", "fast-levers", "exceptions", "sac-gru"],
)
def test_twenty_stops_resume_exactly(tmp_path: Path, overrides: tuple[str, ...]) -> None:
    _kill_test(tmp_path, 20, 0, "epochs=60", *overrides)
