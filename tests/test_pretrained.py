"""The shipped robot (:mod:`torchrl_cdd.pretrained`): its weights load safely, its card says what the committed rows
say, and it replays the run's own sweep; ``python -m torchrl_cdd.play --pretrained`` films it with no training."""

from __future__ import annotations

import csv
import gzip
import shutil
import sys
from pathlib import Path

import pytest
import torch
from PIL import Image

from torchrl_cdd.play import main
from torchrl_cdd.pretrained import file_sha256, load_robot, robot_card, robot_weights
from torchrl_cdd.trainers.trained_agent import load_agent
from torchrl_cdd.trainers.weights import WEIGHTS_FORMAT

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import ship_robot  # noqa: E402


@pytest.fixture(scope="module")
def card() -> dict:
    return robot_card()


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _sweep_rows(card: dict) -> list[dict[str, str]]:
    """The committed rows of the run's deterministic sweep at its last epoch, in the order it played them."""
    with gzip.open(ROOT / card["rows"] / "episodes.csv.gz", "rt") as file:
        rows = list(csv.DictReader(file))
    return [r for r in rows if r["phase"] == "sweep_deterministic" and int(r["epoch"]) == card["epochs"]]


def test_the_weights_load_with_weights_only_and_are_the_cards(card: dict) -> None:
    payload = torch.load(robot_weights(), map_location="cpu", weights_only=True)
    assert payload["format"] == WEIGHTS_FORMAT
    assert set(payload["state"]) == {"world_model", "sac"}  # no optimiser, no replay
    provenance = payload["provenance"]
    assert (provenance["preset"], provenance["seed"], provenance["epochs"]) == (
        card["preset"],
        card["seed"],
        card["epochs"],
    )
    assert [launch["commit"] for launch in provenance["launches"]][-1] == card["commits"][-1]
    assert not any(launch["dirty"] for launch in provenance["launches"])
    assert file_sha256(robot_weights()) == card["weights_sha256"]
    # the compact form: world model, actor, critics and their targets in fp32, about 11 MB
    assert 8e6 < robot_weights().stat().st_size < 14e6


def test_the_cards_rates_are_the_committed_rows(card: dict) -> None:
    recounted = ship_robot.measured_rates(
        ROOT / card["rows"], preset=card["preset"], seed=card["seed"], epochs=card["epochs"], block=1000
    )
    assert card["measured"] == recounted
    unlearned = card["measured"]["unlearned_sweep_deterministic"]
    assert unlearned["n"] == 120 and unlearned["wins"] == sum(
        int(r["success"]) for r in _sweep_rows(card) if r["split"] == "test"
    )
    # the replay of the full sweep equals it (what ship_robot.py checked on the machine that trained it)
    assert card["replay"]["all/unlearned"] == unlearned


def test_the_robot_replays_the_first_goals_of_its_runs_sweep(robot, card: dict) -> None:
    """On the machine that trained it the replay is the recorded sweep episode for episode (the slow test below
    checks every episode there); another CPU model rounds the last bits otherwise, and an episode may end a step
    or an outcome apart, so here one of the eight may differ."""
    assert robot.epoch == card["epochs"] and robot.seed == card["seed"]
    played = robot.evaluator().sweep(robot.epoch, modes=(True,), splits=("train",), max_goals=8)
    recorded = [r for r in _sweep_rows(card) if r["split"] == "train"][:8]
    assert [(r.verb, r.colour, r.shape) for r in played] == [
        (int(r["verb"]), int(r["colour"]), int(r["shape"])) for r in recorded
    ]
    same = [(p.success, p.steps) == (int(r["success"]), int(r["steps"])) for p, r in zip(played, recorded, strict=True)]
    assert sum(same) >= 7, same
    assert 0 < sum(int(r["success"]) for r in recorded) < 8  # the goals tell a trained robot from a random one


def test_play_pretrained_films_a_command_in_the_current_folder(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["--pretrained", "--command", "push left red cone", "--size", "32", "--deterministic"]) == 0
    printed = capsys.readouterr().out
    video = Path("play_push_left_red_cone.mp4")
    assert printed.splitlines()[0].startswith("push left red cone (train goal): ")
    assert f"video: {video}" in printed and video.stat().st_size > 0
    gif = tmp_path / "cone.gif"
    assert main(["--pretrained", "--command", "push left red cone", "--size", "32", "--out", str(gif)]) == 0
    steps = int(capsys.readouterr().out.splitlines()[0].rsplit(", ", 1)[1].split()[0])
    assert Image.open(gif).n_frames == steps + 1


def test_pretrained_and_a_checkpoint_exclude_each_other(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--pretrained", "--checkpoint", str(tmp_path), "--command", "watch red pole"])
    assert stop.value.code == 2 and "not allowed with argument" in capsys.readouterr().err


def test_a_run_folder_with_only_its_weights_loads(tmp_path: Path, robot) -> None:
    shutil.copyfile(robot_weights(), tmp_path / "weights.pt")
    loaded = load_agent(tmp_path)
    assert loaded.path == tmp_path / "weights.pt" and loaded.epoch == robot.epoch
    for a, b in zip(loaded.actor.parameters(), robot.actor.parameters(), strict=True):
        assert torch.equal(a, b)


@pytest.mark.slow
def test_play_pretrained_split_all_prints_the_runs_sweep(card: dict, capsys) -> None:
    """The full sweep's replay, episode for episode as the run recorded it (on the machine that trained the robot):
    each goal's success and steps, and the card's totals."""
    assert main(["--pretrained", "--split", "all", "--deterministic"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"the deterministic sweep of run seed {card['seed']} at epoch {card['epochs']:,}"
    recorded = _sweep_rows(card)
    table = lines[2 : 2 + len(recorded)]
    assert [line.split()[-2:] for line in table] == [
        ["yes" if r["success"] == "1" else "no", r["steps"]] for r in recorded
    ]
    for split, which in (("train", "learned"), ("test", "unlearned")):
        rate = card["replay"][f"all/{which}"]
        assert any(line.startswith(f"{split}: {rate['wins']}/{rate['n']} goals") for line in lines[-2:])


@pytest.mark.parametrize("seed", ["-1", str(2**32), "x"])
def test_a_bad_seed_is_one_line_naming_the_option(seed: str, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--pretrained", "--split", "test", "--seed", seed])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "argument --seed" in err and "Traceback" not in err


@pytest.mark.slow
@pytest.mark.parametrize("split, deterministic", [("test", True), ("train", False)])
def test_a_split_alone_replays_its_part_of_the_runs_sweep(robot, card: dict, split: str, deterministic: bool) -> None:
    """``--split test`` (after the learned goals, played unreported) and a stochastic split (after the whole
    deterministic sweep) are the run's own episodes, on the machine that trained the robot."""
    from torchrl_cdd.play import replay_split

    phase = "sweep_deterministic" if deterministic else "sweep_stochastic"
    with gzip.open(ROOT / card["rows"] / "episodes.csv.gz", "rt") as file:
        rows = [r for r in csv.DictReader(file) if r["phase"] == phase and int(r["epoch"]) == card["epochs"]]
    recorded = [(r["success"] == "1", int(r["steps"])) for r in rows if r["split"] == split]
    played = replay_split(robot, split, deterministic=deterministic, size=32)
    assert [(film.success, film.steps) for _, film in played] == recorded
