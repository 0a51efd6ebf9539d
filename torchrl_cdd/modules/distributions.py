"""The reference's tanh-Gaussian policy density, as a TorchRL :class:`~torchrl.modules.TanhNormal`.

The authors' actor scores its action a = tanh(u), u ~ N(μ, σ), as (reference_code.rst §3.4)

.. math::

    \\log \\pi(a) = \\log \\mathcal{N}(u; \\mu, \\sigma) - \\log(1 - a^2 + 10^{-6}),

per dimension (the reference then averages the dimensions, which the loss's α scale accounts for; here they are
summed, as TorchRL's). TorchRL's :class:`~torchrl.modules.TanhNormal` uses the exact log-Jacobian of tanh instead,
2(log 2 − u − softplus(−2u)); the two agree to ~1e-6 in the interior, but near |a| = 1 the reference's ε caps the
correction at log(1e-6) ≈ −13.8 per dimension while the exact one keeps growing. :class:`ReferenceTanhNormal`
reproduces the reference's density, and its action is the plain ``tanh(u)`` the reference applied.
"""

from __future__ import annotations

import torch
from torchrl.modules import TanhNormal

__all__ = ["ReferenceTanhNormal", "REFERENCE_TANH_EPS"]

#: The ε inside log(1 − a² + ε) of the reference's tanh correction (reference_code.rst §3.4).
REFERENCE_TANH_EPS: float = 1e-6


class ReferenceTanhNormal(TanhNormal):
    """:class:`~torchrl.modules.TanhNormal` on [−1, 1] with the reference's log(1 − a² + 1e-6) correction.

    :meth:`rsample_and_log_prob` (what TorchRL's SAC losses call) scores the exact pre-tanh draw u; :meth:`log_prob`
    of a given action recovers u = atanh(a) (clamped inside (−1, 1)).
    """

    def _log_prob_of(self, preimage: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        correction = torch.log(1.0 - action.pow(2) + REFERENCE_TANH_EPS)
        return self.base_dist.log_prob(preimage) - correction.sum(-1)

    def rsample_and_log_prob(
        self, sample_shape: torch.Size | tuple[int, ...] = ()
    ) -> tuple[torch.Tensor, torch.Tensor]:
        preimage = self.base_dist.rsample(torch.Size(sample_shape))
        action = torch.tanh(preimage)
        return action, self._log_prob_of(preimage, action)

    def sample_and_log_prob(self, sample_shape: torch.Size | tuple[int, ...] = ()) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            preimage = self.base_dist.sample(torch.Size(sample_shape))
            action = torch.tanh(preimage)
        return action, self._log_prob_of(preimage, action)

    def rsample(self, sample_shape: torch.Size | tuple[int, ...] = ()) -> torch.Tensor:
        return torch.tanh(self.base_dist.rsample(torch.Size(sample_shape)))

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        limit = 1.0 - torch.finfo(value.dtype).eps
        preimage = torch.atanh(value.clamp(-limit, limit))
        return self._log_prob_of(preimage, value)
