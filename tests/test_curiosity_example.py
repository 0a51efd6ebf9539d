"""The reuse example runs end to end: KL curiosity + TorchRL's stock SACLoss on MountainCarContinuous-v0."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import torch

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "curiosity_in_your_agent.py"


def _load_example():
    spec = importlib.util.spec_from_file_location("curiosity_in_your_agent", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_runs_and_reports_exploration(capsys) -> None:
    example = _load_example()
    results = example.main(
        [
            "--steps",
            "300",
            "--init-random-frames",
            "100",
            "--frames-per-batch",
            "50",
            "--batch-size",
            "32",
            "--seeds",
            "0",
        ]
    )
    printed = capsys.readouterr().out
    assert "with curiosity" in printed and "without curiosity" in printed and "visited" in printed
    for name in ("with curiosity", "without curiosity"):
        (figures,) = results[name]
        assert 0.0 < figures["visited_fraction"] <= 1.0
        assert -1.2 <= figures["max_position"] <= 0.6
    # The baseline runs the same pipeline with eta = 0: its intrinsic reward is exactly zero; the curious one's is not.
    assert results["without curiosity"][0]["mean_intrinsic_reward"] == 0.0
    assert results["with curiosity"][0]["mean_intrinsic_reward"] > 0.0


def test_exploration_metric_by_hand() -> None:
    example = _load_example()
    obs = torch.tensor([[-1.2, -0.07], [0.6, 0.07], [0.59, 0.069], [-0.3, 0.0]])
    figures = example.exploration(obs, grid=2)
    # cells: (0, 0), (1, 1), (1, 1), (1, 1) -> 2 of 4 visited
    assert figures["visited_fraction"] == 0.5
    assert abs(figures["max_position"] - 0.6) < 1e-6
