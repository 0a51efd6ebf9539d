"""Shared helpers of the agent's modules: the reference's weight initialisation and input validation.

Initialisation (reference_code.rst §3): Xavier-normal weights and zero biases on every Linear, Conv and Embedding layer
(Embedding: weight only). GRU, BatchNorm and PReLU keep PyTorch's defaults; PReLU has one shared slope (0.25).

Validation: every module that takes tensors from the outside world checks shape and dtype at its boundary and
raises a :class:`ValueError` / :class:`TypeError` that names the input, so that a wrong tensor fails with a one-line
message instead of a stack trace from deep inside a BatchNorm or an Embedding.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from torchrl_cdd import keys
from torchrl_cdd.tensor_ops import can_read_values, value_checks_on

__all__ = [
    "xavier_init_",
    "xavier_normal_blocks_",
    "check_features",
    "check_finite",
    "flatten_batch",
    "gru_cell",
    "run_gru",
    "SparseDropout",
    "DirectTensorDictModule",
]


def xavier_init_(module: nn.Module) -> nn.Module:
    """Xavier-normal weights and zero biases on every Linear/Conv/Embedding inside ``module`` (reference_code.rst §3)."""
    for layer in module.modules():
        if isinstance(layer, (nn.Linear, nn.Conv1d, nn.Conv2d)):
            nn.init.xavier_normal_(layer.weight)
            if layer.bias is not None:
                nn.init.zeros_(layer.bias)
        elif isinstance(layer, nn.Embedding):
            nn.init.xavier_normal_(layer.weight)
    return module


@torch.no_grad()
def xavier_normal_blocks_(weight: torch.Tensor, row_blocks: Sequence[int], fan_in: int | Sequence[int]) -> None:
    """Xavier-normal init of a fused weight, block by block, as if each row block were its own Linear layer.

    Several of the reference's layers (a μ head and a σ head per modality; the GRU gates) are fused here into one
    matrix for speed. Each block of ``row_blocks[i]`` rows gets the standard deviation of the separate layer it
    replaces, ``sqrt(2 / (fan_in_i + fan_out_i))``, so the fused layer starts from the reference's distribution.

    Args:
        weight: the ``[sum(row_blocks), in_features]`` weight to fill.
        row_blocks: the fan-out of each original layer, in row order.
        fan_in: the fan-in of each original layer (one int for all, or one per block). It can exceed
            ``weight.shape[1]`` when the original layer's input is split across several fused matrices.
    """
    if sum(row_blocks) != weight.shape[0]:
        raise ValueError(f"row blocks {list(row_blocks)} do not add up to the weight's {weight.shape[0]} rows")
    fan_ins = [fan_in] * len(row_blocks) if isinstance(fan_in, int) else list(fan_in)
    start = 0
    for rows, fin in zip(row_blocks, fan_ins, strict=True):
        weight[start : start + rows].normal_(0.0, math.sqrt(2.0 / (fin + rows)))
        start += rows


def _describe(x: torch.Tensor) -> str:
    return f"shape {tuple(x.shape)} and dtype {x.dtype}"


def check_features(
    name: str,
    x: object,
    feature_shape: Sequence[int],
    *,
    kind: str = "float",
    batch_shape: Sequence[int] | None = None,
) -> torch.Tensor:
    """Check that ``x`` is a tensor ``[*batch, *feature_shape]`` of the right dtype kind; return it.

    Args:
        name: the input's name, used in the error message (e.g. a tensordict key).
        x: the value to check.
        feature_shape: the trailing shape the input must end with.
        kind: ``"float"`` (any floating dtype) or ``"int"`` (int64 / int32 token ids).
        batch_shape: if given, the exact leading shape required.

    Raises:
        TypeError: ``x`` is not a tensor or has the wrong dtype.
        ValueError: ``x`` has the wrong shape.
    """
    feature_shape = tuple(feature_shape)
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    if kind == "float":
        if not x.is_floating_point():
            raise TypeError(
                f"{name}: expected a floating-point tensor [..., {_dims(feature_shape)}], got {_describe(x)}"
            )
    elif kind == "int":
        if x.dtype not in (torch.int64, torch.int32):
            raise TypeError(f"{name}: expected int64 token ids [..., {_dims(feature_shape)}], got {_describe(x)}")
    else:  # pragma: no cover - programming error
        raise ValueError(f"unknown dtype kind {kind!r}")
    nfeat = len(feature_shape)
    if x.dim() < nfeat or tuple(x.shape[x.dim() - nfeat :]) != feature_shape:
        raise ValueError(f"{name}: expected a tensor of shape [..., {_dims(feature_shape)}], got {_describe(x)}")
    if batch_shape is not None and tuple(x.shape[: x.dim() - nfeat]) != tuple(batch_shape):
        raise ValueError(
            f"{name}: expected shape [{_dims(tuple(batch_shape) + feature_shape)}] (batch {list(batch_shape)}), "
            f"got {_describe(x)}"
        )
    return x


def _dims(shape: Sequence[int]) -> str:
    return ", ".join(str(s) for s in shape)


def check_finite(name: str, x: torch.Tensor) -> None:
    """Raise a :class:`ValueError` if ``x`` holds NaN or infinity (skipped where values cannot be read:
    :func:`~torchrl_cdd.tensor_ops.can_read_values`)."""
    if not value_checks_on() or not can_read_values(x):
        return
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name}: the input holds NaN or infinite values")


def flatten_batch(x: torch.Tensor, feature_dims: int) -> tuple[torch.Tensor, torch.Size]:
    """Merge every leading (batch) dimension of ``x`` into one; return it and the batch shape to restore."""
    batch = x.shape[: x.dim() - feature_dims]
    return x.reshape(-1, *x.shape[x.dim() - feature_dims :]), batch


def gru_cell(cell: nn.GRUCell, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """``cell(x, h)`` written out from its gates (r, z, n as in :class:`torch.nn.GRUCell`).

    On CPU these are the operations of ATen's own GRU cell, in its order: the same numbers bit for bit, forward and
    backward. ``torch.vmap`` has no batching rule for ``aten::gru_cell`` (it falls back to a Python loop over the
    stacked networks), while the gate form is batched like any matmul.
    """
    gates_x = F.linear(x, cell.weight_ih, cell.bias_ih)
    gates_h = F.linear(h, cell.weight_hh, cell.bias_hh)
    x_r, x_z, x_n = gates_x.chunk(3, -1)
    h_r, h_z, h_n = gates_h.chunk(3, -1)
    reset = torch.sigmoid(x_r + h_r)
    update = torch.sigmoid(x_z + h_z)
    candidate = torch.tanh(x_n + reset * h_n)
    return candidate + update * (h - candidate)


def run_gru(cell: nn.GRUCell, seq: torch.Tensor) -> torch.Tensor:
    """Run ``cell`` over ``seq`` ``[N, L, input]`` from a zero state; return every state ``[N, L, hidden]``.

    Equals a one-layer ``nn.GRU(batch_first=True)`` with the same weights, for the voices' 3-token sequences.
    """
    h = seq.new_zeros(seq.shape[0], cell.hidden_size)
    states = []
    for token in seq.unbind(1):  # one stack in the backward, not a zero-filled gradient per token
        h = gru_cell(cell, token, h)
        states.append(h)
    return torch.stack(states, 1)


class _MaskedScale(torch.autograd.Function):
    """y = x · scale with the elements at ``index`` set to zero (and the same for the gradient)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, index: tuple[torch.Tensor, ...], scale: float) -> torch.Tensor:
        ctx.index = index
        ctx.scale = scale
        out = x * scale
        out.index_put_(index, out.new_zeros(()))
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None, None]:
        grad_in = grad * ctx.scale
        grad_in.index_put_(ctx.index, grad_in.new_zeros(()))
        return grad_in, None, None


class SparseDropout(nn.Dropout):
    """:class:`torch.nn.Dropout` for tiny ``p`` (the reference's 0.001): same distribution, far fewer random draws.

    Each element is dropped independently with probability ``p`` and the survivors are scaled by 1 / (1 − p),
    exactly as ``nn.Dropout``. Instead of one Bernoulli draw per element, the gaps between dropped elements are
    drawn from a geometric distribution (an i.i.d. Bernoulli sequence has i.i.d. geometric gaps), so a
    4-million-element activation needs about 4,000 draws. Above ``p = 0.01``, and off the CPU (where finding the
    positions reads values back, a wait for the device each time), it falls back to ``nn.Dropout``, whose draws
    differ (as a GPU's generator's differ from the CPU's anyway).
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        if self.p > 0.01 or self.inplace or x.device.type != "cpu" or not can_read_values(x):
            # also under torch.vmap, and off the CPU, where the positions' reads would wait for the device: one
            # Bernoulli draw per element (and network)
            return super().forward(x)
        n = x.numel()
        if n == 0:
            return x
        positions = _bernoulli_positions(n, self.p, x.device)
        index = torch.unravel_index(positions, x.shape)
        return _MaskedScale.apply(x, index, 1.0 / (1.0 - self.p))


def _bernoulli_positions(n: int, p: float, device: torch.device) -> torch.Tensor:
    """Indices of the successes of n i.i.d. Bernoulli(p) trials, via geometric gaps (global torch generator)."""
    expected = n * p
    draws = int(expected + 8.0 * math.sqrt(expected + 1.0) + 16)
    gaps = torch.empty(draws, dtype=torch.float64, device=device).geometric_(p)
    ends = gaps.cumsum(0)
    while ends[-1] < n:  # rare: not enough gaps to cover n trials
        more = torch.empty(draws, dtype=torch.float64, device=device).geometric_(p).cumsum(0) + ends[-1]
        ends = torch.cat([ends, more])
    positions = (ends[ends <= n] - 1).long()
    return positions


class DirectTensorDictModule(TensorDictModuleBase):
    """A minimal :class:`~tensordict.nn.TensorDictModule`: read ``in_keys``, call ``module``, ``set`` ``out_keys``.

    Why not ``TensorDictModule``: in tensordict 0.14.3, ``TensorDictModule`` passes every output through
    ``TensorDict.from_any``, which calls ``importlib.util.find_spec("pandas")`` for each plain tensor; without pandas
    installed that is a file-system search of ~65 µs per output, about a third of the acting step here. This module
    writes the tensors directly. It supports what the agent needs (tensor inputs and outputs, nested keys) and
    nothing else (no ``dispatch`` keyword calls, no ``selected_out_keys``).

    Args:
        module: the network; called as ``module(*[td[k] for k in in_keys])``; returns a tensor or a tuple.
        in_keys: keys read.
        out_keys: keys written, one per returned tensor.
    """

    def __init__(self, module: nn.Module, in_keys: Sequence[NestedKey], out_keys: Sequence[NestedKey]) -> None:
        super().__init__()
        self.module = module
        self.in_keys = list(in_keys)
        self.out_keys = list(out_keys)

    def forward(self, tensordict: TensorDictBase, tensordict_out: TensorDictBase | None = None) -> TensorDictBase:
        out = self.module(*(tensordict.get(key) for key in self.in_keys))
        if isinstance(out, torch.Tensor):
            out = (out,)
        if len(out) != len(self.out_keys):
            raise RuntimeError(f"{type(self.module).__name__} returned {len(out)} tensors for out_keys {self.out_keys}")
        target = tensordict if tensordict_out is None else tensordict_out
        for key, value in zip(self.out_keys, out, strict=True):
            target.set(key, value)
        return target


def check_episode_batch(
    td: TensorDictBase, *, owner: str, observation_shapes: Mapping[str, tuple[tuple[int, ...], str]], action_size: int
) -> tuple[int, int]:
    """Validate a ``[B, T]`` batch of episodes (the collector's padded layout): every modality of
    ``observation_shapes`` (the model's table) at the root and under
    ``"next"``, ``prev_action`` and ``action``, each with its shape and dtype. Returns ``(B, T)``."""
    if td.batch_dims != 2:
        raise ValueError(
            f"{owner} expects a [B, T] batch of episodes (the collector's padded layout), got batch size "
            f"{tuple(td.batch_size)}"
        )
    b, t = td.batch_size
    for prefix in ((), ("next",)):
        for m, (shape, kind) in observation_shapes.items():
            key = prefix + (m,)
            if key not in td:
                raise KeyError(f"{owner}: the input lacks {key!r}")
            check_features(str(key), td.get(key), shape, kind=kind, batch_shape=(b, t))
    for key in (keys.PREV_ACTION, keys.ACTION):
        if key not in td:
            raise KeyError(f"{owner}: the input lacks {key!r}")
        check_features(key, td.get(key), (action_size,), kind="float", batch_shape=(b, t))
    return b, t
