"""Losses: the world model's free energy F, KL curiosity, and SAC with curiosity (paper Eq. 1/S3, 3, 4).

* :class:`FreeEnergyLoss` trains the world model (per-modality complexity β·KL and accuracy υ·NLL).
* :class:`KLCuriosity` / :class:`KLCuriosityTransform` turn the per-modality KL into an intrinsic reward that any
  TorchRL loss can read through ``set_keys(reward=...)``.
* :class:`Curiosity`: the protocol of a curiosity, which the SAC loss and the stepper read without knowing which
  one it is.
* :class:`TransitionELBOLoss` trains :class:`~torchrl_cdd.modules.GaussianTransitionModel`, the one-latent world
  model whose KL feeds the curiosity of other agents.
* :class:`TransitionEnsembleLoss` trains :class:`~torchrl_cdd.modules.TransitionEnsemble`, whose disagreement feeds
  the same curiosity keys.
* :class:`CuriositySACLoss` is TorchRL's ``SACLoss`` on the world model's latents with reward + curiosity.
"""

from torchrl_cdd.losses.bundle import CDDLosses
from torchrl_cdd.losses.curiosity import (
    DKL_MAX,
    ETA_PRESETS,
    DecayingMeanStd,
    KLCuriosity,
    KLCuriosityTransform,
    gaussian_kl,
    resolve_eta,
)
from torchrl_cdd.losses.free_energy import BETA, LIKELIHOODS, UPSILON, FreeEnergyLoss
from torchrl_cdd.losses.intrinsic import Curiosity
from torchrl_cdd.losses.sac import ACTION_PRIOR_COEF, GAMMA, QVALUE_LOSS_COEF, TARGET_ENTROPY, CuriositySACLoss
from torchrl_cdd.losses.transition_elbo import TransitionELBOLoss
from torchrl_cdd.losses.transition_ensemble import TransitionEnsembleLoss

__all__ = [
    "CDDLosses",
    "Curiosity",
    "FreeEnergyLoss",
    "BETA",
    "UPSILON",
    "LIKELIHOODS",
    "KLCuriosity",
    "KLCuriosityTransform",
    "DecayingMeanStd",
    "ETA_PRESETS",
    "DKL_MAX",
    "gaussian_kl",
    "resolve_eta",
    "CuriositySACLoss",
    "TransitionELBOLoss",
    "TransitionEnsembleLoss",
    "GAMMA",
    "TARGET_ENTROPY",
    "ACTION_PRIOR_COEF",
    "QVALUE_LOSS_COEF",
]
