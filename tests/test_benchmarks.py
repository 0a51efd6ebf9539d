"""The learning check's statistics: the figures it reports against the random policy."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import learning_check  # noqa: E402


def test_binomial_tail_is_the_upper_tail() -> None:
    # P(X >= 8) for X ~ Binomial(10, 1/2) = (45 + 10 + 1) / 1024
    assert learning_check.binomial_tail(8, 10, 0.5) == pytest.approx(56 / 1024)
    assert learning_check.binomial_tail(0, 10, 0.3) == 1.0
    assert learning_check.binomial_tail(10, 10, 0.3) == pytest.approx(0.3**10)
    # more successes are less likely under the same p
    assert learning_check.binomial_tail(60, 500, 0.08) < learning_check.binomial_tail(45, 500, 0.08)


def test_wilson_interval_brackets_the_rate() -> None:
    lo, hi = learning_check.wilson_interval(40, 500)
    assert lo < 40 / 500 < hi
    assert (lo, hi) == pytest.approx((0.0594, 0.1068), abs=5e-4)
    lo, hi = learning_check.wilson_interval(0, 100)
    assert lo == pytest.approx(0.0, abs=1e-12) and 0 < hi < 0.05
    assert all(math.isnan(v) for v in learning_check.wilson_interval(0, 0))


def test_learning_check_rejects_bad_arguments(tmp_path: Path) -> None:
    script = str(ROOT / "benchmarks" / "learning_check.py")
    for args, message in (
        (["--epochs", "0"], "--epochs"),
        (["--alpha-init", "-1"], "--alpha-init"),
        (["--report-only", "--out", str(tmp_path / "none")], "no run in"),
    ):
        proc = subprocess.run([sys.executable, script, *args], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert message in proc.stderr


def test_fidelity_harness_reads_the_reference_trace_and_compares() -> None:
    import fidelity

    reference = fidelity.reference_trace()
    assert min(reference) == 2 and max(reference) == 1000 and len(reference) == 999  # epoch 1 has no update
    # α on the reference's scale starts at 1 and falls by about Adam's lr per epoch while the entropy is high
    assert reference[2]["alpha"] == pytest.approx(1.0)
    assert reference[1000]["alpha"] == pytest.approx(math.exp(-3e-4 * 999), rel=0.01)
    assert math.isnan(reference[3]["q_pi"]) and not math.isnan(reference[2]["q_pi"])  # actor epochs only
    # a seed that equals the reference is inside every band; one far off is not
    same = {e: dict(r) for e, r in reference.items()}
    far = {e: {k: v * 3 for k, v in r.items()} for e, r in reference.items()}
    rows = fidelity.compare([same, same, same], reference, checkpoints=[100, 1000])
    assert rows and all(r["inside"] and r["ratio"] == pytest.approx(1.0) for r in rows if r["reference"])
    rows = fidelity.compare([far, far, far], reference, checkpoints=[1000])
    alpha = next(r for r in rows if r["quantity"] == "alpha")
    assert not alpha["inside"] and alpha["ratio"] == pytest.approx(3.0)


def test_prediction_interval_of_one_more_seed() -> None:
    import fidelity

    lo, hi = fidelity.prediction_interval([1.0, 2.0, 3.0])
    # mean 2, sd 1, t(2 df) = 4.303, sqrt(1 + 1/3)
    assert (lo, hi) == pytest.approx((2 - 4.303 * math.sqrt(4 / 3), 2 + 4.303 * math.sqrt(4 / 3)), rel=1e-4)
    assert all(math.isnan(v) for v in fidelity.prediction_interval([1.0]))


@pytest.mark.slow  # about a minute of training and timing on a busy 2-core machine
def test_vmap_update_speed_prints_its_table() -> None:
    script = str(ROOT / "benchmarks" / "vmap_update_speed.py")
    proc = subprocess.run(
        [sys.executable, script, "--robots", "2", "--repeats", "1"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT / "benchmarks",
    )
    assert proc.returncode == 0, proc.stderr
    row = next(line for line in proc.stdout.splitlines() if line.startswith("| 2 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[1]) > 0 and float(cells[2]) > 0 and cells[-1].endswith("x")


def _time_record(wall: str, user: float, system: float, status: int | None = None) -> str:
    head = f"Command exited with non-zero status {status}\n" if status is not None else ""
    return (
        f'{head}\tCommand being timed: "python -m torchrl_cdd.train preset=fast seed=2"\n'
        f"\tUser time (seconds): {user}\n\tSystem time (seconds): {system}\n"
        f"\tElapsed (wall clock) time (h:mm:ss or m:ss): {wall}\n\tMaximum resident set size (kbytes): 1\n"
    )


def test_development_report_sums_the_launches_of_a_resumed_run(tmp_path: Path) -> None:
    import development_report

    one = tmp_path / "one.txt"
    one.write_text(_time_record("2:10:05", 7000.5, 20.0, status=143))
    assert development_report.parse_time_file(one) == pytest.approx((7805.0, 7020.5))
    both = tmp_path / "both.txt"
    both.write_text(_time_record("2:10:05", 7000.5, 20.0, status=143) + _time_record("40:00.50", 2000.0, 5.5))
    assert development_report.parse_time_file(both) == pytest.approx((7805.0 + 2400.5, 7020.5 + 2005.5))
    torn = tmp_path / "torn.txt"
    torn.write_text(_time_record("2:10:05", 7000.5, 20.0) + "\tUser time (seconds): 3.0\n")
    assert development_report.parse_time_file(torn) == (None, None)
    assert development_report.parse_time_file(tmp_path / "missing.txt") == (None, None)


def test_development_report_reads_a_run_up_to_the_measurements_last_epoch(tmp_path: Path) -> None:
    import development_report

    header = "epoch,phase,verb,colour,shape,split,is_exception,success,reward,steps\n"
    rows = [f"{e},train,0,0,0,train,0,{e % 2},0.0,30\n" for e in range(1, 6)]
    rows.insert(2, "2,sweep_deterministic,0,0,1,test,0,1,10.0,3\n")
    (tmp_path / "episodes.csv").write_text(header + "".join(rows) + "6,train,0,0,0,train,0,1,9.0,4\n")
    run = development_report.read_run(tmp_path, "fast", 1, block=2, last_epoch=5)
    assert run.epochs == 5
    assert [(b["start"], b["end"], b["learned"]) for b in run.blocks] == [
        (1, 2, (1, 2)),
        (3, 4, (1, 2)),
        (5, 5, (1, 1)),
    ]
    assert run.sweeps == {2: {"unlearned_deterministic": (1, 1)}}


def _paired_run_folder(folder: Path, *, wins_every: int, unlearned_wins: int, commit: str) -> None:
    """A 4-epoch run: a training win every ``wins_every``-th epoch, an unlearned sweep of 4 goals at epochs 2 and
    4 with ``unlearned_wins`` wins at epoch 4 (one at epoch 2), launched once from ``commit``."""
    folder.mkdir(parents=True)
    header = "epoch,phase,verb,colour,shape,split,is_exception,success,reward,steps\n"
    rows = [f"{e},train,0,0,0,train,0,{int(e % wins_every == 0)},0.0,30\n" for e in range(1, 5)]
    for epoch, wins in ((2, 1), (4, unlearned_wins)):
        rows += [f"{epoch},sweep_deterministic,0,0,{g},test,0,{int(g < wins)},0.0,30\n" for g in range(4)]
    (folder / "episodes.csv").write_text(header + "".join(rows))
    (folder / "launches.csv").write_text(f"time,host,pid,start_epoch,epochs,commit\nt,h,1,0,4,{commit}\n")


def test_development_report_pairs_curiosity_and_its_twin_by_seed_and_commit(tmp_path: Path) -> None:
    """H1's section: pairs by seed with each side's commit, the per-pair differences, and a paired test over all
    pairs and over the pairs of one commit; a run that did not reach the last epoch is no pair."""
    import development_report

    for seed, (curious, none) in {1: ((2, 3), (4, 1)), 2: ((2, 4), (2, 2)), 3: ((1, 2), (2, 2))}.items():
        commit = "a" * 40 if seed < 3 else "b" * 40
        _paired_run_folder(
            tmp_path / "fast" / f"seed{seed}", wins_every=curious[0], unlearned_wins=curious[1], commit=commit
        )
        _paired_run_folder(
            tmp_path / "fast_no_curiosity" / f"seed{seed}", wins_every=none[0], unlearned_wins=none[1], commit=commit
        )
    runs = [
        development_report.read_run(f, f.parent.name, int(f.name[4:]), block=2, last_epoch=4)
        for f in sorted(tmp_path.glob("*/seed*"))
    ]
    measures = development_report.pair_measures(runs[0], 4)
    assert measures == {
        "learned, epochs 3-4": 0.5,
        "learned, mean over blocks": 0.5,
        "unlearned sweep at 4": 0.75,
        "unlearned curve, mean over its sweeps": 0.5,
    }
    assert development_report.pair_measures(runs[0], 5) is None  # it did not reach epoch 5
    text = "\n".join(development_report.paired_section(runs, 4))
    assert "| 1 | aaaaaaa / aaaaaaa | 0.500 − 0.500 = +0.000 | 0.500 − 0.250 = +0.250 |" in text
    assert "Over all pairs (3):" in text and "Over pairs whose both runs ran aaaaaaa (2):" in text
    assert "Over pairs whose both runs ran bbbbbbb (1):" in text and "one pair: no test" in text
    # seeds 1-3 on the unlearned sweep at 4: +0.5, +0.5, 0.0
    assert "unlearned sweep at 4: mean difference +0.333 over 3 pairs" in text
    launches = development_report.launches_section(runs)
    assert "| fast seed 1 | 0 | (fresh start) | aaaaaaa |" in launches
    assert "| fast_no_curiosity seed 3 | 0 | (fresh start) | bbbbbbb |" in launches


def test_pack_strips_the_machines_folders_from_the_time_record() -> None:
    import development_report

    line = 'Command being timed: "/opt/x/.venv/bin/python -m torchrl_cdd.train seed=1 hydra.run.dir=/srv/runs/p/q"'
    assert development_report.strip_local_paths(line) == (
        'Command being timed: "python -m torchrl_cdd.train seed=1 hydra.run.dir=q"'
    )
    assert development_report.strip_local_paths("1/2 of it, and a ratio 3/4") == "1/2 of it, and a ratio 3/4"


@pytest.mark.slow  # about a minute of training and timing on a busy 2-core machine
def test_probe_report_tables_a_real_run(tmp_path: Path) -> None:
    """A short real run packed as a probe: its blocks, its unlearned curve, the diagnostics and the cost."""
    import probe_report

    from torchrl_cdd.trainers import CDDTrainingRun

    run_dir = tmp_path / "run"
    settings = dict(vocabulary=1, batch_size=2, replay_capacity=8, test_every=0, sweep_every=0, unlearned_every=2)
    settings.update(sweep_max_goals=3, scalar_every=1, strip_every=0, progress_bar=False, logger=None, keep_every=0)
    CDDTrainingRun(run_dir, epochs=4, seed=0, checkpoint_every=0, **settings).train()
    (run_dir / "time.txt").write_text(_time_record("0:40.00", 36.0, 4.0))
    root = tmp_path / "probes"
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "probe_report.py"), str(root), "--block", "2"]
        + ["--pack", str(run_dir), "--name", "tiny", "--keys", "replay.hindsight=1.0"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    text = (root / "probes.md").read_text()
    assert "Keys: `replay.hindsight=1.0`; 4 epochs; 0.01 CPU h for 4 epochs." in text
    rows = [line for line in text.splitlines() if line.startswith("| 1-2 |") or line.startswith("| 3-4 |")]
    assert len(rows) == 4  # the blocks' table, then the per-verb one
    assert all("n=3)" in row for row in rows[:2])  # the curve: three unlearned goals at 2 and 4
    assert (root / "tiny" / "launches.csv").exists()
    verbs = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "probe_report.py"), "--verbs-of", str(run_dir), "--block", "2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert verbs.returncode == 0, verbs.stderr
    printed = verbs.stdout.splitlines()
    assert printed[1].startswith("| epochs | watch |") and [r[:7] for r in printed[3:5]] == ["| 1-2 |", "| 3-4 |"]
    missing = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "probe_report.py"), "--verbs-of", str(tmp_path / "nothing")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert missing.returncode == 2 and "no episodes.csv" in missing.stderr and "Traceback" not in missing.stderr
    blocks = [{"start": 1, "end": 1000, "learned": (1, 4), "curve": (2, 3)}]
    blocks.append({"start": 1001, "end": 2000, "learned": (2, 4), "curve": None})
    rows = [
        {"phase": "train", "is_exception": "0", "epoch": str(e), "verb": str(v), "colour": "0", "shape": "0"}
        | {"success": str(int(e > 2 and v == 1))}
        for e, v in ((1, 1), (2, 0), (3, 1), (4, 0), (4, 1))
    ]
    table = probe_report.verb_table(rows, [{"start": 1, "end": 2}, {"start": 3, "end": 4}])
    assert table[2] == "| 1-2 | 0.00 | 0.00 | – | – | – | – |"  # watch 0/1, be near 0/1, the others unseen
    assert table[3] == "| 3-4 | 0.00 | 1.00 | – | – | – | – |"  # be near won both its episodes of 3-4
    assert probe_report.core_hours_to(blocks, 0.5, "learned", 1.8) == "1,001-2,000, 1.00 core-h"
    assert probe_report.core_hours_to(blocks, 0.5, "unlearned", 1.8) == "1-1,000, 0.50 core-h"
    assert probe_report.core_hours_to(blocks, 0.7, "unlearned", None) == "not reached"


def test_host_reads_counts_one_update_by_site() -> None:
    import host_reads

    reads = host_reads.count_update_reads("reference")
    by_file: dict[str, int] = {}
    for (_, site), n in reads.sites.items():
        by_file[site.rsplit(":", 1)[0]] = by_file.get(site.rsplit(":", 1)[0], 0) + n
    # the stepper's one check of the batch is seen (the β of each modality is read once, when built, not here)
    assert by_file["torchrl_cdd/trainers/stepper.py"] == 1
    # and inside the update the modules leave their input checks to it: no read in the encoders or the curiosity
    assert "torchrl_cdd/modules/encoders.py" not in by_file and "torchrl_cdd/losses/curiosity.py" not in by_file


def test_torch_calls_counts_the_same_on_every_run_and_sees_the_acting_arithmetic() -> None:
    import torch_calls

    first, python_calls = torch_calls.count_acting(0)
    again, _ = torch_calls.count_acting(0)
    assert first == again  # a count, not a timing: no noise from the machine
    # per step: one noise draw per latent (five modalities) and seven GRU cells (the core, three tokens per voice)
    assert first["_VariableFunctionsClass.randn"] == 30 * 5
    assert first["_VariableFunctionsClass.gru_cell"] == 30 * 7
    assert python_calls > 0
