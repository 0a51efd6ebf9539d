"""The run's parts, by name: what a checkpoint holds, declared in one place.

:class:`RunParts` maps each name to an object with ``state_dict()`` / ``load_state_dict()``, as DreamerV3's
checkpoint is assigned its parts. The checkpointer saves ``{name: part.state_dict()}``
(:meth:`RunParts.state_dict`) and a resume loads each entry back in the registry's order
(:meth:`RunParts.load_state_dict`), the global random states last, so that nothing restored after them draws from
them. :func:`run_parts` builds a training run's registry; the small classes below give a ``state_dict`` to what
has none of its own (the global random states, the Trainer's frame count, the epoch count, the launch record,
the thread count).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any, Protocol

import torch
from torch import nn
from torchrl.trainers import Trainer

from torchrl_cdd.trainers.checkpoint import (
    CheckpointError,
    capture_rng_state,
    restore_rng_state,
    warn_if_other_threads,
)
from torchrl_cdd.trainers.clocks import EpochCounter
from torchrl_cdd.trainers.results import ResultsWriter

__all__ = [
    "Stateful",
    "RunParts",
    "ModelWeights",
    "GlobalRandomStates",
    "TrainerFrames",
    "EpochCount",
    "ResultsFiles",
    "LaunchHistory",
    "ThreadCount",
]


class Stateful(Protocol):
    """What a part is: an object whose state a checkpoint holds (a part whose class sets ``optional = True`` may be
    missing from a checkpoint, which then leaves it as built)."""

    def state_dict(self) -> Any: ...

    def load_state_dict(self, state: Any) -> None: ...


class RunParts(Mapping[str, Stateful]):
    """The registry: name -> part, in the order a resume restores them (see the module docstring)."""

    def __init__(self, parts: Mapping[str, Stateful]) -> None:
        self._parts = dict(parts)

    def __getitem__(self, name: str) -> Stateful:
        return self._parts[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._parts)

    def __len__(self) -> int:
        return len(self._parts)

    def state_dict(self) -> dict[str, Any]:
        """``{name: part.state_dict()}``: a checkpoint's ``state``."""
        return {name: part.state_dict() for name, part in self._parts.items()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Load each part's entry, in order; a missing entry or one that does not fit raises
        :class:`~torchrl_cdd.trainers.checkpoint.CheckpointError` naming the part."""
        for name, part in self._parts.items():
            if name not in state:
                if getattr(part, "optional", False):
                    continue
                raise CheckpointError(f"checkpoint does not match this run: it holds no {name!r} entry")
            try:
                part.load_state_dict(state[name])
            except (KeyError, RuntimeError, ValueError, TypeError) as err:
                raise CheckpointError(f"checkpoint does not match this run's {name}: {err}") from err


class ModelWeights:
    """A module whose weights a checkpoint holds; loaded, it is left in eval mode (the update switches it to train
    mode and back)."""

    def __init__(self, module: nn.Module) -> None:
        self.module = module

    def state_dict(self) -> dict[str, torch.Tensor]:
        return self.module.state_dict()

    def load_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        self.module.load_state_dict(state)
        self.module.eval()


class GlobalRandomStates:
    """Python's, NumPy's and torch's global random states (CPU and CUDA)."""

    def state_dict(self) -> dict[str, Any]:
        return capture_rng_state()

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        restore_rng_state(state)


class TrainerFrames:
    """TorchRL's Trainer's frame count (its stop criterion; the stepper counts the updates)."""

    def __init__(self, trainer: Trainer) -> None:
        self.trainer = trainer

    def state_dict(self) -> dict[str, int]:
        return {"collected_frames": self.trainer.collected_frames}

    def load_state_dict(self, state: Mapping[str, int]) -> None:
        self.trainer.collected_frames = state["collected_frames"]


class ResultsFiles:
    """The byte sizes of ``episodes.csv`` and ``scalars.csv`` at the checkpoint; loaded, the files are cut back to
    them, so every row a launch wrote after its checkpoint goes (an evaluation the checkpoint records as pending
    included, whose rows carry the checkpoint's own epoch). Optional: an older checkpoint has none, and the epoch
    count then cuts the files by epoch."""

    optional = True

    def __init__(self, results: ResultsWriter) -> None:
        self.results = results

    def state_dict(self) -> dict[str, list[int]]:
        return {"sizes": list(self.results.sizes())}

    def load_state_dict(self, state: Mapping[str, list[int]]) -> None:
        sizes = tuple(int(n) for n in state["sizes"])
        if any(now < saved for now, saved in zip(self.results.sizes(), sizes, strict=True)):
            raise ValueError(
                f"the results files are shorter than the checkpoint recorded ({sizes} bytes): they were cut or "
                "replaced after it was written"
            )
        self.results.truncate_to(sizes)


class EpochCount:
    """The completed epochs; loaded, the results files are cut back to them (rows of later epochs came from a
    launch that stopped after the checkpoint)."""

    def __init__(self, counter: EpochCounter, results: ResultsWriter) -> None:
        self.counter = counter
        self.results = results

    def state_dict(self) -> int:
        return self.counter.epoch

    def load_state_dict(self, epoch: int) -> None:
        self.counter.epoch = int(epoch)
        self.results.truncate(self.counter.epoch)


class LaunchHistory:
    """Each launch's start epoch, the checkpoint it resumed from and its code (:mod:`torchrl_cdd.provenance`).
    Optional in a checkpoint: one written before launches were recorded has none."""

    optional = True

    def __init__(self) -> None:
        self.launches: list[dict[str, Any]] = []

    def state_dict(self) -> list[dict[str, Any]]:
        return [dict(launch) for launch in self.launches]

    def load_state_dict(self, launches: list[dict[str, Any]]) -> None:
        self.launches = [dict(launch) for launch in launches]


class ThreadCount:
    """The torch thread count the run's numbers were computed with (about 1e-5 relative from epoch 2 on CPU);
    loading another one warns."""

    def state_dict(self) -> int:
        return torch.get_num_threads()

    def load_state_dict(self, threads: int | None) -> None:
        warn_if_other_threads(threads)
