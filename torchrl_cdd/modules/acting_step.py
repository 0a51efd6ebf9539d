"""The lean acting step: the acting policy's arithmetic for one robot, without the per-module TensorDict traffic.

:func:`~torchrl_cdd.modules.policy.make_acting_policy` chains ten TensorDict modules (five encoders, the VRNN
cell, the actor's network and distribution, a copy); at one step of one robot each moves a few hundred numbers,
so the step's time is mostly module calls, TensorDict reads and writes and input checks. :class:`LeanActingStep`
computes the same step as one function of tensors, on the same parameters (nothing is copied: an update of the
world model or the actor is seen at the next step):

1. the encoders of the model's modality table (eval mode: BatchNorm with its running statistics, no dropout; paper
   Tables S2-S7): the paper's vision, vector and voice encoders as plain arithmetic, any other encoder called as
   it is;
2. the VRNN cell's posterior, sample and GRU step (paper Algorithm 1, part one), drawing its noise in the cell's
   order, so that a seed gives the same actions;
3. the actor's tanh-normal sample and log-probability (its own distribution class, so both fidelity modes score
   actions as the actor does).

It reads o_t (``vision`` ... ``feedback``), ``belief``, ``prev_action`` and ``is_init``, and writes what a
collector needs: ``hidden`` (h_t), ``loc``, ``scale``, ``action``, ``action_log_prob``, ``("next", "belief")`` and
``("next", "prev_action")``. The full policy's per-modality posteriors and latents are not written: the replay
drops them anyway (training recomputes them), and ``play`` and the analyses use the full policy.

``compile=True`` runs the step under ``torch.compile`` (inductor, with ``fallback_random`` so that it draws the
same random numbers as the eager step; the same actions to float rounding).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, TensorDictModuleBase
from torch import nn
from torch.profiler import record_function
from torchrl.envs.transforms import TensorDictPrimer
from torchrl.envs.utils import exploration_type

from torchrl_cdd import keys
from torchrl_cdd.modules.actor_critic import ACTOR_LOC, ACTOR_SCALE, ActorNetwork
from torchrl_cdd.modules.encoders import VectorEncoder, VisionEncoder, VoiceEncoder
from torchrl_cdd.modules.policy import VRNNCell
from torchrl_cdd.modules.world_model import CDDWorldModel

__all__ = ["LeanActingStep", "ACTION_LOG_PROB"]

#: Where the actor writes log π(a_t | h_t) (tensordict 0.14's default log-prob key of a ProbabilisticActor).
ACTION_LOG_PROB = "action_log_prob"


def _linear_prelu(x: torch.Tensor, linear: nn.Linear, prelu: nn.PReLU) -> torch.Tensor:
    return F.prelu(F.linear(x, linear.weight, linear.bias), prelu.weight)


def _batch_norm(x: torch.Tensor, bn: nn.BatchNorm1d) -> torch.Tensor:
    return F.batch_norm(x, bn.running_mean, bn.running_var, bn.weight, bn.bias, False, 0.0, bn.eps)


def _voice(encoder: VoiceEncoder, tokens: torch.Tensor) -> torch.Tensor:
    """The voice encoder on ``[1, 3]`` token ids (eval mode), as :class:`VoiceEncoder` computes it."""
    emb_prelu, _, token_linear, token_prelu = encoder.token_net
    x = F.prelu(F.embedding(tokens, encoder.embedding.weight), emb_prelu.weight)
    x = _linear_prelu(x, token_linear, token_prelu)
    h = x.new_zeros(x.shape[0], encoder.gru.hidden_size)
    for i in range(x.shape[1]):
        h = torch.gru_cell(
            x[:, i], h, encoder.gru.weight_ih, encoder.gru.weight_hh, encoder.gru.bias_ih, encoder.gru.bias_hh
        )
    head_prelu, head_linear = encoder.head
    return F.linear(F.prelu(h, head_prelu.weight), head_linear.weight, head_linear.bias)


def _encode_one(encoder: nn.Module, observation: torch.Tensor) -> torch.Tensor:
    """One modality's encoding of one observation (eval mode), ``[1, e_m]``: the paper's encoders as the functions
    they compute, any other encoder (a modality added to the table) called on a batch of one."""
    if isinstance(encoder, VisionEncoder):
        return _linear_prelu(observation.reshape(1, -1) * 2.0 - 1.0, encoder.net[0], encoder.net[1])
    if isinstance(encoder, VectorEncoder):
        linear, bn, prelu = encoder.net
        return F.prelu(_batch_norm(F.linear(observation.reshape(1, -1), linear.weight, linear.bias), bn), prelu.weight)
    if isinstance(encoder, VoiceEncoder):
        return _voice(encoder, observation.reshape(1, -1))
    return encoder(observation.unsqueeze(0))


class LeanActingStep(TensorDictModuleBase):
    """The acting policy for one robot and one step (module docstring); a collector's policy.

    Args:
        world_model: the agent's world model (its encoders and VRNN; shared, not copied).
        actor: the agent's ``ProbabilisticActor`` (:func:`~torchrl_cdd.modules.make_actor`); its network and
            distribution class are used.
        compile: run the step under ``torch.compile``.

    Use it as :func:`~torchrl_cdd.modules.make_acting_policy`'s policy, e.g.
    ``Collector(env, LeanActingStep(world_model, actor), auto_register_policy_transforms=True)``; it takes an
    unbatched tensordict (one environment). Like the full policy it refuses to run while the world model is in
    training mode.
    """

    def __init__(self, world_model: CDDWorldModel, actor: nn.Module, *, compile: bool = False) -> None:
        super().__init__()
        if world_model.vrnn.agent_voice:
            raise ValueError("LeanActingStep does not implement the agent-voice layout (agent_voice=True)")
        networks = [m for m in actor.modules() if isinstance(m, ActorNetwork)]
        dists = [m for m in actor.modules() if hasattr(m, "distribution_class")]
        if len(networks) != 1 or len(dists) != 1:
            raise TypeError("actor must be make_actor()'s ProbabilisticActor (one ActorNetwork, one distribution)")
        self.world_model = world_model
        self.actor_network = networks[0]
        self.distribution_class = dists[0].distribution_class
        self.distribution_kwargs = dict(dists[0].distribution_kwargs)
        #: what the actor does outside an exploration context (the collector sets ``RANDOM``)
        self.default_interaction_type = dists[0].default_interaction_type
        self._cell = VRNNCell(world_model.vrnn)  # its primers
        self.in_keys = list(world_model.modalities) + [keys.BELIEF, keys.PREV_ACTION, keys.IS_INIT]
        #: the float observations, whose values each step checks (the voices' token ids are checked by their shape)
        self._sense_names = [m for m, (_, kind) in world_model.observation_shapes.items() if kind == "float"]
        self.out_keys = [
            keys.HIDDEN,
            ACTOR_LOC,
            ACTOR_SCALE,
            keys.ACTION,
            ACTION_LOG_PROB,
            ("next", keys.BELIEF),
            ("next", keys.PREV_ACTION),
        ]
        self._mode_layers = [
            m for m in world_model.modules() if isinstance(m, (nn.modules.batchnorm._BatchNorm, nn.Dropout))
        ]
        self._step = torch.compile(self._arithmetic, options={"fallback_random": True}) if compile else self._arithmetic
        self.eval()

    def make_tensordict_primer(self) -> TensorDictPrimer:
        """Zeros for ``belief`` and ``prev_action`` at every reset (:meth:`VRNNCell.make_tensordict_primer`)."""
        return self._cell.make_tensordict_primer()

    # ------------------------------------------------------------------------------------------------ the step
    def _encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        out = {}
        for m, encoder in self.world_model.encoders.items():
            out[m] = _encode_one(encoder, obs[m]).reshape(-1)
        return out

    def _arithmetic(
        self,
        obs: dict[str, torch.Tensor],
        belief: torch.Tensor,
        prev_action: torch.Tensor,
        keep: torch.Tensor,
        sample: bool,
    ) -> tuple[torch.Tensor, ...]:
        vrnn = self.world_model.vrnn
        emb = self._encode(obs)
        belief = belief * keep
        prev_action = prev_action * keep
        extra = _linear_prelu(prev_action, vrnn.action_encoder.net[0], vrnn.action_encoder.net[1])
        pre = vrnn.posterior_condition(torch.cat([belief, extra], dim=-1)) + vrnn.embedding_term(emb)
        d = vrnn.state_latent
        loc = torch.tanh(pre[..., :d])
        scale = F.softplus(pre[..., d:]).clamp(vrnn.scale_min, vrnn.scale_max)
        noise = {
            m: torch.randn(vrnn.latent_sizes[m], dtype=belief.dtype, device=belief.device) for m in vrnn.core_order
        }
        latent = loc + scale * torch.cat([noise[m] for m in vrnn.state_modalities], dim=-1)
        fixed_z = []
        for m in vrnn.fixed_modalities:
            fixed_loc, fixed_scale = vrnn.fixed_posterior_params(m, emb[m])
            fixed_z.append(fixed_loc + fixed_scale * noise[m])
        core = vrnn.core
        hidden = torch.gru_cell(
            vrnn.core_input(latent, fixed_z).reshape(1, -1),
            belief.reshape(1, -1),
            core.weight_ih,
            core.weight_hh,
            core.bias_ih,
            core.bias_hh,
        ).reshape(-1)
        a_loc, a_scale = self.actor_network(hidden)
        dist = self.distribution_class(a_loc, a_scale, **self.distribution_kwargs)
        action = dist.rsample() if sample else dist.deterministic_sample
        return hidden, a_loc, a_scale, action, dist.log_prob(action)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if tensordict.batch_dims != 0:
            raise ValueError(
                f"LeanActingStep acts for one environment (batch size []), got batch size {tuple(tensordict.shape)};"
                " use make_acting_policy's policy for batched environments"
            )
        if any(layer.training for layer in self._mode_layers):
            raise RuntimeError(
                "the acting policy must run in eval mode (BatchNorm uses running statistics while acting, "
                "reference_code.rst §4.7); call world_model.eval() after the update"
            )
        obs = {m: tensordict.get(m) for m in self.world_model.modalities}
        for m, (shape, kind) in self.world_model.observation_shapes.items():
            value = obs[m]
            if tuple(value.shape) != tuple(shape) or value.is_floating_point() != (kind == "float"):
                raise ValueError(
                    f"LeanActingStep: {m!r} must be a {kind} tensor of shape {tuple(shape)}, got shape "
                    f"{tuple(value.shape)} and dtype {value.dtype}"
                )
        senses = torch.cat([obs[m].reshape(-1) for m in self._sense_names])
        if not bool(torch.isfinite(senses).all()):
            bad = [m for m in self._sense_names if not bool(torch.isfinite(obs[m]).all())]
            raise ValueError(f"LeanActingStep: {', '.join(bad)} holds NaN or infinite values")
        belief = tensordict.get(keys.BELIEF)
        prev_action = tensordict.get(keys.PREV_ACTION)
        is_init = tensordict.get(keys.IS_INIT, None)
        keep = (~is_init.reshape(1).bool()).to(belief.dtype) if is_init is not None else belief.new_ones(1)
        mode = exploration_type() or self.default_interaction_type
        if mode not in (InteractionType.RANDOM, InteractionType.DETERMINISTIC):
            raise ValueError(f"LeanActingStep samples (RANDOM) or acts deterministically, not {mode}")
        sample = mode is InteractionType.RANDOM
        with record_function("cdd/policy"):
            hidden, a_loc, a_scale, action, log_prob = self._step(obs, belief, prev_action, keep, sample)
        for key, value in zip(self.out_keys[:5], (hidden, a_loc, a_scale, action, log_prob), strict=True):
            tensordict.set(key, value)
        tensordict.set(("next", keys.BELIEF), hidden)
        tensordict.set(("next", keys.PREV_ACTION), action.clone())
        return tensordict
