"""Shared pytest set-up: quiet TorchRL's target-network warning and keep runs reproducible and light."""

from __future__ import annotations

import os

os.environ.setdefault("RL_WARNINGS", "0")
os.environ.setdefault("OMP_NUM_THREADS", "1")  # inherited by the subprocess tests

import pytest  # noqa: E402
import torch  # noqa: E402

# The test models are tiny: one intra-op thread avoids thread spin-waits that make small ops 10x slower on a busy
# 2-core machine (benchmarks set their own thread count).
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _seed_everything() -> None:
    """Every test starts from the same torch seed, so failures reproduce."""
    torch.manual_seed(0)
