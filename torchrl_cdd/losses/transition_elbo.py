"""TransitionELBOLoss: the negative ELBO that trains :class:`~torchrl_cdd.modules.GaussianTransitionModel`.

Per transition, the free energy of paper Eq. 1 with a single latent and a Gaussian decoder of fixed σ:

.. math::

    F_t = \\underbrace{\\frac{\\lVert o_{t+1} - \\hat o_{t+1}(z) \\rVert^2}{2\\sigma^2}}_{\\text{accuracy}}
          + \\beta \\, \\underbrace{D_{KL}[q(z \\mid o_t, a_t, o_{t+1}) \\,\\|\\, p(z \\mid o_t, a_t)]}_{\\text{complexity}},

both summed over their dimensions and averaged over the batch. Its KL, averaged over the latent dimensions, is the
curiosity :class:`~torchrl_cdd.losses.KLCuriosity` reads (paper Eq. 3 and 4).
"""

from __future__ import annotations

from dataclasses import dataclass

from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from torchrl_cdd import keys
from torchrl_cdd.modules.transition_model import GaussianTransitionModel
from torchrl_cdd.tensor_ops import gaussian_kl

__all__ = ["TransitionELBOLoss"]


class TransitionELBOLoss(LossModule):
    """−ELBO of a :class:`~torchrl_cdd.modules.GaussianTransitionModel`: ``loss_reconstruction`` + ``loss_kl``.

    Args:
        world_model: the transition model to train.

    Keyword Args:
        decoder_std: σ of the Gaussian decoder (default 0.05, in the units of the observation).
        beta: weight of the KL (complexity) term (default 1).

    The model's observation key is the loss's ``observation`` key; ``set_keys`` is not needed unless the batch names
    it differently from the model.
    """

    @dataclass
    class _AcceptedKeys:
        """Keys the loss reads: the target next observation (under ``"next"``)."""

        next_observation: tuple[str, ...] = ("next", "observation")

    default_keys = _AcceptedKeys
    out_keys = ["loss_reconstruction", "loss_kl"]

    def __init__(self, world_model: GaussianTransitionModel, *, decoder_std: float = 0.05, beta: float = 1.0) -> None:
        super().__init__()
        if not (decoder_std > 0 and decoder_std < float("inf")):
            raise ValueError(f"decoder_std must be a finite positive number, got {decoder_std}.")
        if not (beta >= 0 and beta < float("inf")):
            raise ValueError(f"beta must be a finite non-negative number, got {beta}.")
        self.world_model = world_model
        self.decoder_std = float(decoder_std)
        self.beta = float(beta)
        self.set_keys(next_observation=keys.next_key(world_model.observation_key))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Run the model on (a shallow copy of) the batch and return the two terms, each a scalar."""
        model = self.world_model
        td = model(tensordict.select(*model.in_keys).copy())
        target = keys.require(tensordict, self.tensor_keys.next_observation, type(self).__name__)
        prediction = td.get(("next", "prediction", model.latent))
        reconstruction = (prediction - target).pow(2).sum(-1) / (2 * self.decoder_std**2)
        kl = model.latent_dim * gaussian_kl(
            td.get(model.gaussian_key("posterior", "loc")),
            td.get(model.gaussian_key("posterior", "scale")),
            td.get(model.gaussian_key("prior", "loc")),
            td.get(model.gaussian_key("prior", "scale")),
        ).squeeze(-1)
        return TensorDict(
            {"loss_reconstruction": reconstruction.mean(), "loss_kl": self.beta * kl.mean()}, batch_size=[]
        )
