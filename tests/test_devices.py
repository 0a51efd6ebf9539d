"""The ``device`` setting is checked once, up front, with a message that names it (torchrl_cdd.devices)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from torchrl_cdd.devices import device_argument, parse_device
from torchrl_cdd.play import main as play_main
from torchrl_cdd.trainers import CDDTrainingRun, TrainConfig


def _no_cuda(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


def test_cpu_and_torch_devices_pass() -> None:
    assert parse_device("cpu") == torch.device("cpu")
    assert parse_device(torch.device("cpu")) == torch.device("cpu")
    assert device_argument("cpu") == "cpu"


@pytest.mark.parametrize("name", ["gpu", "CPU", "cuda:x", "cuda:", "cuda:-1", "", "mps"])
def test_a_misspelt_device_is_refused_by_name(name: str) -> None:
    with pytest.raises(ValueError, match=rf"device must be 'cpu', 'cuda' or 'cuda:N', got {name!r}"):
        parse_device(name)


def test_cuda_without_a_cuda_device_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    _no_cuda(monkeypatch)
    with pytest.raises(ValueError, match="torch sees no CUDA device"):
        parse_device("cuda:0")


def test_a_cuda_index_beyond_the_devices_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert parse_device("cuda:1") == torch.device("cuda:1")
    with pytest.raises(ValueError, match=r"has 2 CUDA device\(s\) \(cuda:0-1\)"):
        parse_device("cuda:2")


def test_a_run_on_missing_cuda_fails_before_its_folder_exists(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    _no_cuda(monkeypatch)
    run_dir = tmp_path / "run"
    with pytest.raises(ValueError, match="device is 'cuda'.*no CUDA device"):
        CDDTrainingRun(run_dir, TrainConfig(device="cuda", epochs=1))
    assert not run_dir.exists()


def test_the_command_lines_print_the_reason(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_info:
        play_main(["--checkpoint", "unused.pt", "--command", "watch red pole", "--device", "gpu"])
    assert exit_info.value.code == 2
    assert "--device must be 'cpu', 'cuda' or 'cuda:N', got 'gpu'" in capsys.readouterr().err
    _no_cuda(monkeypatch)
    with pytest.raises(SystemExit):
        play_main(["--checkpoint", "unused.pt", "--command", "watch red pole", "--device", "cuda"])
    assert "no CUDA device" in capsys.readouterr().err
