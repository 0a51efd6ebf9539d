"""The tanh-normal actor π(a | h_t) and the critic Q(h_t, a_t) (reference_code.rst §3.4, §3.5; paper Eq. 4).

Both read the belief ``hidden`` = h_t (detached from the world model by the SAC loss, as in the reference).

Actor (:func:`make_actor`): Linear 256 → 64, PReLU, Linear 64 → 64, PReLU, then μ = Linear 64 → 4 and
σ = softplus(Linear 64 → 4) clamped to [e^-20, e^2]; a = tanh(μ + σ·ε). It is a TorchRL
:class:`~torchrl.modules.ProbabilisticActor` with a :class:`~torchrl.modules.TanhNormal`:

* it writes ``action`` and its log-probability under ``action_log_prob`` (the default key of tensordict 0.14 with
  ``composite_lp_aggregate() == False``, which is also ``SACLoss``'s default ``log_prob`` key);
* the log-probability is **summed** over the 4 action dimensions (a proper density). The reference takes the mean
  (reference_code.rst quirk #2), so a reference per-dimension target entropy H̄ corresponds to 4·H̄ here, e.g. the paper's
  −1.5 becomes −6;
* under ``set_exploration_type(ExplorationType.DETERMINISTIC)`` the action is tanh(μ) (evaluation).

Critic (:func:`make_critic`): its own action encoder Linear 4 → 8, PReLU; then [h_t, enc(a_t)] (264) → 64 PReLU →
64 PReLU → 1, as a :class:`~torchrl.modules.ValueOperator` writing ``state_action_value``. ``SACLoss`` makes the twin
copies (``num_qvalue_nets=2``) and their targets.
"""

from __future__ import annotations

import torch
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

from torchrl_cdd import keys
from torchrl_cdd.fidelity import Fidelity, FidelityFlags, fidelity_flags
from torchrl_cdd.language import SILENCE, VOICE_LENGTH
from torchrl_cdd.modules._utils import DirectTensorDictModule, check_features, xavier_init_, xavier_normal_blocks_
from torchrl_cdd.modules.distributions import ReferenceTanhNormal
from torchrl_cdd.modules.encoders import DROPOUT, ActionEncoder, VoiceEncoder
from torchrl_cdd.modules.vrnn import SCALE_MAX, SCALE_MIN

__all__ = ["ActorNetwork", "QNetwork", "make_actor", "make_critic", "ACTOR_LOC", "ACTOR_SCALE"]

#: Keys of the actor's distribution parameters (TorchRL's usual names for a ProbabilisticActor).
ACTOR_LOC = "loc"
ACTOR_SCALE = "scale"


class ActorNetwork(nn.Module):
    """h_t → (μ, σ) of the pre-tanh Gaussian (reference_code.rst §3.4).

    Args:
        hidden_size: belief size (256).
        action_size: action dimensions (4).
        width: hidden layer width (``hidden_size`` 64 of the reference).
        scale_min, scale_max: σ clamp (e^-20, e^2).
    """

    def __init__(
        self,
        *,
        hidden_size: int = 256,
        action_size: int = 4,
        width: int = 64,
        scale_min: float = SCALE_MIN,
        scale_max: float = SCALE_MAX,
    ) -> None:
        super().__init__()
        self.hidden_size = hidden_size
        self.scale_min = float(scale_min)
        self.scale_max = float(scale_max)
        self.body = nn.Sequential(nn.Linear(hidden_size, width), nn.PReLU(), nn.Linear(width, width), nn.PReLU())
        self.loc = nn.Linear(width, action_size)
        self.scale = nn.Linear(width, action_size)
        xavier_init_(self)

    def forward(self, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        check_features(keys.HIDDEN, hidden, (self.hidden_size,), kind="float")
        x = self.body(hidden)
        scale = nn.functional.softplus(self.scale(x)).clamp(self.scale_min, self.scale_max)
        return self.loc(x), scale


def make_actor(
    *,
    hidden_size: int = 256,
    action_size: int = 4,
    width: int = 64,
    scale_min: float = SCALE_MIN,
    scale_max: float = SCALE_MAX,
    in_key: NestedKey = keys.HIDDEN,
    action_key: NestedKey = keys.ACTION,
    fidelity: Fidelity | FidelityFlags = "reference",
) -> ProbabilisticActor:
    """The tanh-normal actor on h_t (reference_code.rst §3.4), as a ``ProbabilisticActor``.

    It writes ``loc``, ``scale``, ``action`` and ``action_log_prob`` (summed over the action dimensions).
    ``fidelity="reference"`` scores actions with the reference's log(1 − a² + 1e-6) tanh correction
    (:class:`~torchrl_cdd.modules.distributions.ReferenceTanhNormal`); ``"improved"`` with TorchRL's exact
    :class:`~torchrl.modules.TanhNormal`.
    """
    distribution = ReferenceTanhNormal if fidelity_flags(fidelity).reference_tanh else TanhNormal
    net = DirectTensorDictModule(
        ActorNetwork(
            hidden_size=hidden_size, action_size=action_size, width=width, scale_min=scale_min, scale_max=scale_max
        ),
        in_keys=[in_key],
        out_keys=[ACTOR_LOC, ACTOR_SCALE],
    )
    return ProbabilisticActor(
        net,
        in_keys=[ACTOR_LOC, ACTOR_SCALE],
        out_keys=[action_key],
        spec=Bounded(-1.0, 1.0, shape=(action_size,)),
        distribution_class=distribution,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
    )


class QNetwork(nn.Module):
    """Q(h_t, a_t) with its own action encoder (reference_code.rst §3.5).

    Args:
        hidden_size: belief size (256).
        action_size: action dimensions (4).
        action_embedding: the critic's own enc(a) size (8).
        width: hidden layer width (64).
        agent_voice: reproduce the reference's layer shapes by also encoding the robot's own (always-silent)
            voice with a :class:`~torchrl_cdd.modules.encoders.VoiceEncoder` (input 264 → 520). Default ``False``.
        voice_embedding: size of that voice encoding (256).
        dropout: the voice encoder's dropout.
        fidelity: with ``agent_voice=False``, ``"reference"`` (default) draws the first layer's Xavier-normal
            weights as if its fan-in still held the silent voice encoding (264 + 256 = 520, reference_code.rst §3.5), which
            is the reference's initial distribution; ``"improved"`` uses the layer's own fan-in (264), so its
            weights start 1.33× wider.
    """

    def __init__(
        self,
        *,
        hidden_size: int = 256,
        action_size: int = 4,
        action_embedding: int = 8,
        width: int = 64,
        agent_voice: bool = False,
        voice_embedding: int = 256,
        dropout: float = DROPOUT,
        fidelity: Fidelity | FidelityFlags = "reference",
    ) -> None:
        super().__init__()
        self.hidden_size = hidden_size
        self.action_size = action_size
        self.action_encoder = ActionEncoder(in_features=action_size, out_features=action_embedding)
        self.agent_voice_encoder = (
            VoiceEncoder(out_features=voice_embedding, dropout=dropout, name="agent voice") if agent_voice else None
        )
        in_features = hidden_size + action_embedding + (voice_embedding if agent_voice else 0)
        self.net = nn.Sequential(
            nn.Linear(in_features, width), nn.PReLU(), nn.Linear(width, width), nn.PReLU(), nn.Linear(width, 1)
        )
        xavier_init_(self.net)
        if fidelity_flags(fidelity).silent_voice_init and not agent_voice:
            first = self.net[0]
            xavier_normal_blocks_(first.weight, [first.out_features], in_features + voice_embedding)

    def forward(self, hidden: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        check_features(keys.HIDDEN, hidden, (self.hidden_size,), kind="float")
        check_features(keys.ACTION, action, (self.action_size,), kind="float", batch_shape=hidden.shape[:-1])
        parts = [hidden, self.action_encoder(action)]
        if self.agent_voice_encoder is not None:
            silence = torch.full((*hidden.shape[:-1], VOICE_LENGTH), SILENCE, dtype=torch.long, device=hidden.device)
            parts.append(self.agent_voice_encoder(silence))
        return self.net(torch.cat(parts, dim=-1))


def make_critic(
    *,
    hidden_size: int = 256,
    action_size: int = 4,
    action_embedding: int = 8,
    width: int = 64,
    agent_voice: bool = False,
    in_key: NestedKey = keys.HIDDEN,
    action_key: NestedKey = keys.ACTION,
    fidelity: Fidelity | FidelityFlags = "reference",
) -> ValueOperator:
    """One critic Q(h_t, a_t) as a ``ValueOperator`` writing ``state_action_value`` (reference_code.rst §3.5).

    ``SACLoss(actor, critic, num_qvalue_nets=2)`` makes the twin critics and their target copies from it.
    """
    return ValueOperator(
        QNetwork(
            hidden_size=hidden_size,
            action_size=action_size,
            action_embedding=action_embedding,
            width=width,
            agent_voice=agent_voice,
            fidelity=fidelity,
        ),
        in_keys=[in_key, action_key],
        out_keys=["state_action_value"],
    )
