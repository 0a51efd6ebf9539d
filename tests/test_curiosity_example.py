"""The reuse example and its benchmark run end to end: stock SACLoss with no bonus, KL curiosity or TorchRL's RND."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "curiosity_in_your_agent.py"


def _load_example():
    spec = importlib.util.spec_from_file_location("curiosity_in_your_agent", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_runs_every_agent_and_reports_exploration(capsys) -> None:
    example = _load_example()
    records = example.main(
        ["--steps", "200", "--init-random-frames", "100", "--batch-size", "32", "--seeds", "0", "--agents"]
        + list(example.AGENTS)
    )
    printed = capsys.readouterr().out
    assert all(f"{agent} seed 0: visited" in printed for agent in example.AGENTS)
    by_agent = {r["agent"]: r for r in records}
    for record in by_agent.values():
        assert 0.0 < record["visited_fraction"] <= 1.0
        assert -1.2 <= record["max_position"] <= 0.6
        assert [p["step"] for p in record["curve"]] == sorted(p["step"] for p in record["curve"])
    # Stock SAC reads the task's reward; the bonus agents add a positive bonus to it.
    assert by_agent["sac"]["mean_scaled_bonus"] == 0.0
    assert by_agent["kl"]["mean_scaled_bonus"] > 0.0 and by_agent["rnd"]["mean_scaled_bonus"] > 0.0
    assert by_agent["kl"]["mean_raw_bonus"] > 0.0 and by_agent["disagreement"]["mean_raw_bonus"] > 0.0
    assert by_agent["disagreement"]["mean_scaled_bonus"] > 0.0
    # The bonuses are normalised by running statistics that really were updated (RND's only in training mode).
    for agent in example.WORLD_MODEL_AGENTS:
        assert by_agent[agent]["bonus_statistics_count"] > 1000
    assert by_agent["rnd"]["bonus_statistics_count"] > 100


def test_the_example_reports_progress_and_a_ctrl_c_ends_it_cleanly(tmp_path: Path) -> None:
    import signal
    import subprocess

    example = _load_example()
    points = []
    example.run(
        agent="sac", steps=300, seed=0, init_random_frames=100, batch_size=32, record_every=100, progress=points.append
    )
    assert [p["step"] for p in points] == [100, 200, 300] and all("goals" in p for p in points)

    argv = [
        sys.executable,
        str(EXAMPLE),
        "--steps",
        "300",
        "--init-random-frames",
        "100",
        "--batch-size",
        "32",
        "--seeds",
        "0",
        "1",
        "--agents",
        "sac",
    ]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    first = ""
    while not first.startswith("sac seed 0:"):  # the first run's summary line: then press Ctrl-C
        first = proc.stdout.readline()
        assert first or proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert "interrupted: 1 of 2 runs finished" in err and "Traceback" not in err


def test_the_target_entropy_reaches_sac_and_tunes_alpha() -> None:
    example = _load_example()
    settings = {"agent": "sac", "steps": 150, "seed": 0, "init_random_frames": 50, "batch_size": 16}
    default = example.run(**settings)
    wide = example.run(**settings, target_entropy=0.5)
    assert default["target_entropy"] == -1.0  # TorchRL's "auto": minus the action's dimension
    assert wide["target_entropy"] == 0.5
    # A higher target makes the temperature's loss push alpha up: after the same updates it ends higher.
    assert wide["final_alpha"] > default["final_alpha"]


def test_the_initial_temperature_reaches_sac_and_the_curve_tracks_alpha_and_entropy() -> None:
    example = _load_example()
    settings = {"agent": "sac", "steps": 200, "seed": 0, "init_random_frames": 50, "batch_size": 16}
    cold = example.run(**settings, alpha_init=0.1, record_every=50)
    # 200 updates of log(alpha) at Adam's 3e-4 move it by at most ~6 %: it ends near where it started.
    assert 0.093 < cold["final_alpha"] < 0.107
    tracked = [p for p in cold["curve"] if "alpha" in p]
    assert [p["step"] for p in tracked] == [100, 150, 200]  # every point after the first updates
    # A point is taken before its batch's 50 updates, so the last one is at most 50 Adam steps from the end.
    assert abs(math.log(cold["final_alpha"] / tracked[-1]["alpha"])) <= 50 * 3e-4 * 1.01
    assert all(0.09 < p["alpha"] < 0.11 and -5.0 < p["entropy"] < 1.0 for p in tracked)  # tanh-Normal on [-1, 1]
    with pytest.raises(SystemExit):
        example.main(["--alpha-init", "0", "--steps", "100"])


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("alpha_init", -0.1),
        ("alpha_init", float("nan")),
        ("gamma", 0.0),
        ("normalize_decay", 1.5),
        ("updates_per_step", float("inf")),
        ("target_entropy", float("nan")),
        ("target_entropy", "high"),
        ("coefficient", -1.0),
        ("action_noise", float("nan")),
        ("noise_steps", 0.5),
        ("init_random_frames", 500),
        ("steps", 0),
    ],
)
def test_run_refuses_a_setting_out_of_range_naming_it(name: str, value: object, capsys) -> None:
    example = _load_example()
    settings = {"agent": "sac", "steps": 200, "seed": 0, "init_random_frames": 100} | {name: value}
    with pytest.raises(ValueError, match=rf"^{name} must be .*got {value!r}"):
        example.run(**settings)  # refused before any env is made
    if isinstance(value, str):
        return  # the CLI's float type refuses it already
    flag = "--" + name.replace("_", "-")
    with pytest.raises(SystemExit):
        example.main(["--steps", "200", "--init-random-frames", "100", flag, str(value)])
    assert f"{flag} must be" in capsys.readouterr().err


def test_correlated_noise_has_the_stated_sd_and_correlation_time() -> None:
    example = _load_example()
    env = example.make_env(0)
    noise = example.correlated_noise(env, std=0.3, steps=10.0)
    torch.manual_seed(0)
    td = TensorDict({"action": torch.zeros(4096, 1), "is_init": torch.ones(4096, 1, dtype=torch.bool)}, [4096])
    trace = []
    for _ in range(60):  # 4,096 independent chains, from 0 at the episode's first step
        td["action"] = torch.zeros(4096, 1)
        td = noise(td)
        td["is_init"] = torch.zeros(4096, 1, dtype=torch.bool)
        trace.append(td["action"].clone())
    x = torch.stack(trace)  # (step, chain, 1)
    late = x[40:]  # near stationarity: sd 0.3, lag-10 correlation (1 - 1/10)^10 = 0.35
    assert abs(late.std().item() - 0.3) < 0.02
    lagged = torch.corrcoef(torch.stack([x[40:50].reshape(-1), x[50:60].reshape(-1)]))[0, 1].item()
    assert abs(lagged - 0.9**10) < 0.05
    assert x[0].abs().max() < x[40:].abs().max()  # it starts from 0, not from its stationary spread
    td["is_init"] = torch.ones(4096, 1, dtype=torch.bool)  # a new episode: the chain restarts from 0,
    td["action"] = torch.zeros(4096, 1)  # so its first step has the innovation's sd alone, 0.3 * (2/10 - 1/100)^0.5
    assert abs(noise(td)["action"].std().item() - 0.3 * 0.19**0.5) < 0.01
    with pytest.raises(ValueError, match="std > 0 and steps >= 1"):
        example.correlated_noise(env, std=0.3, steps=0.5)
    with pytest.raises(ValueError, match="action_noise must be a finite number >= 0"):
        example.run(agent="sac", steps=100, seed=0, init_random_frames=50, action_noise=-1.0)


def test_coverage_by_hand() -> None:
    example = _load_example()
    coverage = example.Coverage(grid=2)
    obs = torch.tensor([[-1.2, -0.07], [0.6, 0.07], [0.59, 0.069], [-0.3, 0.0]])
    # cells: (0, 0), (1, 1), (1, 1), (1, 1) -> 2 of 4 visited
    assert coverage.update(obs) == 0.5
    assert coverage.update(torch.tensor([[-1.0, 0.05]])) == 0.75


def test_benchmark_summarises_and_resumes_from_its_run_files(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import curiosity_exploration

    argv = ["--out", str(tmp_path), "--agents", "sac", "--seeds", "0", "--steps", "200", "--init-random-frames", "100"]
    argv += ["--jobs", "1"]
    summary = curiosity_exploration.main(argv)
    run_file = tmp_path / "runs" / "sac_seed0.json"
    record = json.loads(run_file.read_text())
    assert summary["sac"]["runs"] == 1 and summary["sac"]["coverage"] == [record["visited_fraction"]]
    assert (tmp_path / "coverage.png").stat().st_size > 0
    assert "| stock SAC | " in (tmp_path / "summary.md").read_text()
    stamp = run_file.stat().st_mtime_ns
    curiosity_exploration.main(argv)  # resumed: the finished run is read back, not rerun
    assert run_file.stat().st_mtime_ns == stamp
    with pytest.raises(SystemExit):
        curiosity_exploration.main([*argv[:-2], "--steps", "300", "--jobs", "1"])  # other settings, same folder
    bad_values = (["--gamma", "1.5"], ["--coefficient", "-1"], ["--updates-per-step", "0"], ["--target-entropy", "nan"])
    bad_values += (["--alpha-init", "0"],)
    for bad in (*bad_values, ["--action-noise", "-0.1"], ["--action-noise", "0.5", "--noise-steps", "0.5"]):
        with pytest.raises(SystemExit):  # refused before anything runs or is written
            curiosity_exploration.main(["--out", str(tmp_path / "bad"), *argv[2:], *bad])
        assert not (tmp_path / "bad").exists()


def test_benchmark_table_counts_seeds_that_reach_the_goal() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import curiosity_exploration

    assert curiosity_exploration.AGENTS == _load_example().AGENTS

    curve = [
        {"step": 1000, "visited_fraction": 0.2},
        {"step": 2000, "fresh_kl": 0.8, "replay_kl": 0.1, "visited_fraction": 0.3},  # grew
        {"step": 3000, "fresh_kl": 0.1, "replay_kl": 0.1, "visited_fraction": 0.3},  # flat
    ]
    records = [
        {"agent": "kl", "seed": s, "first_goal_step": f, "visited_fraction": v, "max_position": 0.5, "goals": g}
        | {"curve": curve if s == 0 else [], "mean_raw_bonus": 0.01, "mean_scaled_bonus": 0.2, "final_alpha": a}
        for s, f, v, g, a in ((0, 4000, 0.5, 80, 0.05), (1, None, 0.3, 0, 1.6e-4), (2, 8000, 0.7, 2, 1.8e-4))
    ]
    for record, entropy in zip(
        records, (-1.0, 0.68, 0.5), strict=True
    ):  # SAC's entropy estimate, kept from the first updates
        record["curve"] = [*record["curve"], {"step": 4000, "visited_fraction": 0.3, "alpha": 0.1, "entropy": entropy}]
    summary = curiosity_exploration.summarise(records, ["kl"], 10_000)
    assert summary["kl"]["reached"] == 2 and summary["kl"]["runs"] == 3
    assert summary["kl"]["median_first_goal"] == 6000
    assert abs(summary["kl"]["coverage_mean"] - 0.5) < 1e-9
    assert "| SAC + KL curiosity | 2/3 | 6,000 (4,000, —, 8,000) |" in curiosity_exploration.table(summary)
    # the novelty ratios: 8 and 1 -> median 4.5, max 8, half of the checkpoints above 3
    assert summary["kl"]["novelty_ratio_median"] == 4.5 and summary["kl"]["novelty_ratio_max"] == 8.0
    assert "| 4.50 | 8.0 | 50 % |" in curiosity_exploration.novelty_table(summary)
    # split by whether the window visited a new cell: 8 where coverage grew, 1 where it did not, half flat
    assert summary["kl"]["novelty_ratio_growing_median"] == 8.0 and summary["kl"]["novelty_ratio_flat_median"] == 1.0
    assert "| 8.00 | 1.00 | 50 % |" in curiosity_exploration.novelty_table(summary)
    # SAC's final temperature: the run with 80 goals exploited the goal; the one with 2 did not, with the one with 0
    assert summary["kl"]["alpha_exploited_median"] == 0.05 and summary["kl"]["alpha_other_median"] == pytest.approx(
        1.7e-4
    )
    # and the policy's entropy at the last point that has one: -1.0 where it exploited, 0.68 and 0.5 elsewhere
    assert summary["kl"]["final_entropy"] == [-1.0, 0.68, 0.5]
    assert summary["kl"]["entropy_other_median"] == pytest.approx(0.59)
    row = "| SAC + KL curiosity | 1 | 0.05 | -1.00 | 2 | 0.00017 | 0.59 |"
    assert row in curiosity_exploration.temperature_table(summary)
    records[0].pop("final_alpha")  # a record written before α was kept
    records[2]["curve"] = []  # and one written before the entropy was
    summary = curiosity_exploration.summarise(records, ["kl"], 10_000)["kl"]
    assert summary["exploited_runs"] == 0 and summary["other_runs"] == 2
    assert summary["entropy_exploited_median"] == -1.0 and summary["entropy_other_median"] == 0.68
