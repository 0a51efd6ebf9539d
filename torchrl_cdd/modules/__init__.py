"""The agent: per-modality encoders and decoders, the VRNN world model, the actor, the critics and the acting policy.

See ``docs/agent.rst`` ("The agent") for the data flow of one step and the key names.

* :mod:`~torchrl_cdd.modules.modalities`: the modality table, :class:`Modality` and :data:`PAPER_MODALITIES`
  (each modality's observation, encoder, latent, decoder and weights, declared once).
* :mod:`~torchrl_cdd.modules.encoders`: :class:`VisionEncoder`, :class:`TouchEncoder`,
  :class:`ProprioceptionEncoder`, :class:`VoiceEncoder`, :class:`ActionEncoder`.
* :mod:`~torchrl_cdd.modules.decoders`: :class:`VisionDecoder`, :class:`TouchDecoder`,
  :class:`ProprioceptionDecoder`, :class:`VoiceDecoder`.
* :mod:`~torchrl_cdd.modules.vrnn`: :class:`VRNN` (priors, posteriors, GRU core; :meth:`VRNN.step` and
  :meth:`VRNN.rollout`) and the KL helpers.
* :mod:`~torchrl_cdd.modules.world_model`: :class:`CDDWorldModel`, the forward model over ``[B, T]`` episodes.
* :mod:`~torchrl_cdd.modules.actor_critic`: :func:`make_actor` (tanh-normal ``ProbabilisticActor``) and
  :func:`make_critic` (``ValueOperator``).
* :mod:`~torchrl_cdd.modules.policy`: :func:`make_acting_policy`, :class:`VRNNCell`.
* :mod:`~torchrl_cdd.modules.transition_model`: :class:`GaussianTransitionModel`, a one-latent world model for KL
  curiosity in other agents.
* :mod:`~torchrl_cdd.modules.transition_ensemble`: :class:`TransitionEnsemble`, K next-observation predictors whose
  disagreement is a novelty signal for the same curiosity keys.
* :mod:`~torchrl_cdd.modules.params`: :func:`count_parameters`, :func:`agent_parameter_counts`.
"""

from torchrl_cdd.modules.acting_step import LeanActingStep
from torchrl_cdd.modules.actor_critic import ActorNetwork, QNetwork, make_actor, make_critic
from torchrl_cdd.modules.agent import CDDAgent
from torchrl_cdd.modules.decoders import ProprioceptionDecoder, TouchDecoder, VisionDecoder, VoiceDecoder
from torchrl_cdd.modules.encoders import (
    ActionEncoder,
    ProprioceptionEncoder,
    TouchEncoder,
    VisionEncoder,
    VoiceEncoder,
)
from torchrl_cdd.modules.modalities import (
    PAPER_MODALITIES,
    Modality,
    make_observation_decoders,
    make_observation_encoders,
)
from torchrl_cdd.modules.params import agent_parameter_counts, count_parameters
from torchrl_cdd.modules.policy import CDDActingPolicy, VRNNCell, make_acting_policy
from torchrl_cdd.modules.sizes import WorldModelSizes
from torchrl_cdd.modules.transition_ensemble import TransitionEnsemble
from torchrl_cdd.modules.transition_model import GaussianTransitionModel
from torchrl_cdd.modules.vrnn import SCALE_MAX, SCALE_MIN, VRNN
from torchrl_cdd.modules.world_model import CDDWorldModel

__all__ = [
    "CDDAgent",
    "Modality",
    "PAPER_MODALITIES",
    "make_observation_encoders",
    "make_observation_decoders",
    "VisionEncoder",
    "TouchEncoder",
    "ProprioceptionEncoder",
    "VoiceEncoder",
    "ActionEncoder",
    "VisionDecoder",
    "TouchDecoder",
    "ProprioceptionDecoder",
    "VoiceDecoder",
    "VRNN",
    "SCALE_MIN",
    "SCALE_MAX",
    "CDDWorldModel",
    "WorldModelSizes",
    "GaussianTransitionModel",
    "TransitionEnsemble",
    "ActorNetwork",
    "QNetwork",
    "make_actor",
    "make_critic",
    "VRNNCell",
    "CDDActingPolicy",
    "make_acting_policy",
    "LeanActingStep",
    "count_parameters",
    "agent_parameter_counts",
]
