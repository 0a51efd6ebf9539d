"""The shipped robot: the final weights of a measured development run, to watch with no training.

::

    python -m torchrl_cdd.play --pretrained --command "push left red cone"
    python -m torchrl_cdd.play --pretrained --split test --deterministic

``robot.pt`` is the run's compact ``weights.pt`` (:mod:`~torchrl_cdd.trainers.weights`: the world model, the actor,
the twin critics and their targets, and α, in fp32; loadable with ``torch.load(..., weights_only=True)``), copied
unchanged. Its ``provenance`` names the preset, seed, epochs and the commit of every launch.

``robot.json`` is its card (:func:`robot_card`): the run's preset, seed, epochs and commit, where its rows are
committed (``docs/_static/development/<preset>/seed<N>/``), the weights' SHA-256, and the success rates measured in
the run itself (its ``episodes.csv``): learned goals over the training episodes of the last 1,000 epochs, and the
deterministic and stochastic sweeps of the learned and unlearned goals at the last epoch, each as wins out of goals.
``benchmarks/ship_robot.py`` writes both from a run folder; ``docs/pretrained.rst`` says which run and why.
"""

from __future__ import annotations

import hashlib
import json
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from torchrl_cdd.trainers.trained_agent import LoadedAgent, load_agent

__all__ = ["ROBOT_WEIGHTS", "ROBOT_CARD", "robot_weights", "robot_card", "load_robot", "file_sha256"]

#: The shipped robot's weights and card, package data of :mod:`torchrl_cdd.pretrained`.
ROBOT_WEIGHTS = "robot.pt"
ROBOT_CARD = "robot.json"


def _data(name: str) -> Path:
    path = Path(str(resources.files(__name__) / name))
    if not path.is_file():
        raise FileNotFoundError(
            f"the shipped robot's {name} is missing from {str(path.parent)!r}: reinstall the package"
        )
    return path


def robot_weights() -> Path:
    """The path of the shipped robot's weights file."""
    return _data(ROBOT_WEIGHTS)


def robot_card() -> dict[str, Any]:
    """The shipped robot's card (module docstring)."""
    return json.loads(_data(ROBOT_CARD).read_text())


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file, in hex."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def load_robot(device: torch.device | str = "cpu") -> LoadedAgent:
    """The shipped robot as a :class:`~torchrl_cdd.trainers.trained_agent.LoadedAgent`, ready to act."""
    return load_agent(robot_weights(), device=device)
