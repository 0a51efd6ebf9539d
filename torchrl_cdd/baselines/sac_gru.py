"""The paper's SAC-GRU baseline: TorchRL's stock SAC with a recurrent actor and recurrent critics, no world model.

Paper Supplementary "Experiment 1" (baseline paragraphs): "a conventional baseline architecture based on the Soft
Actor-Critic (SAC) algorithm, in which both the actor and critic networks are equipped with GRU recurrent layers",
with 2,874,013 learning parameters at its best setting, trained with the proposed model's entropy settings and no
curiosity. reference_code.rst §3.6 (last bullet): the reference's ``--lstm`` agent has a recurrent actor and critics with
their own encoders and a GRU-style core over [vision 128, touch 20, proprioception 4, voices 256 each, action 8],
``pvrnn_mtrnn_size 384``, and neither a forward model nor curiosity.

Architecture (the defaults give 2,958,390 trainable parameters, +2.9 % of the paper's 2,874,013;
:func:`sac_gru_parameter_counts`):

* **Two recurrent encoders** (:class:`RecurrentEncoder`), one for the actor and one for the critics. Each has its
  own per-modality encoders, the same layers as the world model's (:mod:`torchrl_cdd.modules.encoders`: vision
  1024 → 128, touch 16 → 20, proprioception 4 → 4, command and feedback voices → 256 each), an encoder of the
  previous action (4 → 8), and a GRU (:class:`torchrl.modules.GRUModule`, 672 → 384):
  h_t = GRU([enc(o_t), enc(a_{t-1})], h_{t-1}), h_{-1} = 0 at every episode start.
* **Actor**: the world model agent's tanh-normal head (:func:`~torchrl_cdd.modules.make_actor`) on the actor's h_t
  (``hidden``): 384 → 64 → 64 → (μ, σ) over the 4 action dimensions.
* **Twin critics**: the agent's Q head (:func:`~torchrl_cdd.modules.make_critic`) on the critics' h^Q_t
  (``critic_hidden``) and its own encoding of a_t: [h^Q_t, enc(a_t)] (392) → 64 → 64 → 1, twice (TorchRL's
  ``num_qvalue_nets=2``), with target copies.
* **Loss**: TorchRL's stock :class:`~torchrl.objectives.SACLoss` on those keys (SAC v2, learned α, target entropy
  4 × −1.5 for the summed log-prob, MSE critic loss, TD(0) with γ = 0.9), and :class:`~torchrl.objectives.SoftUpdate`
  with τ = 0.1.

Design, and how it differs from the reference (both documented in ``docs/reproducing.rst``):

* The critics' recurrent state summarises the history o_0..o_t, a_0..a_{t-1} and the evaluated action enters only
  the Q head, so Q(h^Q_t, a) can be evaluated for the replayed a_t, the actor's resampled a and the target's a'
  from one recurrent pass. The reference feeds a_t into its critics' recurrent core instead.
* The two critics share one recurrent encoder (trained by the critic loss only) and have separate Q heads; the
  reference gives every network its own encoders and core. With one encoder per critic the count at the reference's
  384 would be 4.4 M, far from the paper's 2.87 M; the shared critic encoder at 384 lands at 2.96 M.
* The encoders run outside the loss, once per update over every episode of the batch from a zero state (recurrent
  mode over each row from t = 0, the whole episode being replayed; reference_code.rst §4.1), and write ``hidden`` /
  ``critic_hidden`` with gradients and ``("next", "hidden")`` / ``("next", "critic_hidden")`` detached (the TD
  target is not differentiated). :class:`~torchrl_cdd.baselines.SACGRUOptimizationStepper` then back-propagates
  the critic loss into the critic encoder and heads only, and the actor and α losses into the actor encoder, the
  actor head and α only (``Tensor.backward(inputs=...)``), so no loss trains another network's encoder; the target
  critics are copies of the Q heads (the bootstrap h^Q_{t+1} comes from the online critic encoder).
* The stock loss has no action prior (the reference's ``normal_alpha`` = 0.05 term of the proposed model's actor
  loss) and no robot voice, as in the proposed model here.

Acting (:func:`make_sac_gru_acting_policy`): encoders → GRU step → actor → a copy of a_t to ``("next",
"prev_action")``. Primers for ``belief`` (the GRU state, ``[1, 384]``) and ``prev_action`` (zeros) come from the
GRUModule and :class:`RecurrentInput`, so ``Collector(..., auto_register_policy_transforms=True)`` and
:func:`torchrl.modules.utils.get_env_transforms_from_module` find them, together with the ``InitTracker`` whose
``is_init`` resets the GRU state at every episode start.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import TensorDictPrimer
from torchrl.modules import GRUModule, ProbabilisticActor, ValueOperator, set_recurrent_mode
from torchrl.objectives import SACLoss, SoftUpdate

from torchrl_cdd import keys
from torchrl_cdd.fidelity import Fidelity, FidelityFlags, fidelity_flags
from torchrl_cdd.modules import (
    ActionEncoder,
    CDDActingPolicy,
    make_actor,
    make_critic,
)
from torchrl_cdd.modules._utils import DirectTensorDictModule, check_episode_batch
from torchrl_cdd.modules.encoders import DROPOUT
from torchrl_cdd.modules.modalities import PAPER_MODALITIES, make_observation_encoders
from torchrl_cdd.modules.sizes import WorldModelSizes
from torchrl_cdd.modules.world_model import observation_shapes
from torchrl_cdd.optimization import make_adam
from torchrl_cdd.tensor_ops import gather_valid, scatter_valid

__all__ = [
    "HIDDEN_SIZE",
    "RecurrentEncoder",
    "RecurrentInput",
    "SACGRUAgent",
    "SACGRULosses",
    "make_sac_gru_agent",
    "make_sac_gru_acting_policy",
    "make_sac_gru_losses",
    "make_sac_gru_optimizers",
    "sac_gru_parameter_counts",
]

#: The GRU width: the reference's ``pvrnn_mtrnn_size 384`` for its baseline (reference_code.rst §3.6).
HIDDEN_SIZE = 384


class RecurrentEncoder(TensorDictModuleBase):
    """Per-modality encoders, an encoder of the previous action and a GRU: h_t = GRU([enc(o_t), enc(a_{t-1})], h_{t-1}).

    Called on a ``[B, T]`` batch of whole episodes (the collector's padded layout, mask at ``("collector", "mask")``,
    every row starting at an episode start) it builds the T + 1 frames as the world model does (frame 0 = the root
    observation at t = 0 with ``prev_action[:, 0]`` (zero), frame t + 1 = ``("next", m)`` at t with ``action[:, t]``),
    encodes the valid frames only (BatchNorm sees real data), runs the GRU over each row from a zero state
    (:class:`~torchrl.modules.GRUModule` in recurrent mode) and writes ``hidden_key`` = h_t (frames 0..T-1, with
    gradients) and ``("next", hidden_key)`` = h_{t+1} (frames 1..T, detached); zeros at padded frames.

    For acting, :class:`RecurrentInput` (the encoders) and :attr:`gru` (in its default single-step mode) run one step.

    Args:
        sizes: the senses and their encoders, the world model's (:class:`~torchrl_cdd.modules.sizes.WorldModelSizes`,
            reference_code.rst §3.1), with the baseline's GRU width as ``hidden_size`` (384, :data:`HIDDEN_SIZE`);
            the latent sizes do not apply.
        dropout: dropout probability of the vision and voice encoders (0.001).
        hidden_key: where h_t goes (``"hidden"`` for the actor, ``"critic_hidden"`` for the critics).
    """

    def __init__(
        self,
        sizes: WorldModelSizes = WorldModelSizes(hidden_size=HIDDEN_SIZE),
        *,
        dropout: float = DROPOUT,
        hidden_key: NestedKey = keys.HIDDEN,
    ) -> None:
        super().__init__()
        self.sizes = sizes
        self.hidden_size = sizes.hidden_size
        self.action_size = sizes.action_size
        self.hidden_key = hidden_key
        self.observation_shapes = observation_shapes(sizes)
        self.encoders = make_observation_encoders(sizes, dropout=dropout)
        self.action_encoder = ActionEncoder(
            in_features=sizes.action_size, out_features=sizes.action_embedding, name=keys.PREV_ACTION
        )
        # every modality's encoding and the action's, concatenated
        self.input_size = sum(m.embedding_size(sizes) for m in PAPER_MODALITIES) + sizes.action_embedding
        self.gru = GRUModule(
            input_size=self.input_size,
            hidden_size=sizes.hidden_size,
            in_keys=[keys.RECURRENT_INPUT, keys.BELIEF, keys.IS_INIT],
            out_keys=[hidden_key, ("next", keys.BELIEF)],
        )
        self.in_keys = (
            list(keys.MODALITIES)
            + [("next", m) for m in keys.MODALITIES]
            + [keys.PREV_ACTION, keys.ACTION, keys.IS_INIT, keys.MASK]
        )
        self.out_keys = [hidden_key, ("next", hidden_key)]

    # ------------------------------------------------------------------------------------------------------ steps
    def features(self, observations: Mapping[str, torch.Tensor], prev_action: torch.Tensor) -> torch.Tensor:
        """[enc_m(o_m) for every modality, enc(a_{t-1})] over any leading batch shape."""
        parts = [self.encoders[m](observations[m]) for m in keys.MODALITIES]
        parts.append(self.action_encoder(prev_action))
        return torch.cat(parts, dim=-1)

    # --------------------------------------------------------------------------------------------------- episodes
    def _check_inputs(self, td: TensorDictBase) -> tuple[int, int]:
        return check_episode_batch(
            td, owner=type(self).__name__, observation_shapes=self.observation_shapes, action_size=self.action_size
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Run over the ``[B, T]`` episodes and write ``hidden_key`` and ``("next", hidden_key)`` into them."""
        b, t = self._check_inputs(tensordict)
        td = tensordict
        device = td.get(keys.ACTION).device
        mask = td.get(keys.MASK, None)
        mask = torch.ones(b, t, dtype=torch.bool, device=device) if mask is None else mask.reshape(b, t).bool()
        is_init = td.get(keys.IS_INIT, None)
        if is_init is not None:
            is_init = is_init.reshape(b, t).bool()
            if bool((is_init[:, 1:] & mask[:, 1:]).any()):
                raise ValueError(
                    f"{type(self).__name__} expects one episode per row (rows starting at an episode start), but "
                    "'is_init' is set at a valid step t > 0"
                )
        frame_valid = torch.cat([mask[:, :1], mask], dim=1)  # frame t + 1 is valid where step t is
        index = None if bool(frame_valid.all()) else frame_valid.reshape(-1).nonzero().squeeze(1)

        def frames(key: str) -> torch.Tensor:
            return torch.cat([td.get(key)[:, :1], td.get(("next", key))], dim=1)

        observations = {m: gather_valid(frames(m), index) for m in keys.MODALITIES}
        prev_actions = torch.cat([td.get(keys.PREV_ACTION)[:, :1], td.get(keys.ACTION)], dim=1)
        features = scatter_valid(self.features(observations, gather_valid(prev_actions, index)), index, (b, t + 1))
        frame_init = torch.zeros(b, t + 1, 1, dtype=torch.bool, device=features.device)
        frame_init[:, 0] = True
        scratch = TensorDict({keys.RECURRENT_INPUT: features, keys.IS_INIT: frame_init}, [b, t + 1])
        with set_recurrent_mode(True):
            hidden = self.gru(scratch).get(self.hidden_key)
        hidden = torch.where(frame_valid.unsqueeze(-1), hidden, torch.zeros_like(hidden))
        td.set(self.hidden_key, hidden[:, :t])
        next_key = ("next", self.hidden_key) if isinstance(self.hidden_key, str) else ("next", *self.hidden_key)
        td.set(next_key, hidden[:, 1:].detach())
        return td


class RecurrentInput(TensorDictModuleBase):
    """One acting step's GRU input: reads o_t (``vision`` ... ``feedback``) and ``prev_action`` (a_{t-1}) and writes
    ``recurrent_input`` = [enc(o_t), enc(a_{t-1})] with ``encoder``'s weights.

    Its :meth:`make_tensordict_primer` primes ``prev_action`` with zeros at every reset (the GRU state ``belief`` is
    primed by the :class:`~torchrl.modules.GRUModule`).
    """

    def __init__(self, encoder: RecurrentEncoder) -> None:
        super().__init__()
        self.encoder = encoder
        self.in_keys = list(keys.MODALITIES) + [keys.PREV_ACTION]
        self.out_keys = [keys.RECURRENT_INPUT]

    def make_tensordict_primer(self) -> TensorDictPrimer:
        return TensorDictPrimer(
            Composite({keys.PREV_ACTION: Unbounded(shape=(self.encoder.action_size,))}),
            default_value=0.0,
            expand_specs=True,
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if keys.PREV_ACTION not in tensordict:
            raise KeyError(
                f"RecurrentInput: {keys.PREV_ACTION!r} is missing; register the policy's primers, e.g. "
                "Collector(..., auto_register_policy_transforms=True) or "
                "TransformedEnv(env, get_env_transforms_from_module(policy))"
            )
        observations = {m: tensordict.get(m) for m in keys.MODALITIES}
        tensordict.set(keys.RECURRENT_INPUT, self.encoder.features(observations, tensordict.get(keys.PREV_ACTION)))
        return tensordict


class _Copy(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.clone()


def make_sac_gru_acting_policy(actor_encoder: RecurrentEncoder, actor: TensorDictModuleBase) -> CDDActingPolicy:
    """encoders → GRU step → actor → ``("next", "prev_action")`` = a_t, sharing ``actor_encoder``'s and ``actor``'s
    weights; in eval mode, and refusing to run while the encoders are in training mode (like the agent's policy)."""
    copy = DirectTensorDictModule(_Copy(), in_keys=[keys.ACTION], out_keys=[("next", keys.PREV_ACTION)])
    return CDDActingPolicy(RecurrentInput(actor_encoder), actor_encoder.gru, actor, copy).eval()


# ============================================================================================== agent and losses
@dataclass
class SACGRUAgent:
    """The baseline's networks: the actor's and the critics' recurrent encoders, the actor and Q heads, and the
    acting policy that shares the actor's weights."""

    actor_encoder: RecurrentEncoder
    critic_encoder: RecurrentEncoder
    actor: ProbabilisticActor
    critics: tuple[ValueOperator, ...]
    policy: CDDActingPolicy

    @property
    def critic(self) -> ValueOperator:
        """The first Q head (the functional template of the twin heads in the SAC loss)."""
        return self.critics[0]

    @property
    def encoders(self) -> tuple[RecurrentEncoder, RecurrentEncoder]:
        return self.actor_encoder, self.critic_encoder

    def to(self, device: torch.device | str) -> SACGRUAgent:
        for m in (self.actor_encoder, self.critic_encoder, self.actor, *self.critics, self.policy):
            m.to(device)
        return self


def make_sac_gru_agent(
    *,
    hidden_size: int = HIDDEN_SIZE,
    width: int = 64,
    fidelity: Fidelity | FidelityFlags = "reference",
    device: torch.device | str = "cpu",
) -> SACGRUAgent:
    """The SAC-GRU baseline (paper Supplementary "Experiment 1"; reference_code.rst §3.6) at its default sizes.

    Args:
        hidden_size: the GRU width of both recurrent encoders (384, the reference's).
        width: the hidden layers of the actor and Q heads (64, as the proposed model's).
        fidelity: the actor's tanh density (:func:`~torchrl_cdd.modules.make_actor`). The two Q heads are built
            one by one, each with its own Xavier-normal draw on its own fan-in (their input holds no voice, which
            in the reference's baseline enters the recurrent core instead).
        device: where the networks live.
    """
    sizes = WorldModelSizes(hidden_size=hidden_size)
    actor_encoder = RecurrentEncoder(sizes, hidden_key=keys.HIDDEN)
    critic_encoder = RecurrentEncoder(sizes, hidden_key=keys.CRITIC_HIDDEN)
    actor = make_actor(hidden_size=hidden_size, width=width, in_key=keys.HIDDEN, fidelity=fidelity)
    # no silent voice in the baseline's Q heads: Xavier-normal on their own fan-in in either fidelity
    own_fan_in = fidelity_flags(fidelity, silent_voice_init=False)
    critics = tuple(
        make_critic(hidden_size=hidden_size, width=width, in_key=keys.CRITIC_HIDDEN, fidelity=own_fan_in)
        for _ in range(2)
    )
    for m in (actor_encoder, critic_encoder):
        m.eval()
    policy = make_sac_gru_acting_policy(actor_encoder, actor)
    return SACGRUAgent(actor_encoder, critic_encoder, actor, critics, policy).to(device)


@dataclass
class SACGRULosses:
    """TorchRL's stock SAC loss on the baseline's keys and its critics' target updater."""

    sac: SACLoss
    target_updater: SoftUpdate


def make_sac_gru_losses(
    agent: SACGRUAgent,
    *,
    gamma: float = 0.9,
    tau: float = 0.1,
    target_entropy_per_dim: float = -1.5,
    alpha_init: float = 1.0,
    fidelity: Fidelity | FidelityFlags = "reference",
) -> SACGRULosses:
    """Stock :class:`~torchrl.objectives.SACLoss` (twin critics, learned α, MSE critic loss, TD(0)) and SoftUpdate.

    The entropy settings are the proposed model's (paper: "We applied the same hyperparameters for entropy"): α
    starts at 1 and is learned towards a target entropy of ``action_dim * target_entropy_per_dim`` = −6 for the
    summed log-prob (the reference's −1.5 for a per-dimension mean, reference_code.rst §4.6, quirk #2); γ = 0.9 and τ = 0.1
    (reference_code.rst §4.4).

    ``fidelity="reference"`` multiplies the critic target by (1 − done), stopping at the 30-step limit too, as the
    reference does (reference_code.rst §4.4); ``"improved"`` bootstraps through the time limit (``truncated``).
    """
    fidelity = fidelity_flags(fidelity)
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"tau must be in (0, 1], got {tau}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    if isinstance(alpha_init, bool) or not alpha_init > 0:
        raise ValueError(f"alpha_init must be positive, got {alpha_init!r}")
    action_size = agent.actor_encoder.action_size
    sac = SACLoss(
        agent.actor,
        list(agent.critics),
        num_qvalue_nets=len(agent.critics),
        loss_function="l2",
        alpha_init=alpha_init,
        target_entropy=action_size * target_entropy_per_dim,
    )
    if fidelity.done_at_time_limit:
        sac.set_keys(terminated=keys.DONE)
    sac.make_value_estimator(gamma=gamma)
    return SACGRULosses(sac, SoftUpdate(sac, tau=tau))


def make_sac_gru_optimizers(
    agent: SACGRUAgent,
    losses: SACGRULosses,
    *,
    lr: float = 3e-4,
    weight_decay: float = 1e-5,
    alpha_lr: float | None = None,
) -> dict[str, torch.optim.Optimizer]:
    """Adam (lr 3e-4, weight decay 1e-5; reference_code.rst §4.7) for the critics (their recurrent encoder and the twin Q
    heads), the actor (its recurrent encoder and head) and α (:func:`~torchrl_cdd.optimization.make_adam`); α's
    learning rate is ``alpha_lr`` where given."""
    groups = parameter_groups(agent, losses)
    rates = {name: lr for name in groups} | ({"alpha": alpha_lr} if alpha_lr is not None else {})
    return {name: make_adam(params, lr=rates[name], weight_decay=weight_decay) for name, params in groups.items()}


def parameter_groups(agent: SACGRUAgent, losses: SACGRULosses) -> dict[str, list[torch.Tensor]]:
    """The trainable tensors of each optimiser: ``critic``, ``actor`` and ``alpha``."""
    sac = losses.sac
    return {
        "critic": list(agent.critic_encoder.parameters()) + list(sac.qvalue_network_params.values(True, True)),
        "actor": list(agent.actor_encoder.parameters()) + list(sac.actor_network_params.values(True, True)),
        "alpha": [sac.log_alpha],
    }


def sac_gru_parameter_counts(agent: SACGRUAgent, *, num_qvalue_nets: int = 2) -> dict[str, int]:
    """Trainable parameters per component and the ``"total"`` (target critics are copies and not counted).

    Keys: ``actor_encoder``, ``actor_encoder.<child>`` (``encoders.vision`` ..., ``action_encoder``, ``gru``),
    ``actor``, ``critic_encoder`` (and its children), ``critic_<i>`` (each Q head), ``total``.
    """

    def count(module: nn.Module) -> int:
        return sum(p.numel() for p in module.parameters() if p.requires_grad)

    out: dict[str, int] = {}
    for name, encoder in (("actor_encoder", agent.actor_encoder), ("critic_encoder", agent.critic_encoder)):
        out[name] = count(encoder)
        for m in keys.MODALITIES:
            out[f"{name}.encoders.{m}"] = count(encoder.encoders[m])
        out[f"{name}.action_encoder"] = count(encoder.action_encoder)
        out[f"{name}.gru"] = count(encoder.gru)
    out["actor"] = count(agent.actor)
    for i in range(num_qvalue_nets):
        out[f"critic_{i}"] = count(agent.critic)
    out["total"] = (
        out["actor_encoder"]
        + out["critic_encoder"]
        + out["actor"]
        + sum(out[f"critic_{i}"] for i in range(num_qvalue_nets))
    )
    return out
