"""The tensordict key schema shared by the environment, the agent, the losses and the trainers.

One place names every key, so that a component reading ``keys.BELIEF`` and one writing it cannot drift apart.
See ``docs/keys.rst`` for the table with shapes and meanings.

Time convention (one env step t):

* root ``vision`` ... ``feedback`` hold o_t; ``("next", m)`` hold o_{t+1}.
* ``belief`` is the recurrent carry h_{t-1} and ``prev_action`` is a_{t-1}; both are zero at an episode start
  (primed by a ``TensorDictPrimer``). The VRNN cell writes ``("next", "belief")`` = h_t and
  ``("next", "prev_action")`` = a_t.
* ``hidden`` is h_t, the belief *after* seeing o_t: the actor and critics read it. In a training batch
  ``("next", "hidden")`` is h_{t+1}.
* ``("posterior", m, "loc" | "scale")``, ``("prior", m, ...)``, ``("latent", m)`` and ``("kl", m)`` belong to
  step t; under ``"next"`` they belong to step t+1. The curiosity of transition t reads ``("next", "kl", m)``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey, unravel_key

__all__ = [
    "as_tuple",
    "next_key",
    "require",
    "find_mask",
    "VISION",
    "TOUCH",
    "PROPRIOCEPTION",
    "COMMAND",
    "FEEDBACK",
    "MODALITIES",
    "SENSORY_MODALITIES",
    "VOICE_MODALITIES",
    "LATENT_MODALITIES",
    "ACTION",
    "REWARD",
    "DONE",
    "TERMINATED",
    "TRUNCATED",
    "SUCCESS",
    "GOAL",
    "GOAL_IS_TRAIN",
    "BELIEF",
    "PREV_ACTION",
    "IS_INIT",
    "HIDDEN",
    "MASK",
    "INTRINSIC_REWARD",
    "CRITIC_HIDDEN",
    "RECURRENT_INPUT",
    "posterior",
    "prior",
    "latent",
    "kl",
    "embedding",
    "prediction",
    "RESERVED_NAMES",
]

VISION = "vision"
TOUCH = "touch"
PROPRIOCEPTION = "proprioception"
COMMAND = "command"
FEEDBACK = "feedback"

#: The paper's modalities, in the order of its modality table (:data:`torchrl_cdd.modules.modalities.PAPER_MODALITIES`,
#: which declares each one; a model built on another table has its own, ``CDDWorldModel.modalities``).
MODALITIES: tuple[str, ...] = (VISION, TOUCH, PROPRIOCEPTION, COMMAND, FEEDBACK)
SENSORY_MODALITIES: tuple[str, ...] = (VISION, TOUCH, PROPRIOCEPTION)
VOICE_MODALITIES: tuple[str, ...] = (COMMAND, FEEDBACK)
#: Modalities with a latent variable (all of them; the command's prior is fixed at N(0, I)).
LATENT_MODALITIES: tuple[str, ...] = MODALITIES

ACTION = "action"
REWARD = "reward"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
#: a done entry of CDDEnv (a win), not an observation
SUCCESS = "success"
#: a reset input of CDDEnv (the commanded goal's indices); in the gymnasium env's info, the real goal's
GOAL = "goal"
#: in the gymnasium env's info (CDDEnv.goal_is_train in TorchRL)
GOAL_IS_TRAIN = "goal_is_train"

BELIEF = "belief"
PREV_ACTION = "prev_action"
IS_INIT = "is_init"
HIDDEN = "hidden"
MASK: NestedKey = ("collector", "mask")
INTRINSIC_REWARD = "intrinsic_reward"

# SAC-GRU baseline (torchrl_cdd.baselines): its actor's GRU writes ``hidden`` (h_t) and carries ``belief``; its
# critics have their own recurrent encoder, whose h^Q_t is ``critic_hidden`` (``("next", "critic_hidden")`` = h^Q_{t+1}).
CRITIC_HIDDEN = "critic_hidden"
#: The SAC-GRU baseline's GRU input at step t: [enc(o_t) for every modality, enc(a_{t-1})].
RECURRENT_INPUT = "recurrent_input"


def posterior(modality: str, param: str) -> NestedKey:
    """``("posterior", modality, "loc" | "scale")``."""
    return ("posterior", modality, param)


def prior(modality: str, param: str) -> NestedKey:
    """``("prior", modality, "loc" | "scale")``."""
    return ("prior", modality, param)


def latent(modality: str) -> NestedKey:
    """``("latent", modality)``: the posterior sample z_{t,m}."""
    return ("latent", modality)


def kl(modality: str) -> NestedKey:
    """``("kl", modality)``: KL(q || p) of step t, averaged over the latent dimensions (reference_code.rst §4.2)."""
    return ("kl", modality)


def embedding(modality: str) -> NestedKey:
    """``("embedding", modality)``: the encoder output enc_m(o_t)."""
    return ("embedding", modality)


def prediction(modality: str) -> NestedKey:
    """``("prediction", modality)``: the decoder's prediction of o_{t+1} from (h_t, enc(a_t))."""
    return ("prediction", modality)


#: Names a modality cannot take: the keys beside the observations in the env's, the policy's and the losses'
#: tensordicts (a modality named so would overwrite one, or be dropped with it from the replay).
RESERVED_NAMES: frozenset[str] = frozenset(
    {
        ACTION,
        REWARD,
        DONE,
        TERMINATED,
        TRUNCATED,
        SUCCESS,
        GOAL,
        GOAL_IS_TRAIN,
        BELIEF,
        PREV_ACTION,
        IS_INIT,
        HIDDEN,
        INTRINSIC_REWARD,
        CRITIC_HIDDEN,
        RECURRENT_INPUT,
        "next",
        "collector",
        "posterior",
        "prior",
        "latent",
        "kl",
        "embedding",
        "prediction",
        "loc",
        "scale",
        "action_log_prob",
        "curiosity",
        "total_reward",
        "step_count",
        "index",
    }
)


# ---------------------------------------------------------------------------------------------- key helpers
def as_tuple(key: NestedKey) -> tuple[str, ...]:
    """A nested key as a flat tuple: ``"reward"`` -> ``("reward",)``, ``("next", ("kl", "vision"))`` ->
    ``("next", "kl", "vision")``."""
    key = unravel_key(key)
    return (key,) if isinstance(key, str) else tuple(key)


def next_key(key: NestedKey) -> NestedKey:
    """The key under ``"next"``: ``"reward"`` -> ``("next", "reward")``."""
    return ("next", *as_tuple(key))


def require(tensordict: TensorDictBase, key: NestedKey, owner: str, what: str | None = None) -> torch.Tensor:
    """``tensordict[key]``, or a :class:`KeyError` that names the owner, the key (and what it holds) and the
    entries that are there."""
    value = tensordict.get(key, default=None)
    if value is None:
        detail = f" ({what})" if what else ""
        raise KeyError(
            f"{owner}: the input tensordict has no entry {key!r}{detail} (keys: {list(tensordict.keys(True))})."
        )
    return value


def find_mask(tensordict: TensorDictBase, candidates: tuple[NestedKey, ...]) -> tuple[NestedKey, torch.Tensor] | None:
    """The first padding mask among ``candidates`` (a loss's mask keys, e.g. :data:`MASK`) that ``tensordict``
    holds, as ``(key, mask)``; ``None`` when it holds none (every step is valid)."""
    for key in candidates:
        mask = tensordict.get(key, default=None)
        if mask is not None:
            return key, mask
    return None
