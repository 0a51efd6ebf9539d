"""Faster forms of three CPU kernels of the world model's update, with the stock kernels' formulas.

``benchmarks/epoch_profile.py`` and ``torch.profiler`` show that in the pinned torch build (2.13, CPU) a few
element-wise kernels run one element at a time: binary cross-entropy (its forward checks every element's range and
takes two scalar logarithms, about 35 ns an element against 1-2 ns for a vectorised log), ``tanh`` (about 6-8 ns)
and PReLU's backward. The vision decoder's 4 × 16 × 16 output and its 64 × 8 × 8 feature grid make these some
tens of milliseconds per update. Each function here computes the same formula with vectorised tensor operations:

* :func:`binary_cross_entropy`: PyTorch's forward, (y − 1)·max(log1p(−p), −100) − y·max(log p, −100), and its
  backward, g·(p − y) / max(p(1 − p), 1e-12), as a :class:`torch.autograd.Function` (the same clamps, so a
  prediction of exactly 0 or 1 gives the same finite loss and gradient as the stock kernel);
* :func:`unit_interval`: (tanh(x) + 1) / 2 written as sigmoid(2x), the same function;
* :func:`prelu`: ``torch.prelu``'s forward with a backward of vectorised operations.

The results equal the stock kernels' to float rounding (tested); ``torch.vmap`` works through each (the autograd
functions generate their vmap rule).
"""

from __future__ import annotations

import torch

__all__ = ["binary_cross_entropy", "unit_interval", "prelu", "PReLU"]

#: The floor of PyTorch's binary cross-entropy backward denominator, p(1 − p).
_BCE_EPSILON = 1e-12
#: PyTorch's binary cross-entropy clamps each log at −100.
_LOG_FLOOR = -100.0


class _BinaryCrossEntropy(torch.autograd.Function):
    generate_vmap_rule = True

    @staticmethod
    def forward(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        log_p = torch.log(prediction).clamp_min(_LOG_FLOOR)
        log_not_p = torch.log1p(-prediction).clamp_min(_LOG_FLOOR)
        return (target - 1.0) * log_not_p - target * log_p

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        ctx.save_for_backward(*inputs)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        prediction, target = ctx.saved_tensors
        denominator = ((1.0 - prediction) * prediction).clamp_min(_BCE_EPSILON)
        return grad * (prediction - target) / denominator, None


def binary_cross_entropy(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Element-wise ``F.binary_cross_entropy(prediction, target, reduction="none")`` (the target gets no
    gradient, as the world model's observations)."""
    if prediction.shape != target.shape:
        raise ValueError(f"binary_cross_entropy: shapes {tuple(prediction.shape)} and {tuple(target.shape)} differ")
    return _BinaryCrossEntropy.apply(prediction, target.detach())


def unit_interval(x: torch.Tensor) -> torch.Tensor:
    """(tanh(x) + 1) / 2 = sigmoid(2x): the squashing of the vision, touch and proprioception predictions into
    [0, 1] (reference_code.rst §3.3)."""
    return torch.sigmoid(2.0 * x)


class _PReLU(torch.autograd.Function):
    generate_vmap_rule = True

    @staticmethod
    def forward(x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        return torch.prelu(x, weight)

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        ctx.save_for_backward(*inputs)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x, weight = ctx.saved_tensors
        if weight.numel() != 1:
            raise RuntimeError("prelu: the fast backward covers one shared slope (nn.PReLU())")
        positive = (x > 0).to(grad.dtype)
        grad_x = grad * (positive + (1.0 - positive) * weight)
        grad_weight = (grad * x.clamp(max=0.0)).sum().reshape(weight.shape)
        return grad_x, grad_weight


def prelu(x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``torch.prelu(x, weight)`` for one shared slope, with a vectorised backward."""
    return _PReLU.apply(x, weight)


class PReLU(torch.nn.PReLU):
    """:class:`torch.nn.PReLU` with one shared slope (the reference's), through :func:`prelu`; the same parameter,
    name and initial value (0.25), so state dicts are interchangeable."""

    def __init__(self, init: float = 0.25) -> None:
        super().__init__(num_parameters=1, init=init)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return prelu(x, self.weight)
