"""TransitionEnsembleLoss: the prediction error that trains :class:`~torchrl_cdd.modules.TransitionEnsemble`.

Each member k regresses the next observation, and the loss is their squared errors summed over the observation's
dimensions and the members and averaged over the batch:

.. math::

    L = \\frac{1}{B} \\sum_b \\sum_k \\lVert o_{t+1} - \\hat o^{\\,k}_{t+1}(o_t, a_t) \\rVert^2 .

This is the accuracy term of the free energy (paper Eq. 1) for a Gaussian of fixed σ, per member; the members
differ only by their initialisation, so their spread is large only where the data have not yet pinned them down.
"""

from __future__ import annotations

from dataclasses import dataclass

from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from torchrl_cdd import keys
from torchrl_cdd.modules.transition_ensemble import TransitionEnsemble

__all__ = ["TransitionEnsembleLoss"]


class TransitionEnsembleLoss(LossModule):
    """Summed squared error of every member of a :class:`~torchrl_cdd.modules.TransitionEnsemble`: ``loss_prediction``.

    Args:
        ensemble: the ensemble to train.

    The ensemble's observation key is the loss's ``next_observation`` key (under ``"next"``); ``set_keys`` is not
    needed unless the batch names it differently.
    """

    @dataclass
    class _AcceptedKeys:
        """Keys the loss reads: the target next observation (under ``"next"``)."""

        next_observation: tuple[str, ...] = ("next", "observation")

    default_keys = _AcceptedKeys
    out_keys = ["loss_prediction"]

    def __init__(self, ensemble: TransitionEnsemble) -> None:
        super().__init__()
        self.ensemble = ensemble
        self.set_keys(next_observation=keys.next_key(ensemble.observation_key))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Run the ensemble on (a shallow copy of) the batch and return its summed squared error, a scalar."""
        model = self.ensemble
        td = model(tensordict.select(*model.in_keys).copy())
        target = keys.require(tensordict, self.tensor_keys.next_observation, type(self).__name__)
        error = (td.get(model.predictions_key) - target.unsqueeze(-2)).pow(2).sum((-2, -1))
        return TensorDict({"loss_prediction": error.mean()}, batch_size=[])
