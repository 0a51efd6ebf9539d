"""One update of the SAC-GRU baseline as a TorchRL :class:`~torchrl.trainers.OptimizationStepper`.

On a batch of sampled whole episodes (the same ``[B, T]`` replay as the proposed model's, reference_code.rst §4.1):

1. the actor's and the critics' recurrent encoders run over every episode from a zero state (training mode, so
   BatchNorm uses the batch statistics of the valid frames) and write ``hidden`` / ``critic_hidden`` and their
   detached ``"next"`` counterparts;
2. TorchRL's stock :class:`~torchrl.objectives.SACLoss` computes ``loss_qvalue``, ``loss_actor`` and ``loss_alpha``;
3. the critic loss is back-propagated into the critic encoder and the Q heads only, the α loss (every update, as
   in the reference, reference_code.rst §4.6) into α only, and (every ``actor_delay``-th update, 2 as in the reference,
   reference_code.rst §4.5) the actor loss into the actor encoder and the actor head only (``Tensor.backward(inputs=...)``): in the actor loss the Q heads see the critic encoder's output, and
   without this the actor loss would also train the critic encoder;
4. each optimiser steps (Adam, lr 3e-4, weight decay 1e-5, reference_code.rst §4.7) and the target Q heads follow with
   τ = 0.1 after every critic step (reference_code.rst §4.4).

The metrics are the stock loss's scalars (``loss_qvalue``, ``loss_actor``, ``loss_alpha``, ``alpha``, ``entropy``;
its ``entropy`` is the plain mean of −log π over the ``[B, T]`` batch, padded steps included).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDictBase
from torchrl import timeit

from torchrl_cdd.baselines.sac_gru import SACGRUAgent, SACGRULosses, parameter_groups
from torchrl_cdd.optimization import DelayedActorStepper

__all__ = ["SACGRUOptimizationStepper"]


class SACGRUOptimizationStepper(DelayedActorStepper):
    """Critic, actor and α updates of the SAC-GRU baseline with their own Adam optimisers.

    Args:
        agent: the networks (:func:`~torchrl_cdd.baselines.make_sac_gru_agent`).
        losses: the SAC loss and target updater (:func:`~torchrl_cdd.baselines.make_sac_gru_losses`).
        optimizers: ``{"critic", "actor", "alpha"}`` (:func:`~torchrl_cdd.baselines.make_sac_gru_optimizers`).
        actor_delay: the actor steps on every ``actor_delay``-th update (the reference: 2); α on every update.
        first_update_epoch: the epoch of the first update (2 with the reference's timing; see
            :class:`~torchrl_cdd.optimization.DelayedActorStepper`).
    """

    def __init__(
        self,
        agent: SACGRUAgent,
        losses: SACGRULosses,
        optimizers: Mapping[str, torch.optim.Optimizer],
        *,
        actor_delay: int = 2,
        first_update_epoch: int = 1,
    ) -> None:
        super().__init__(optimizers, actor_delay=actor_delay, first_update_epoch=first_update_epoch)
        self.agent = agent
        self.losses = losses
        self._groups = parameter_groups(agent, losses)

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One full update on ``batch`` (usable without a Trainer); returns detached metrics. Its wall time is
        recorded as ``time/update`` (TorchRL's ``timeit``)."""
        with timeit("update"):
            return self._update(batch)

    def _update(self, batch: TensorDictBase) -> TensorDictBase:
        encoders = self.agent.encoders
        for encoder in encoders:
            encoder.train()
        try:
            for encoder in encoders:
                encoder(batch)
        finally:
            for encoder in encoders:
                encoder.eval()

        actor_step = self.next_update_steps_actor()
        out = self.losses.sac(batch)
        opt, groups = self.optimizers, self._groups
        names = ("critic", "alpha") + (("actor",) if actor_step else ())
        for name in names:
            opt[name].zero_grad(set_to_none=True)
        out["loss_qvalue"].backward(inputs=groups["critic"], retain_graph=True)
        if actor_step:
            (out["loss_actor"] + out["loss_alpha"]).backward(inputs=groups["actor"] + groups["alpha"])
        else:
            out["loss_alpha"].backward(inputs=groups["alpha"])
        for name in names:
            opt[name].step()
        self.losses.target_updater.step()

        return self.scalar_metrics(out)
