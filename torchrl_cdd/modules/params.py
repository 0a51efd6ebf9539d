"""Parameter counts, per component (reference_code.rst §3.6; see ``docs/agent.rst`` for the reference's and the paper's).

* :func:`count_parameters` counts one module and each of its sub-modules down to a depth.
* :func:`agent_parameter_counts` counts the whole agent: the forward model (with its encoders, VRNN and decoders),
  the actor and each critic, and the trainable total. Target critics are copies and are not trainable.
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import nn

__all__ = ["count_parameters", "agent_parameter_counts"]


def _count(module: nn.Module, trainable_only: bool) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)


def count_parameters(module: nn.Module, *, depth: int = 1, trainable_only: bool = True) -> dict[str, int]:
    """Parameters of ``module`` (key ``"total"``) and of every sub-module down to ``depth`` (dotted names).

    Shared parameters are counted once in the total (``nn.Module.parameters`` de-duplicates them).

    Example:
        >>> count_parameters(CDDWorldModel(), depth=2)["encoders.vision"]
        131201
    """
    out = {"total": _count(module, trainable_only)}

    def visit(prefix: str, mod: nn.Module, level: int) -> None:
        if level > depth:
            return
        for name, child in mod.named_children():
            full = f"{prefix}{name}"
            out[full] = _count(child, trainable_only)
            visit(f"{full}.", child, level + 1)

    visit("", module, 1)
    return out


def agent_parameter_counts(
    world_model: nn.Module, actor: nn.Module, critics: Sequence[nn.Module], *, trainable_only: bool = True
) -> dict[str, int]:
    """Per-component parameter counts of the agent and its trainable ``"total"``.

    Args:
        world_model: the forward model (:class:`~torchrl_cdd.modules.world_model.CDDWorldModel`).
        actor: the actor.
        critics: the critics (two for the twin-Q SAC of the paper; pass the same module twice to count a
            ``SACLoss`` ensemble built from one template).

    Returns:
        A dict with the keys ``world_model``, ``world_model.<child>`` and ``world_model.<child>.<grandchild>``
        (e.g. ``world_model.encoders.vision``), ``actor``, ``critic_0``, ``critic_1``, ... and ``total``.
    """
    out: dict[str, int] = {}
    for name, n in count_parameters(world_model, depth=2, trainable_only=trainable_only).items():
        out["world_model" if name == "total" else f"world_model.{name}"] = n
    out["actor"] = _count(actor, trainable_only)
    for i, critic in enumerate(critics):
        out[f"critic_{i}"] = _count(critic, trainable_only)
    out["total"] = out["world_model"] + out["actor"] + sum(out[f"critic_{i}"] for i in range(len(critics)))
    return out
