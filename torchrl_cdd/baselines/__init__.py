"""Baselines the paper compares against: the SAC-GRU agent (paper Supplementary "Experiment 1"; reference_code.rst §3.6).

* :mod:`~torchrl_cdd.baselines.sac_gru`: :class:`RecurrentEncoder`, the acting policy, the agent, TorchRL's stock
  ``SACLoss`` on its keys, optimisers and parameter counts.
* :mod:`~torchrl_cdd.baselines.stepper`: :class:`SACGRUOptimizationStepper`, one update as a TorchRL
  ``OptimizationStepper``.

``CDDTrainingRun(..., architecture="sac_gru", curiosity="none")`` (or ``python examples/train_cdd.py
preset=baseline_sac_gru``) trains it in the same loop as the proposed model.
"""

from torchrl_cdd.baselines.sac_gru import (
    HIDDEN_SIZE,
    RecurrentEncoder,
    RecurrentInput,
    SACGRUAgent,
    SACGRULosses,
    make_sac_gru_acting_policy,
    make_sac_gru_agent,
    make_sac_gru_losses,
    make_sac_gru_optimizers,
    sac_gru_parameter_counts,
)
from torchrl_cdd.baselines.stepper import SACGRUOptimizationStepper

__all__ = [
    "HIDDEN_SIZE",
    "RecurrentEncoder",
    "RecurrentInput",
    "SACGRUAgent",
    "SACGRULosses",
    "SACGRUOptimizationStepper",
    "make_sac_gru_acting_policy",
    "make_sac_gru_agent",
    "make_sac_gru_losses",
    "make_sac_gru_optimizers",
    "sac_gru_parameter_counts",
]
