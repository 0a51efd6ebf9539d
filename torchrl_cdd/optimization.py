"""Optimisation steps with several optimisers and a delayed actor, as a TorchRL ``OptimizationStepper`` base.

Both the paper's agent (:class:`~torchrl_cdd.trainers.CDDOptimizationStepper`) and its SAC-GRU baseline
(:class:`~torchrl_cdd.baselines.SACGRUOptimizationStepper`) build on :class:`DelayedActorStepper`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.trainers import OptimizationStepper, Trainer

__all__ = ["DelayedActorStepper", "NonFiniteError", "make_adam"]


class NonFiniteError(FloatingPointError):
    """A loss term or a trained parameter became NaN or infinite; the message names it and the update."""


def make_adam(params: Iterable[torch.Tensor], *, lr: float = 3e-4, weight_decay: float = 1e-5) -> torch.optim.Adam:
    """Adam with L2 weight decay (reference_code.rst §4.7: lr 3e-4, weight decay 1e-5 for every optimiser).

    It uses PyTorch's fused kernel (CPU and CUDA): the same update as the default per-tensor loop up to float
    rounding, about 3x faster on CPU for the world model's ~100 parameter tensors.

    Raises:
        ValueError: a non-positive ``lr``, a negative ``weight_decay``, or no parameters.
    """
    if isinstance(lr, bool) or not lr > 0:
        raise ValueError(f"lr must be positive, got {lr}")
    if isinstance(weight_decay, bool) or not weight_decay >= 0:
        raise ValueError(f"weight_decay must be non-negative, got {weight_decay}")
    params = list(params)
    if not params:
        raise ValueError("make_adam got no parameters")
    return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, fused=True)


class DelayedActorStepper(OptimizationStepper):
    """What the model's and the baseline's steppers share: named Adam optimisers, the update counter that drives
    the actor's delay (reference_code.rst §4.5: the actor steps every 2nd update; α steps on every update, §4.6), TorchRL's stepper entry point and
    the checkpoint state. Subclasses implement :meth:`update`.

    Args:
        optimizers: the optimisers by name; ``required`` names those a subclass needs.
        actor_delay: the actor steps on every ``actor_delay``-th update (α on every update).
        first_update_epoch: the epoch of the first update (1 when every epoch updates; 2 with the reference's
            timing, where epoch 1 has no update). The actor steps on the epochs divisible by ``actor_delay``, as the
            reference's ``epochs % d == 0`` (reference_code.rst §4.5), so with the reference's timing the first update
            steps the actor.
    """

    required: tuple[str, ...] = ("critic", "actor", "alpha")

    def __init__(
        self, optimizers: Mapping[str, torch.optim.Optimizer], *, actor_delay: int = 2, first_update_epoch: int = 1
    ) -> None:
        missing = set(self.required) - set(optimizers)
        if missing:
            raise ValueError(f"optimizers lack {sorted(missing)}")
        if isinstance(actor_delay, bool) or not isinstance(actor_delay, int) or actor_delay < 1:
            raise ValueError(f"actor_delay must be a positive int, got {actor_delay!r}")
        self.optimizers = dict(optimizers)
        if isinstance(first_update_epoch, bool) or not isinstance(first_update_epoch, int) or first_update_epoch < 1:
            raise ValueError(f"first_update_epoch must be a positive int, got {first_update_epoch!r}")
        self.actor_delay = actor_delay
        self.first_update_epoch = first_update_epoch
        self.updates = 0

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One full update on ``batch``; returns detached scalar metrics."""
        raise NotImplementedError(f"{type(self).__name__} must implement update()")

    def next_update_steps_actor(self) -> bool:
        """Count an update and tell whether the actor steps on it."""
        self.updates += 1
        epoch = self.updates + self.first_update_epoch - 1
        return epoch % self.actor_delay == 0

    @staticmethod
    def scalar_metrics(*outputs: TensorDictBase) -> TensorDict:
        """The detached one-element entries of loss outputs, for logging."""
        metrics = TensorDict({}, [])
        for td in outputs:
            for k, v in td.items():
                if isinstance(v, torch.Tensor) and v.numel() == 1:
                    metrics.set(k, v.detach().reshape(()))
        return metrics

    def step(self, trainer: Trainer, sub_batch: TensorDictBase) -> TensorDictBase:
        metrics = self.update(sub_batch)
        self.check_finite(metrics)
        return metrics

    def check_finite(self, metrics: TensorDictBase) -> None:
        """Stop with :class:`NonFiniteError` if a loss term or any trained parameter is NaN or infinite, so that a
        diverged model never reaches a checkpoint; the message names the term (or tensor) and the update.

        The check reads one value back per device (the largest magnitude over every tensor, which is NaN or
        infinite exactly when one of them holds such a value); only a failed check looks at each tensor, to name it.
        """
        terms = {name: v for name, v in metrics.items() if isinstance(v, torch.Tensor)}
        params = [p for o in self.optimizers.values() for g in o.param_groups for p in g["params"]]
        if _all_finite([*terms.values(), *params]):
            return
        for name, value in terms.items():
            if not bool(torch.isfinite(value).all()):
                raise NonFiniteError(
                    f"update {self.updates}: {name} is {value.item() if value.numel() == 1 else 'non-finite'}; the "
                    "run stops before a checkpoint (lower optim.lr, or check the inputs)"
                )
        for opt_name, optimizer in self.optimizers.items():
            for group in optimizer.param_groups:
                for p in group["params"]:
                    if not bool(torch.isfinite(p).all()):
                        raise NonFiniteError(
                            f"update {self.updates}: a parameter of the {opt_name!r} optimiser (shape "
                            f"{tuple(p.shape)}) holds NaN or infinity after its step; the run stops before a "
                            "checkpoint (lower optim.lr)"
                        )

    def state_dict(self) -> dict[str, Any]:
        return {"updates": self.updates, "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()}}

    def load_state_dict(self, state_dict: Mapping[str, Any]) -> None:
        self.updates = int(state_dict["updates"])
        for k, o in self.optimizers.items():
            o.load_state_dict(state_dict["optimizers"][k])


def _all_finite(tensors: list[torch.Tensor]) -> bool:
    """Whether every value of every tensor is finite, with one read-back per device: the largest magnitude is NaN
    or infinite exactly when some value is (``amax`` propagates NaN)."""
    by_device: dict[torch.device, list[torch.Tensor]] = {}
    for t in tensors:
        if t.numel() and (t.is_floating_point() or t.is_complex()):  # integers and booleans are always finite
            by_device.setdefault(t.device, []).append(t.detach().abs().amax().float())
    return all(bool(torch.isfinite(torch.stack(maxima)).all()) for maxima in by_device.values())
