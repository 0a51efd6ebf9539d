"""What a run records of the code it ran, the resume on other code, the sweeps' isolation from training, the
unlearned curve and the compact weights a completed run leaves."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest
import torch
from _runs import QUIET_RUN

from torchrl_cdd.provenance import CodeVersion, current_code, source_digest
from torchrl_cdd.trainers import CDDTrainingRun, CheckpointError, load_checkpoint
from torchrl_cdd.trainers.evaluation import sweep_seed
from torchrl_cdd.trainers.run_folder import LAUNCH_COLUMNS, OtherCodeError, record_launch
from torchrl_cdd.trainers.weights import WEIGHTS_FORMAT, load_weights

SMALL = {**QUIET_RUN, "test_every": 2, "sweep_max_goals": 2}


def _read(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------------------------------ the code
def test_the_source_digest_follows_every_source_file_and_nothing_else(tmp_path: Path) -> None:
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.yaml").write_text("k: 1\n")
    first = source_digest(package)
    (package / "notes.txt").write_text("not code")
    (package / "sub" / "__pycache__").mkdir()
    (package / "sub" / "__pycache__" / "b.py").write_text("cached")
    assert source_digest(package) == first
    (package / "sub" / "b.yaml").write_text("k: 2\n")
    assert source_digest(package) != first
    (package / "sub" / "b.yaml").write_text("k: 1\n")
    (package / "sub" / "b.yaml").rename(package / "b.yaml")  # same content, another place
    assert source_digest(package) != first


def test_code_versions_differ_by_their_identity_not_by_their_commit() -> None:
    here = current_code()
    assert here.source == source_digest() and here.torch == str(torch.__version__)
    docs_only = dataclasses.replace(here, commit="0" * 40, dirty=False)
    assert here.differences(docs_only) == []
    other = dataclasses.replace(here, source="f" * 64, torch="9.9")
    assert here.differences(other) == [f"source {here.source[:12]} -> ffffffffffff", f"torch {here.torch} -> 9.9"]
    assert CodeVersion.from_dict({"source": "x"}).describe().startswith("torchrl-cdd None outside a git checkout")


def test_a_launch_record_gains_the_code_columns_and_keeps_older_rows(tmp_path: Path) -> None:
    path = tmp_path / "launches.csv"
    path.write_text("time,host,pid,start_epoch,epochs,threads\n2026-01-01 00:00:00,old,1,0,10,1\n")
    record_launch(tmp_path, start_epoch=10, epochs=20, code=current_code())
    rows = _read(path)
    assert list(rows[0]) == list(LAUNCH_COLUMNS)
    assert rows[0]["host"] == "old" and rows[0]["source"] == ""
    assert rows[1]["start_epoch"] == "10" and rows[1]["source"] == current_code().source


def test_each_launch_records_its_code_and_a_resume_on_other_code_is_refused_unless_allowed(
    tmp_path: Path, monkeypatch
) -> None:
    import torchrl_cdd.trainers.run as run_module

    CDDTrainingRun(tmp_path, epochs=2, seed=0, checkpoint_every=2, **SMALL).train()
    code = current_code()
    (launch,) = _read(tmp_path / "launches.csv")
    assert launch["source"] == code.source and launch["torchrl"] == code.torchrl
    saved = load_checkpoint(tmp_path / "checkpoints" / "last.pt")["state"]["launches"]
    assert saved == [{"start_epoch": 0, "checkpoint": "", **code.as_dict()}]

    other = dataclasses.replace(code, source="e" * 64)
    monkeypatch.setattr(run_module, "current_code", lambda: other)
    with pytest.raises(OtherCodeError, match=r"other code \(source .* -> eeeeeeeeeeee\).*allow_other_code=true"):
        CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=2, **SMALL)
    run = CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=2, allow_other_code=True, **SMALL)
    run.train()
    launches = _read(tmp_path / "launches.csv")
    assert [r["start_epoch"] for r in launches] == ["0", "2"] and launches[1]["source"] == "e" * 64
    saved = load_checkpoint(tmp_path / "checkpoints" / "last.pt")["state"]["launches"]
    assert [s["source"] for s in saved] == [code.source, "e" * 64]


def test_a_checkpoint_without_a_code_record_is_other_code(tmp_path: Path) -> None:
    from torchrl_cdd.trainers.run_folder import check_resume_code

    with pytest.raises(OtherCodeError, match="recorded no code"):
        check_resume_code("last.pt", [], current_code(), allow=False)
    line = check_resume_code("last.pt", None, current_code(), allow=True)
    assert line.startswith("resuming on other code (checkpoint.allow_other_code=true)")
    assert check_resume_code("last.pt", [current_code().as_dict()], current_code(), allow=False) is None


# ------------------------------------------------------------------------------------------------ the sweeps
def _non_sweep(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [r for r in rows if not r["phase"].startswith("sweep")]


def test_sweeps_draw_no_number_that_training_uses(tmp_path: Path) -> None:
    """A run with full sweeps and the unlearned curve trains, tests and ends exactly as one without any."""
    plain = CDDTrainingRun(tmp_path / "plain", epochs=6, seed=2, checkpoint_every=0, **SMALL)
    plain.train()
    swept = CDDTrainingRun(
        tmp_path / "swept", epochs=6, seed=2, checkpoint_every=0, **{**SMALL, "sweep_every": 4, "unlearned_every": 2}
    )
    swept.train()
    rows = _read(tmp_path / "swept" / "episodes.csv")
    assert _non_sweep(rows) == _read(tmp_path / "plain" / "episodes.csv")
    for k, v in plain.losses.sac.state_dict().items():
        assert torch.equal(v, swept.losses.sac.state_dict()[k]), k
    # the curve at 2 and 6 (deterministic, unlearned goals only); the full sweep at 4 covers the curve's epoch
    sweeps = {(r["epoch"], r["phase"], r["split"]) for r in rows if r["phase"].startswith("sweep")}
    assert sweeps == {
        ("2", "sweep_deterministic", "test"),
        ("4", "sweep_deterministic", "train"),
        ("4", "sweep_deterministic", "test"),
        ("4", "sweep_stochastic", "train"),
        ("4", "sweep_stochastic", "test"),
        ("6", "sweep_deterministic", "test"),
    }
    assert len([r for r in rows if r["epoch"] == "2" and r["phase"].startswith("sweep")]) == 2  # sweep_max_goals
    logged = {(r["epoch"], r["tag"]) for r in _read(tmp_path / "swept" / "scalars.csv")}
    assert ("2", "eval/sweep_deterministic/unlearned") in logged and (
        "6",
        "eval/sweep_deterministic/unlearned",
    ) in logged


def test_a_sweep_is_a_function_of_the_weights_the_seed_and_the_epoch(tmp_path: Path) -> None:
    """The same sweep twice from different random states gives the same rows: it seeds itself from (seed, epoch)."""
    run = CDDTrainingRun(tmp_path, epochs=2, seed=5, checkpoint_every=0, **SMALL)
    evaluator = run.evaluator
    try:
        before = torch.get_rng_state()
        first = evaluator.sweep(7, modes=(True, False), splits=("test",), max_goals=2)
        assert torch.equal(torch.get_rng_state(), before)  # the global state is restored
        torch.manual_seed(123)
        evaluator.generalisation_test(8)  # the test env's generator moves on
        again = evaluator.sweep(7, modes=(True, False), splits=("test",), max_goals=2)
    finally:
        run.close()
    assert [dataclasses.astuple(r) for r in first] == [dataclasses.astuple(r) for r in again]
    assert sweep_seed(5, 7) != sweep_seed(5, 8) and sweep_seed(5, 7) != sweep_seed(6, 7)


def test_the_unlearned_curve_runs_at_the_end_of_a_run_one_period_long_only(tmp_path: Path) -> None:
    CDDTrainingRun(tmp_path / "long", epochs=5, seed=0, checkpoint_every=0, **{**SMALL, "unlearned_every": 4}).train()
    epochs = {r["epoch"] for r in _read(tmp_path / "long" / "episodes.csv") if r["phase"].startswith("sweep")}
    assert epochs == {"4", "5"}
    CDDTrainingRun(tmp_path / "short", epochs=3, seed=0, checkpoint_every=0, **{**SMALL, "unlearned_every": 4}).train()
    assert not [r for r in _read(tmp_path / "short" / "episodes.csv") if r["phase"].startswith("sweep")]


# ------------------------------------------------------------------------------------------------ the weights
def test_a_completed_run_leaves_its_compact_weights_with_their_provenance(tmp_path: Path) -> None:
    run = CDDTrainingRun(tmp_path, epochs=3, seed=1, checkpoint_every=0, **SMALL)
    run.train()
    payload = load_weights(tmp_path / "weights.pt")
    assert payload["format"] == WEIGHTS_FORMAT and payload["epoch"] == 3
    assert set(payload["state"]) == {"world_model", "sac"}
    for k, v in run.agent.world_model.state_dict().items():
        assert torch.equal(payload["state"]["world_model"][k], v), k
    for k, v in run.losses.sac.state_dict().items():
        assert torch.equal(payload["state"]["sac"][k], v), k
    p = payload["provenance"]
    assert (p["preset"], p["seed"], p["epochs"], p["fidelity"]) == ("paper", 1, 3, "reference")
    assert p["launches"][0]["source"] == current_code().source and p["config"]["replay.capacity"] == 8
    assert payload["fingerprint"]["seed"] == 1
    torch.load(tmp_path / "weights.pt", weights_only=True)  # nothing but tensors and plain containers
    with pytest.raises(CheckpointError, match="'torchrl-cdd-weights' file; expected 'torchrl-cdd-checkpoint'"):
        load_checkpoint(tmp_path / "weights.pt")
    with pytest.raises(CheckpointError, match="expected 'torchrl-cdd-weights'"):
        load_weights(tmp_path / "checkpoints" / "last.pt")


def test_a_stopped_run_leaves_no_weights(tmp_path: Path) -> None:
    run = CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=2, **SMALL)
    run.request_stop()
    run.train()
    assert run.counter.epoch < 4 and not (tmp_path / "weights.pt").exists()
