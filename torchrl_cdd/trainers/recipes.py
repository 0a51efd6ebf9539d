"""Recipes: what each architecture a run can train builds, checkpoints and keeps in its replay.

A recipe turns a :class:`~torchrl_cdd.trainers.config.TrainConfig` into the agent, its losses, optimisers and
optimisation stepper (:meth:`Recipe.build`), names the weights a checkpoint holds beyond the losses' own
(:meth:`Recipe.modules`), and strips what the acting policy wrote that training recomputes
(:meth:`Recipe.batch_process`). :class:`~torchrl_cdd.trainers.CDDTrainingRun` picks one by
``agent.architecture`` (:data:`RECIPES`) and never branches on it.

* :class:`CDDRecipe`: the paper's agent (VRNN world model, KL curiosity, SAC; paper Fig. 2, Eq. 1-4).
* :class:`SACGRURecipe`: its SAC-GRU baseline (paper Supplementary "Experiment 1"; :mod:`torchrl_cdd.baselines`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_cdd import keys
from torchrl_cdd.baselines import HIDDEN_SIZE as SAC_GRU_HIDDEN_SIZE
from torchrl_cdd.baselines import (
    SACGRUAgent,
    SACGRULosses,
    SACGRUOptimizationStepper,
    make_sac_gru_agent,
    make_sac_gru_losses,
    make_sac_gru_optimizers,
)
from torchrl_cdd.losses import CDDLosses
from torchrl_cdd.modules import CDDAgent
from torchrl_cdd.modules.acting_step import LeanActingStep
from torchrl_cdd.optimization import DelayedActorStepper
from torchrl_cdd.trainers.builders import make_agent, make_losses, make_optimizers
from torchrl_cdd.trainers.config import TrainConfig
from torchrl_cdd.trainers.replay import drop_acting_extras
from torchrl_cdd.trainers.stepper import CDDOptimizationStepper

__all__ = ["Recipe", "CDDRecipe", "SACGRURecipe", "RECIPES", "BuiltAgent", "Agent", "Losses"]

#: The agents a recipe builds: the paper's, or its SAC-GRU baseline.
Agent = CDDAgent | SACGRUAgent
#: Their losses (``losses.sac`` is TorchRL's SAC loss in both).
Losses = CDDLosses | SACGRULosses


@dataclass
class BuiltAgent:
    """What a recipe builds: the agent (its ``policy`` acts), its losses (``losses.sac`` is TorchRL's SAC loss),
    the optimisers and the stepper that makes one update."""

    agent: Agent
    losses: Losses
    optimizers: dict[str, torch.optim.Optimizer]
    stepper: DelayedActorStepper

    def __iter__(self) -> Iterator[object]:
        """``agent, losses, optimizers, stepper = recipe.build(...)``."""
        return iter((self.agent, self.losses, self.optimizers, self.stepper))


class Recipe:
    """The interface of an architecture's recipe (see the module docstring)."""

    #: the ``agent.architecture`` value that selects it
    name: ClassVar[str]
    #: the recurrent state size when ``agent.hidden_size`` is null
    default_hidden_size: ClassVar[int]
    #: the checkpoint entries of :meth:`model_state`, i.e. the modules that hold weights outside the SAC loss
    model_modules: ClassVar[tuple[str, ...]]

    def hidden_size(self, config: TrainConfig) -> int:
        return self.default_hidden_size if config.agent.hidden_size is None else config.agent.hidden_size

    def build(self, config: TrainConfig, device: torch.device) -> BuiltAgent:
        raise NotImplementedError

    def modules(self, agent: Agent) -> dict[str, nn.Module]:
        return {name: getattr(agent, name) for name in self.model_modules}

    def batch_process(self, batch: TensorDictBase) -> TensorDictBase:
        """The collected batch without what the acting policy wrote that every update recomputes."""
        return drop_acting_extras(batch)

    def collector_policy(self, agent: Agent, config: TrainConfig) -> tuple[nn.Module, bool]:
        """The policy the training collector acts with, and whether the collector should ``torch.compile`` it."""
        return agent.policy, config.collector.compile_policy


class CDDRecipe(Recipe):
    """The paper's agent: :func:`~torchrl_cdd.trainers.make_agent`, :func:`~torchrl_cdd.trainers.make_losses`,
    :func:`~torchrl_cdd.trainers.make_optimizers` and :class:`~torchrl_cdd.trainers.CDDOptimizationStepper`."""

    name = "cdd"
    default_hidden_size = 256
    model_modules = ("world_model",)

    def build(self, config: TrainConfig, device: torch.device) -> BuiltAgent:
        loss, flags = config.loss, config.flags()
        agent = make_agent(
            hidden_size=self.hidden_size(config),
            agent_voice=config.agent.agent_voice,
            fidelity=flags,
            device=device,
            modalities=config.modality_table(),
        )
        losses = make_losses(
            agent,
            curiosity=loss.curiosity,
            dkl_max=loss.dkl_max,
            gamma=loss.gamma,
            tau=loss.tau,
            target_entropy_per_dim=loss.target_entropy_per_dim,
            alpha_init=loss.alpha_init,
            action_prior_coef=loss.action_prior_coef,
            td_lambda=loss.td_lambda,
            fidelity=flags,
        )
        o = config.optim
        optimizers = make_optimizers(losses, lr=o.lr, weight_decay=o.weight_decay, alpha_lr=o.alpha_lr)
        stepper = CDDOptimizationStepper(
            losses,
            optimizers,
            actor_delay=loss.actor_delay,
            fidelity=flags,
            precision=config.optim.precision,
            sac_updates=loss.sac_updates,
        )
        return BuiltAgent(agent, losses, optimizers, stepper)

    def collector_policy(self, agent: Agent, config: TrainConfig) -> tuple[nn.Module, bool]:
        """:class:`~torchrl_cdd.modules.LeanActingStep` for one training environment (``collector.lean_policy``,
        the same actions as the full policy; it compiles itself with ``collector.compile_policy``), otherwise the
        full policy."""
        c = config.collector
        if c.lean_policy and config.env.num_envs == 1:
            return LeanActingStep(agent.world_model, agent.actor, compile=c.compile_policy), False
        return super().collector_policy(agent, config)


class SACGRURecipe(Recipe):
    """The SAC-GRU baseline: TorchRL's stock ``SACLoss`` with a recurrent actor and critics, no world model and no
    curiosity (``dkl_max`` and ``action_prior_coef`` do not apply; ``alpha_init`` null means the baseline's 1)."""

    name = "sac_gru"
    default_hidden_size = SAC_GRU_HIDDEN_SIZE
    model_modules = ("actor_encoder", "critic_encoder")

    def build(self, config: TrainConfig, device: torch.device) -> BuiltAgent:
        loss, flags = config.loss, config.flags()
        agent = make_sac_gru_agent(hidden_size=self.hidden_size(config), fidelity=flags, device=device)
        losses = make_sac_gru_losses(
            agent,
            gamma=loss.gamma,
            tau=loss.tau,
            target_entropy_per_dim=loss.target_entropy_per_dim,
            fidelity=flags,
            **({} if loss.alpha_init is None else {"alpha_init": loss.alpha_init}),
        )
        o = config.optim
        optimizers = make_sac_gru_optimizers(agent, losses, lr=o.lr, weight_decay=o.weight_decay, alpha_lr=o.alpha_lr)
        stepper = SACGRUOptimizationStepper(
            agent,
            losses,
            optimizers,
            actor_delay=loss.actor_delay,
            first_update_epoch=flags.first_update_epoch,
        )
        return BuiltAgent(agent, losses, optimizers, stepper)

    def batch_process(self, batch: TensorDictBase) -> TensorDictBase:
        # the GRU's input and state are recomputed by every update as well
        return drop_acting_extras(batch).exclude(keys.RECURRENT_INPUT)


#: The recipe of each ``agent.architecture``.
RECIPES: dict[str, Recipe] = {recipe.name: recipe for recipe in (CDDRecipe(), SACGRURecipe())}
