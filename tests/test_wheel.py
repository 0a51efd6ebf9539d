"""Installed, it trains: the wheel, installed in a fresh virtual environment, trains from an empty folder, resumes and
plays its checkpoint and the shipped robot, with the configs and weights inside the package (no repository on the
path).

The fresh environment borrows the test environment's dependencies (torch, TorchRL, PyBullet, Hydra, ...) through a
path entry, which adds that environment's site-packages folder without processing its ``.pth`` files, so the
repository's editable install is not seen: ``torchrl_cdd`` can only come from the wheel. It takes a few minutes on
a 2-core CPU, so it is marked slow and ``.ci/run`` runs it as its own step.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(command: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


@pytest.mark.slow
def test_the_installed_wheel_trains_resumes_and_plays(tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = wheels.glob("torchrl_cdd-*.whl")

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=300)
    python = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    (site / "borrowed_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    installed = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--target", str(site), str(wheel)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert installed.returncode == 0, installed.stderr[-3000:]
    # pip --target does not write console scripts: the entry point the wheel declares is checked in its metadata
    (entry_points,) = site.glob("torchrl_cdd-*.dist-info/entry_points.txt")
    assert "cdd-train = torchrl_cdd.train:run" in entry_points.read_text()

    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    where = _run([str(python), "-c", "import torchrl_cdd, sys; print(torchrl_cdd.__file__)"], empty, env)
    assert where.returncode == 0 and where.stdout.strip().startswith(str(site)), where.stdout + where.stderr

    train = [str(python), "-m", "torchrl_cdd.train", "preset=smoke", "logger.progress_bar=false", "eval.sweep_every=0"]
    first = _run([*train, "epochs=2"], empty, env)
    assert first.returncode == 0, first.stderr[-3000:]
    run = empty / "outputs" / "smoke" / "seed0"
    assert (run / "checkpoints" / "last.pt").exists()
    second = _run([*train, "epochs=3"], empty, env)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "resuming from epoch 2 of 3" in second.stdout

    played = _run(
        [str(python), "-m", "torchrl_cdd.play", "--checkpoint", str(run), "--command", "push left red pillar"],
        empty,
        env,
    )
    assert played.returncode == 0, played.stderr[-3000:]
    assert (run / "videos" / "play_push_left_red_pillar.mp4").stat().st_size > 0

    # the shipped robot is package data: it plays from the wheel, into the current folder
    pretrained = _run(
        [str(python), "-m", "torchrl_cdd.play", "--pretrained", "--command", "push left red cone", "--size", "32"],
        empty,
        env,
    )
    assert pretrained.returncode == 0, pretrained.stderr[-3000:]
    assert pretrained.stdout.startswith("push left red cone (train goal): ")
    assert (empty / "play_push_left_red_cone.mp4").stat().st_size > 0
