"""A one-latent Gaussian transition model over flat observations, for KL curiosity in any TorchRL agent.

It is the smallest world model whose KL is the paper's curiosity (Eq. 3 and 4): a prior p(z | o_t, a_t), a posterior
q(z | o_t, a_t, o_{t+1}) and a decoder p(o_{t+1} | z). The decoder forces z to carry the next observation. Where the
prior already predicts it, q ≈ p and D_KL[q || p] is small; where the transition is new it is large. The model writes
its Gaussians under the keys :class:`~torchrl_cdd.losses.KLCuriosity` reads with ``source="gaussian"`` (modality
``"state"`` by default), and :class:`~torchrl_cdd.losses.TransitionELBOLoss` trains it.

See ``docs/curiosity_tutorial.rst`` ("Curiosity in your own TorchRL agent").
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey, unravel_key
from torch import nn
from torchrl.modules import MLP

from torchrl_cdd import keys

__all__ = ["GaussianTransitionModel", "read_transition"]

#: The smallest standard deviation a Gaussian of the model may take (keeps the KL finite).
MIN_SCALE: float = 1e-3


class GaussianTransitionModel(TensorDictModuleBase):
    """Prior p(z | o_t, a_t), posterior q(z | o_t, a_t, o_{t+1}) and decoder p(o_{t+1} | z), each a small MLP.

    Reads ``observation_key``, ``action_key`` and ``("next", observation_key)`` and writes, for latent ``latent``
    (default ``"state"``):

    * ``("next", "prior", latent, "loc" | "scale")`` and ``("next", "posterior", latent, "loc" | "scale")``;
    * ``("next", "latent", latent)``, a reparameterised posterior sample;
    * ``("next", "prediction", latent)``, the decoder's mean of o_{t+1} given that sample.

    Args:
        observation_dim: size of the (flat, float) observation.
        action_dim: size of the action.

    Keyword Args:
        latent_dim: size of z (default 4).
        num_cells: hidden widths of each MLP (default two layers of 64).
        observation_key: the observation's key at the root (default ``"observation"``).
        action_key: the action's key (default ``"action"``).
        latent: the latent's name in the output keys (default ``"state"``).
        fourier_features: 0 (default) feeds the prior (o_t, a_t) as they are. ``n > 0`` feeds it, and the
            posterior beside o_{t+1}, ``n`` fixed random Fourier features sin/cos(B·[o_t, a_t]) instead. B is drawn
            once from N(0, σ²), σ = ``fourier_scale``, with torch's generator, and kept in the state dict. A smooth
            MLP extrapolates a smooth transition function into states it never saw, so its KL barely rises there;
            short-wavelength features generalise less, so an unvisited region keeps a large KL until it is visited
            (docs: "Curiosity in your own TorchRL agent").
        fourier_scale: the standard deviation of B (default 10, for inputs of order 1).
        fourier_action: whether the features take in a_t as well (default ``True``: B·[o_t, a_t]). ``False`` computes
            them from o_t alone and appends a_t as it is, so the model generalises smoothly across actions: an action
            rarely taken in a familiar state then has a small KL, and the bonus marks new states rather than
            new actions (docs: "Curiosity in your own TorchRL agent").

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> model = GaussianTransitionModel(2, 1)
        >>> td = TensorDict({"observation": torch.zeros(5, 2), "action": torch.zeros(5, 1),
        ...                  "next": {"observation": torch.ones(5, 2)}}, [5])
        >>> model(td)["next", "posterior", "state", "loc"].shape
        torch.Size([5, 4])
    """

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        *,
        latent_dim: int = 4,
        num_cells: tuple[int, ...] = (64, 64),
        observation_key: NestedKey = "observation",
        action_key: NestedKey = keys.ACTION,
        latent: str = "state",
        fourier_features: int = 0,
        fourier_scale: float = 10.0,
        fourier_action: bool = True,
    ) -> None:
        super().__init__()
        if not (isinstance(fourier_features, int) and fourier_features >= 0 and fourier_features % 2 == 0):
            raise ValueError(f"fourier_features must be an even integer >= 0, got {fourier_features!r}.")
        if not (fourier_scale > 0 and fourier_scale < float("inf")):
            raise ValueError(f"fourier_scale must be a finite positive number, got {fourier_scale}.")
        for name, value in (
            ("observation_dim", observation_dim),
            ("action_dim", action_dim),
            ("latent_dim", latent_dim),
        ):
            if not (isinstance(value, int) and value > 0):
                raise ValueError(f"{name} must be a positive integer, got {value!r}.")
        self.observation_dim, self.action_dim, self.latent_dim = observation_dim, action_dim, latent_dim
        if not isinstance(fourier_action, bool):
            raise ValueError(f"fourier_action must be a bool, got {fourier_action!r}.")
        cells = list(num_cells)
        inputs = observation_dim + action_dim
        self.fourier_action = fourier_action
        featured = inputs if fourier_action else observation_dim  # what the features are computed from
        # Empty (featured x 0) without features, so the state dict has the same keys either way.
        self.register_buffer("fourier_matrix", fourier_scale * torch.randn(featured, fourier_features // 2))
        prior_in = fourier_features + inputs - featured if fourier_features else inputs
        self.prior = MLP(in_features=prior_in, out_features=2 * latent_dim, num_cells=cells)
        self.posterior = MLP(in_features=prior_in + observation_dim, out_features=2 * latent_dim, num_cells=cells)
        self.decoder = MLP(in_features=latent_dim, out_features=observation_dim, num_cells=cells)
        self.observation_key = unravel_key(observation_key)
        self.action_key = unravel_key(action_key)
        self.latent = latent
        self.in_keys = [self.observation_key, self.action_key, keys.next_key(self.observation_key)]
        self.out_keys = [
            self.gaussian_key(kind, param) for kind in ("prior", "posterior") for param in ("loc", "scale")
        ]
        self.out_keys += [("next", "latent", latent), ("next", "prediction", latent)]

    def gaussian_key(self, kind: str, param: str) -> NestedKey:
        """``("next", kind, latent, param)``: where the prior's or posterior's ``loc`` / ``scale`` is written."""
        return ("next", kind, self.latent, param)

    @staticmethod
    def _gaussian(params: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, raw_scale = params.chunk(2, dim=-1)
        return loc, nn.functional.softplus(raw_scale) + MIN_SCALE

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write the prior, the posterior, a posterior sample and its reconstruction of o_{t+1}."""
        observation, action, next_observation = read_transition(self, tensordict)
        cause = torch.cat([observation, action], -1)
        if self.fourier_matrix.numel():
            projection = (cause if self.fourier_action else observation) @ self.fourier_matrix
            cause = torch.cat([projection.sin(), projection.cos(), *([] if self.fourier_action else [action])], -1)
        p_loc, p_scale = self._gaussian(self.prior(cause))
        q_loc, q_scale = self._gaussian(self.posterior(torch.cat([cause, next_observation], -1)))
        sample = q_loc + q_scale * torch.randn_like(q_scale)
        for key, value in zip(self.out_keys[:4], (p_loc, p_scale, q_loc, q_scale), strict=True):
            tensordict.set(key, value)
        tensordict.set(("next", "latent", self.latent), sample)
        tensordict.set(("next", "prediction", self.latent), self.decoder(sample))
        return tensordict


def read_transition(
    model: TensorDictModuleBase, tensordict: TensorDictBase
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """o_t, a_t and o_{t+1} from ``model.in_keys``, checked against ``model``'s ``observation_dim`` / ``action_dim``.

    Raises:
        KeyError: a key is missing (the message names it and ``model``).
        ValueError: an entry is not a float tensor with the expected last dimension.
    """
    owner = type(model).__name__
    values = tuple(keys.require(tensordict, k, owner) for k in model.in_keys)
    sizes = (model.observation_dim, model.action_dim, model.observation_dim)
    for key, value, size in zip(model.in_keys, values, sizes, strict=True):
        if not value.is_floating_point() or value.shape[-1:] != (size,):
            raise ValueError(
                f"{owner}: {key!r} must be a float tensor with a last dimension of {size}, got "
                f"{value.dtype} of shape {tuple(value.shape)}."
            )
    return values
