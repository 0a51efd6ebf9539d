"""The package's tensor helpers, one home for each: Gaussian KLs, padding masks, and valid-frame gather/scatter.

Every loss, module and trainer that needs one of these imports it from here (the ground floor: this module depends
on torch alone), so that the formula that defines the curiosity and the free energy's complexity term exists once.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch

__all__ = [
    "can_read_values",
    "FREE_READ_DEVICES",
    "shortcut_reads_allowed",
    "value_checks_on",
    "without_value_checks",
    "gaussian_kl",
    "standard_normal_kl",
    "broadcast_mask",
    "masked_mean",
    "gather_valid",
    "scatter_valid",
]


def can_read_values(probe: torch.Tensor) -> bool:
    """Whether code may read the values of ``probe`` (the tensor it is about to read) on the host here
    (``bool(x.any())``, ``nonzero``, ``tolist``).

    Not while ``torch.compile`` traces (``torch.compiler.is_compiling``), nor inside a ``torch.func`` transform such
    as ``torch.vmap`` (a population of stacked networks), where reading a transformed tensor raises: data-dependent
    control flow is not allowed there. There the modules skip their value checks (NaN, token range; shapes and
    dtypes are still checked) and take their branch-free path, which gives the same numbers. The test itself reads
    nothing from the device (no synchronisation on a GPU).
    """
    if torch.compiler.is_compiling():
        return False
    # torch has no public query for "this tensor is inside a torch.func transform"; functorch's own predicate
    # answers it without reading a value (a read of a wrapped tensor raises, and any other RuntimeError must not be
    # taken for that)
    return not torch._C._functorch.is_functorch_wrapped_tensor(probe)


#: The device types on which reading a value back to the host costs nothing (no queue of kernels to wait for).
FREE_READ_DEVICES: tuple[str, ...] = ("cpu",)


def shortcut_reads_allowed(probe: torch.Tensor) -> bool:
    """Whether code may read ``probe`` only to pick a faster path to the same numbers (all frames valid, no row
    restarting at a frame): where values can be read (:func:`can_read_values`) and the read is free, on a device in
    :data:`FREE_READ_DEVICES`. On a GPU such a read would wait for every queued kernel, so the code takes the
    path that needs no read; both paths give the same numbers (``tests/test_host_reads.py``)."""
    return probe.device.type in FREE_READ_DEVICES and can_read_values(probe)


_value_checks = [True]


def value_checks_on() -> bool:
    """Whether the modules check the values of their inputs (NaN, token ids in range, one episode per row): yes,
    except inside :func:`without_value_checks`. Shape and dtype checks do not depend on it."""
    return _value_checks[-1]


@contextmanager
def without_value_checks() -> Iterator[None]:
    """Inside, the modules and losses skip their checks of input values, each a read back to the host (a wait on a
    GPU): for a caller that checks once itself, as an update does (the optimisation stepper's finite check of every
    loss term and parameter). The numbers computed are the same."""
    _value_checks.append(False)
    try:
        yield
    finally:
        _value_checks.pop()


def gaussian_kl(q_loc: torch.Tensor, q_scale: torch.Tensor, p_loc: torch.Tensor, p_scale: torch.Tensor) -> torch.Tensor:
    """KL(N(q_loc, q_scale) ‖ N(p_loc, p_scale)) between diagonal Gaussians, **averaged** over the last (latent)
    dimension, kept as size 1 → ``[..., 1]``.

    Per dimension 0.5·[(μp − μq)²/σp² + σq²/σp² − log(σq²/σp²) − 1]: the complexity term of the free energy (paper
    Eq. 1) and, η-weighted, the curiosity (paper Eq. 3). The mean over the latent dimensions, not the sum, is what
    the authors' code weights by β and η (:doc:`/differences`). σ is kept away from 0 by the heads, so no NaN
    arises.
    """
    var_ratio = (q_scale / p_scale).pow(2)
    mahalanobis = ((q_loc - p_loc) / p_scale).pow(2)
    kl = 0.5 * (var_ratio + mahalanobis - var_ratio.log() - 1.0)
    return kl.mean(-1, keepdim=True)


def standard_normal_kl(q_loc: torch.Tensor, q_scale: torch.Tensor) -> torch.Tensor:
    """KL(N(q_loc, q_scale) ‖ N(0, I)) per dimension, averaged over the last one → ``[..., 1]`` (the command's
    latent, whose prior is the standard normal; paper Eq. 1)."""
    var = q_scale.pow(2)
    kl = 0.5 * (var + q_loc.pow(2) - var.log() - 1.0)
    return kl.mean(-1, keepdim=True)


def broadcast_mask(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """A boolean padding mask (``[B, T]`` or ``[B, T, 1]``) expanded to the shape of ``like`` (``[B, T, ...]``)."""
    mask = mask.bool()
    while mask.ndim > like.ndim and mask.shape[-1] == 1:
        mask = mask.squeeze(-1)
    return mask.reshape(mask.shape + (1,) * (like.ndim - mask.ndim)).expand_as(like)


def masked_mean(value: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """The mean of ``value`` over the valid entries of ``mask`` (all of them without a mask; 0 when none is
    valid). On a device where a read waits for the kernels (:func:`shortcut_reads_allowed`), a sum over the
    masked entries, which reads nothing back, and whose last bits can differ from the mean of the selection."""
    if mask is None:
        return value.mean()
    valid = broadcast_mask(mask, value)
    if not shortcut_reads_allowed(valid):  # no read: the same mean up to the summation's order
        return torch.where(valid, value, torch.zeros_like(value)).sum() / valid.sum().clamp_min(1)
    # the boolean index is a read (free here); an empty selection's NaN mean becomes 0 without another one
    return torch.where(valid.any(), value[valid].mean(), value.new_zeros(()))


def gather_valid(x: torch.Tensor, index: torch.Tensor | None) -> torch.Tensor:
    """The frames ``index`` of ``[B, T, ...]`` episodes flattened to ``[B·T, ...]`` (all of them for ``None``)."""
    flat = x.reshape(-1, *x.shape[2:])
    return flat if index is None else flat.index_select(0, index)


def scatter_valid(values: torch.Tensor, index: torch.Tensor | None, shape: tuple[int, int]) -> torch.Tensor:
    """The inverse of :func:`gather_valid`: ``values`` ``[N, ...]`` placed at ``index`` of a zero
    ``[B, T, ...]`` tensor (``shape`` = ``(B, T)``)."""
    if index is None:
        return values.reshape(*shape, *values.shape[1:])
    full = values.new_zeros(shape[0] * shape[1], *values.shape[1:]).index_copy(0, index, values)
    return full.view(*shape, *values.shape[1:])
