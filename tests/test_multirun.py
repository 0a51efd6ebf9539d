"""Experiment presets and multi-seed runs: every experiment of the paper composes and validates, and a Hydra
multirun of two seeds runs locally in parallel processes into one folder per condition, and resumes."""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "torchrl_cdd" / "configs"


def _train_module():
    spec = importlib.util.spec_from_file_location("train_cdd", ROOT / "examples" / "train_cdd.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: preset -> what it must set (issue 6's list: Experiments 1-3 with the 120k no-curiosity run and the control,
#: and the baseline's two runs).
EXPERIMENTS = {
    "exp1_no_curiosity": {"loss.curiosity": "none", "env.vocabulary": 3, "epochs": 60000},
    "exp1_sensory_motor": {"loss.curiosity": "sensory_motor", "env.vocabulary": 3, "epochs": 60000},
    "exp1_all_curiosity": {"loss.curiosity": "all", "env.vocabulary": 3, "epochs": 60000},
    "exp1_no_curiosity_long": {"loss.curiosity": "none", "env.vocabulary": 3, "epochs": 120000},
    "exp2_set1": {"loss.curiosity": "all", "env.vocabulary": 1},
    "exp2_set2": {"loss.curiosity": "all", "env.vocabulary": 2},
    "exp2_set3": {"loss.curiosity": "all", "env.vocabulary": 3},
    "exp3_exceptions": {"env.exceptions": "exceptions", "loss.curiosity": "all"},
    "exp3_control": {"env.exceptions": "pseudo_exceptions", "loss.curiosity": "all"},
    "fast": {"fidelity": "improved", "loss.curiosity": "all", "replay.hindsight": 1.0, "loss.sac_updates": 8},
    "fast_no_curiosity": {"fidelity": "improved", "loss.curiosity": "none", "replay.hindsight": 1.0},
    "baseline_sac_gru": {"agent.architecture": "sac_gru", "loss.curiosity": "none", "env.verbs": None},
    "baseline_sac_gru_three": {
        "agent.architecture": "sac_gru",
        "loss.curiosity": "none",
        "env.verbs": ["watch", "be near", "push forward"],
    },
}


@pytest.mark.parametrize("preset", sorted(EXPERIMENTS))
def test_every_experiment_has_a_preset_that_validates(preset: str) -> None:
    train = _train_module()
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"preset={preset}"])
    train.validate(cfg)
    assert cfg.experiment == preset  # the run folder: outputs/<preset>/seed<N>, multirun/<preset>/seed<N>
    for key, expected in EXPERIMENTS[preset].items():
        value = cfg
        for part in key.split("."):
            value = value[part]
        value = list(value) if hasattr(value, "__len__") and not isinstance(value, str) else value
        assert value == expected, (preset, key, value)
    if preset == "baseline_sac_gru":  # a bad combination names the key
        with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
            bad = compose(config_name="config", overrides=[f"preset={preset}", "loss.curiosity=all"])
        with pytest.raises(train.ConfigError, match="loss.curiosity"):
            train.validate(bad)


def test_the_example_refuses_a_device_this_machine_lacks(monkeypatch: pytest.MonkeyPatch) -> None:
    train = _train_module()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["preset=smoke", "device=cuda"])
    with pytest.raises(train.ConfigError, match="config value device is 'cuda', but torch sees no CUDA device"):
        train.validate(cfg)


def _multirun(cwd: Path, *overrides: str, launcher: str = "parallel") -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "train_cdd.py"),
            "-m",
            "preset=smoke",
            "seed=0,1",
            f"hydra/launcher={launcher}",
            "threads=1",
            "logger.progress_bar=false",
            "logger.backend=none",
            "eval.sweep_every=0",
            *overrides,
        ],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _train_rows(run: Path) -> list[dict[str, str]]:
    with (run / "episodes.csv").open() as f:
        return [r for r in csv.DictReader(f) if r["phase"] == "train"]


def test_two_seed_multirun_runs_in_parallel_into_one_folder_and_resumes(tmp_path: Path) -> None:
    proc = _multirun(tmp_path, "epochs=2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    condition = tmp_path / "multirun" / "smoke"
    launcher = yaml.safe_load((condition / "multirun.yaml").read_text())["hydra"]["launcher"]
    assert "joblib" in launcher["_target_"].lower() and launcher["n_jobs"] == -1  # one process per core
    first = {}
    for seed in (0, 1):
        run = condition / f"seed{seed}"
        assert yaml.safe_load((run / "config.yaml").read_text())["seed"] == seed
        first[seed] = _train_rows(run)
        assert [r["epoch"] for r in first[seed]] == ["1", "2"]
        assert torch.load(run / "checkpoints" / "last.pt", weights_only=True)["epoch"] == 2
    assert [(r["verb"], r["colour"], r["shape"]) for r in first[0]] != [
        (r["verb"], r["colour"], r["shape"]) for r in first[1]
    ]  # two seeds, two different runs

    # the same command with more epochs continues each run from its own checkpoint (Hydra's basic launcher here,
    # one process for both runs: the resume is per run folder whatever the launcher, and this saves two start-ups)
    proc = _multirun(tmp_path, "epochs=3", launcher="basic")
    assert proc.returncode == 0, proc.stderr[-3000:]
    for seed in (0, 1):
        rows = _train_rows(condition / f"seed{seed}")
        assert [r["epoch"] for r in rows] == ["1", "2", "3"]
        assert rows[:2] == first[seed]
