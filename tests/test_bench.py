"""``python -m torchrl_cdd.bench`` names the machine and prints each preset's epoch time and projection (its
figures themselves are the machine's, so only their presence and form are tested)."""

from __future__ import annotations

import os
import re

import pytest
import torch

from torchrl_cdd import bench


def test_bench_prints_the_machine_each_preset_and_a_thread_choice(capsys) -> None:
    threads = torch.get_num_threads()
    bench.main(["--presets", "smoke", "--epochs", "1", "--warmup", "1"])
    out = capsys.readouterr().out
    assert f"{os.cpu_count()} cores" in out and re.search(
        r"1024² matmul: [\d.]+ GFLOP/s per CPU second at 1 thread; in wall time now [\d.]+ GFLOP/s at 1", out
    )
    assert re.search(
        r"smoke: [\d.]+ s \(CPU [\d.]+ s\) at threads=1.* per epoch .*its 20 epochs: [\d.]+ h at threads=\d+", out
    )
    assert "faster here, at this load: threads=" in out
    assert torch.get_num_threads() == threads  # the caller's thread count is restored


def test_bench_refuses_an_unknown_preset(capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        bench.main(["--presets", "nope", "--epochs", "1"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "unknown preset(s) nope" in err and "fast" in err and "paper" in err


def test_matmul_rate_is_a_positive_rate() -> None:
    assert bench.matmul_gflops(size=64, repeats=2) > 0


def test_every_timed_update_works_on_a_full_batch(tmp_path) -> None:
    """The bench fills the replay with a batch's worth of episodes before it times anything, so no timed update is
    undersized (timed from the start, a run's first 32 updates see fewer episodes)."""
    run, _ = bench._build_run("smoke", tmp_path)
    try:
        batch = run.config.replay.batch_size
        sizes: list[int] = []
        update = run.stepper.update

        def recording(sample):
            sizes.append(sample.shape[0])
            return update(sample)

        run.stepper.update = recording
        bench.time_epochs(run, 2, {"once": lambda: None}, warmup=0)
        assert sizes == [batch, batch] and len(run.replay) == batch + 2
    finally:
        run.close()
