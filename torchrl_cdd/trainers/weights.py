"""A trained agent in compact form: its weights and where they came from, without optimisers or replay.

``<run>/weights.pt`` is written when a run completes its epochs (:meth:`~torchrl_cdd.trainers.CDDTrainingRun.train`).
It is a checkpoint-format file (:func:`~torchrl_cdd.trainers.checkpoint.save_checkpoint`, atomic, loadable with
``torch.load(..., weights_only=True)``) tagged :data:`WEIGHTS_FORMAT`, holding:

* ``fingerprint``: the run's settings, as in its training checkpoints (what rebuilding the agent and its arena
  reads: :func:`~torchrl_cdd.trainers.trained_agent.load_agent`);
* ``state``: the architecture's model modules (the world model) and ``"sac"``, the SAC loss's ``state_dict``
  (the actor, the twin critics and their targets, and the entropy temperature);
* ``provenance``: the preset, seed, fidelity and epochs, every resolved fidelity flag, each launch's code
  (:mod:`torchrl_cdd.provenance`) and the run's config by dotted key (plain values).

A training checkpoint is about six times larger: it also holds the optimisers' moments and the replay of 256
episodes.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from torchrl_cdd.trainers.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from torchrl_cdd.trainers.config import TrainConfig
from torchrl_cdd.trainers.recipes import RECIPES

__all__ = ["WEIGHTS_FORMAT", "save_weights", "load_weights", "provenance_of"]

#: The format tag of a compact weights file.
WEIGHTS_FORMAT = "torchrl-cdd-weights"


def _plain(value: object) -> object:
    """A config value as plain data (a Vocabulary or an exception map by its name)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return getattr(value, "name", str(value))


def provenance_of(config: TrainConfig, *, epoch: int, launches: list[dict[str, Any]]) -> dict[str, Any]:
    """What a weights file says of its run (module docstring)."""
    return {
        "preset": config.preset_name,
        "experiment": config.experiment,
        "seed": config.seed,
        "fidelity": config.fidelity,
        "epochs": int(epoch),
        "fidelity_flags": config.flags().as_dict(),
        "launches": [dict(launch) for launch in launches],
        "config": {key: _plain(value) for key, value in config.flat().items()},
    }


def save_weights(
    path: str | os.PathLike,
    *,
    modules: Mapping[str, Any],
    config: TrainConfig,
    epoch: int,
    launches: list[dict[str, Any]],
) -> Path:
    """Write ``modules`` (name -> ``state_dict``) with the run's fingerprint and provenance, atomically."""
    hidden_size = RECIPES[config.agent.architecture].hidden_size(config)
    return save_checkpoint(
        path,
        epoch=epoch,
        state=dict(modules),
        fingerprint=config.fingerprint(hidden_size=hidden_size),
        format=WEIGHTS_FORMAT,
        extra={"provenance": provenance_of(config, epoch=epoch, launches=launches)},
    )


def load_weights(path: str | os.PathLike) -> dict[str, Any]:
    """Read and validate a weights file (``weights_only``; a missing, truncated or foreign file raises
    :class:`~torchrl_cdd.trainers.checkpoint.CheckpointError` naming the problem)."""
    payload = load_checkpoint(path, formats=(WEIGHTS_FORMAT,))
    if not isinstance(payload.get("provenance"), Mapping):
        raise CheckpointError(f"weights file {str(path)!r} lacks its 'provenance' entry")
    return payload
