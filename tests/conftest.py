"""Shared pytest set-up: quiet TorchRL's target-network warning and keep runs reproducible and light."""

from __future__ import annotations

import os

os.environ.setdefault("RL_WARNINGS", "0")

import pytest  # noqa: E402
import torch  # noqa: E402


@pytest.fixture(autouse=True)
def _seed_everything() -> None:
    """Every test starts from the same torch seed, so failures reproduce."""
    torch.manual_seed(0)
