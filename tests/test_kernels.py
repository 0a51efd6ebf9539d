"""The vectorised kernels compute the stock kernels' numbers (forward and backward), saturated inputs included."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from torchrl_cdd.kernels import PReLU, binary_cross_entropy, prelu


def test_binary_cross_entropy_equals_torchs_also_where_the_prediction_saturates() -> None:
    x = torch.randn(4096) * 4
    x[:6] = torch.tensor([-50.0, 50.0, 0.0, -9.5, 9.5, -8.7])  # tanh is exactly ±1 at the first, second and fifth
    target = torch.rand(4096)
    target[:3] = torch.tensor([0.0, 1.0, 0.5])
    results = []
    for loss_fn in (
        lambda p: F.binary_cross_entropy(p, target, reduction="none"),
        lambda p: binary_cross_entropy(p, target),
    ):
        logits = x.clone().requires_grad_(True)
        prediction = (torch.tanh(logits) + 1.0) / 2.0  # the decoders' squashing, exactly 0 and 1 at saturation
        loss = loss_fn(prediction)
        loss.sum().backward()
        results.append((loss.detach(), logits.grad))
    (stock, stock_grad), (fast, fast_grad) = results
    assert torch.isfinite(fast).all() and fast[1] == stock[1]  # p = 1 with y = 1: the clamped logs agree
    torch.testing.assert_close(fast, stock, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(fast_grad, stock_grad, rtol=1e-6, atol=1e-6)


def test_prelu_equals_torchs_in_value_and_gradient_and_under_vmap() -> None:
    x = torch.randn(64, 3, 8, 8).contiguous(memory_format=torch.channels_last).requires_grad_(True)
    weight = torch.tensor([0.3], requires_grad=True)
    grad = torch.randn(64, 3, 8, 8)
    outputs = []
    for fn in (torch.prelu, prelu):
        x.grad, weight.grad = None, None
        y = fn(x, weight)
        y.backward(grad)
        outputs.append((y.detach(), x.grad.clone(), weight.grad.clone()))
    for fast, stock in zip(outputs[1], outputs[0], strict=True):
        torch.testing.assert_close(fast, stock, rtol=1e-5, atol=1e-5)
    slopes = torch.tensor([[0.25], [0.1]])
    stacked = torch.randn(2, 10)
    torch.testing.assert_close(
        torch.vmap(prelu)(stacked, slopes), torch.stack([torch.prelu(stacked[i], slopes[i]) for i in range(2)])
    )


def test_the_prelu_module_is_a_drop_in_for_nn_prelu() -> None:
    stock = torch.nn.PReLU()
    fast = PReLU()
    assert fast.weight.item() == stock.weight.item() == 0.25
    fast.load_state_dict(stock.state_dict())
    x = torch.randn(5, 7)
    torch.testing.assert_close(fast(x), stock(x), rtol=0, atol=0)
