"""The acting policy for TorchRL collectors: encoders → VRNN cell → actor, with primers (docs/keys.rst).

One env step t (batch ``[]`` or ``[N]``):

1. the encoders read o_t (``vision`` ... ``feedback``) and write ``("embedding", m)``;
2. the :class:`VRNNCell` reads the embeddings, ``belief`` (h_{t-1}), ``prev_action`` (a_{t-1}) and ``is_init``
   (both are taken as zero where it is set), and writes ``("posterior", m, "loc" | "scale")``, ``("latent", m)``,
   ``hidden`` (h_t) and ``("next", "belief")`` (= h_t);
3. the actor reads ``hidden`` and writes ``loc``, ``scale``, ``action`` (a_t) and ``action_log_prob``;
4. a copy writes ``("next", "prev_action")`` (= a_t).

``belief`` and ``prev_action`` are primed with zeros by the ``TensorDictPrimer`` that
:meth:`VRNNCell.make_tensordict_primer` returns; ``Collector(..., auto_register_policy_transforms=True)`` finds it
(and adds an ``InitTracker`` for ``is_init``), as does :func:`torchrl.modules.utils.get_env_transforms_from_module`.

The policy acts in eval mode (reference_code.rst §4.7: BatchNorm uses its running statistics and dropout is off while
acting): :func:`make_acting_policy` puts it in eval mode, and calling it while the shared encoders are in training
mode raises. Call ``world_model.train()`` before an update and ``world_model.eval()`` (or ``policy.eval()``) after.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torch import nn
from torch.profiler import record_function
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import TensorDictPrimer

from torchrl_cdd import keys
from torchrl_cdd.modules._utils import DirectTensorDictModule
from torchrl_cdd.modules.vrnn import VRNN
from torchrl_cdd.modules.world_model import CDDWorldModel

__all__ = ["VRNNCell", "CDDActingPolicy", "make_acting_policy"]


class VRNNCell(TensorDictModuleBase):
    """One VRNN step as a TensorDictModule (the acting cell; reference_code.rst §3.2, paper Algorithm 1 part one).

    Args:
        vrnn: the world model's :class:`~torchrl_cdd.modules.vrnn.VRNN` (shared parameters).
    """

    def __init__(self, vrnn: VRNN) -> None:
        super().__init__()
        self.vrnn = vrnn
        names = vrnn.modalities
        self.in_keys = [keys.embedding(m) for m in names] + [keys.BELIEF, keys.PREV_ACTION, keys.IS_INIT]
        self.out_keys = (
            [keys.posterior(m, p) for m in names for p in ("loc", "scale")]
            + [keys.latent(m) for m in names]
            + [keys.HIDDEN, ("next", keys.BELIEF)]
        )

    def make_tensordict_primer(self) -> TensorDictPrimer:
        """Zeros for ``belief`` (h_{-1}) and ``prev_action`` (a_{-1}) at every reset (paper Algorithm 1)."""
        return TensorDictPrimer(
            Composite(
                {
                    keys.BELIEF: Unbounded(shape=(self.vrnn.hidden_size,)),
                    keys.PREV_ACTION: Unbounded(shape=(self.vrnn.action_size,)),
                }
            ),
            default_value=0.0,
            expand_specs=True,
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        for key in (keys.BELIEF, keys.PREV_ACTION):
            if key not in tensordict:
                raise KeyError(
                    f"VRNNCell: {key!r} is missing; register the policy's primers, e.g. "
                    "Collector(..., auto_register_policy_transforms=True) or "
                    "TransformedEnv(env, get_env_transforms_from_module(policy))"
                )
        embeddings = {m: tensordict.get(keys.embedding(m)) for m in self.vrnn.modalities}
        out = self.vrnn.step(
            tensordict.get(keys.BELIEF),
            tensordict.get(keys.PREV_ACTION),
            embeddings,
            is_init=tensordict.get(keys.IS_INIT, None),
        )
        for key in self.out_keys[:-1]:
            tensordict.set(key, out[key])
        tensordict.set(("next", keys.BELIEF), out[keys.HIDDEN])
        return tensordict


class _Copy(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.clone()


class CDDActingPolicy(TensorDictSequential):
    """``TensorDictSequential(encoders, VRNN cell, actor, copy a_t → ("next", "prev_action"))``.

    Built by :func:`make_acting_policy`. It refuses to run while any of its BatchNorm or Dropout layers (the shared
    encoders') is in training mode, since acting uses BatchNorm's running statistics (reference_code.rst §4.7).
    """

    def __init__(self, *modules: TensorDictModuleBase) -> None:
        super().__init__(*modules)
        # layers whose behaviour differs between train and eval (BatchNorm, Dropout), checked at each call
        self._mode_layers = [m for m in self.modules() if isinstance(m, (nn.modules.batchnorm._BatchNorm, nn.Dropout))]

    def forward(self, tensordict: TensorDictBase, *args, **kwargs) -> TensorDictBase:
        if any(layer.training for layer in self._mode_layers):
            raise RuntimeError(
                "the acting policy must run in eval mode (BatchNorm uses running statistics while acting, "
                "reference_code.rst §4.7); call policy.eval() (or world_model.eval()) after the update"
            )
        with record_function("cdd/policy"):  # a torch.profiler label (benchmarks/epoch_profile.py)
            return super().forward(tensordict, *args, **kwargs)


def make_acting_policy(world_model: CDDWorldModel, actor: TensorDictModuleBase) -> CDDActingPolicy:
    """The acting policy that shares ``world_model``'s encoders and VRNN and ``actor`` (docs/keys.rst).

    The returned policy is in eval mode. Use it with ``Collector(env, policy, auto_register_policy_transforms=True)``.
    """
    encoders = [
        DirectTensorDictModule(world_model.encoders[m], in_keys=[m], out_keys=[keys.embedding(m)])
        for m in world_model.modalities
    ]
    copy = DirectTensorDictModule(_Copy(), in_keys=[keys.ACTION], out_keys=[("next", keys.PREV_ACTION)])
    return CDDActingPolicy(*encoders, VRNNCell(world_model.vrnn), actor, copy).eval()
