"""CuriositySACLoss: TorchRL's SACLoss on the world model's latents, with curiosity in the reward (paper Eq. 3-4).

The actor and the twin critics minimise the expected free energy G (paper Eq. 3): the critic target of transition t
is the Q target of Eq. 4 with the reference's choices (reference_code.rst §4.4-§4.6),

.. math::

    y_t = r_t + r^{\\text{int}}_t + \\gamma (1 - d_t)\\,[\\min_i \\bar Q_i(h_{t+1}, a') - \\alpha \\log \\pi(a' | h_{t+1})],
    \\quad a' \\sim \\pi(\\cdot | h_{t+1}),

with r^int the KL curiosity of :mod:`torchrl_cdd.losses.curiosity`. Everything SAC-specific is TorchRL's
:class:`~torchrl.objectives.SACLoss` (SAC v2, no value network): twin critics through vmap, target critics for
:class:`~torchrl.objectives.SoftUpdate`, a learned α, masked reductions over ``("collector", "mask")``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from tensordict.utils import NestedKey
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import ValueEstimators

from torchrl_cdd import keys
from torchrl_cdd.losses.intrinsic import Curiosity

__all__ = [
    "CuriositySACLoss",
    "SequentialSACLosses",
    "GAMMA",
    "TARGET_ENTROPY",
    "ACTION_PRIOR_COEF",
    "QVALUE_LOSS_COEF",
]

#: Discount (reference_code.rst §4.4, ``GAMMA = 0.9``).
GAMMA: float = 0.9
#: Target entropy for a *summed* 4-D log-prob. The reference targets −1.5 for a log-prob averaged over the 4 action
#: dimensions (reference_code.rst §4.6, quirk #2); for the sum that is 4 × −1.5 = −6: the α loss has the same zero.
TARGET_ENTROPY: float = -6.0
#: Weight of the standard-normal action prior in the actor loss (reference_code.rst §4.5, ``normal_alpha = 0.05``).
ACTION_PRIOR_COEF: float = 0.05
#: The reference's critic loss is 0.5·MSE per critic (reference_code.rst §4.4).
QVALUE_LOSS_COEF: float = 0.5


class CuriositySACLoss(SACLoss):
    """SAC on latents ``hidden`` (h_t) and ``("next", "hidden")`` (h_{t+1}) with reward + curiosity (paper Eq. 4).

    A subclass of TorchRL's :class:`~torchrl.objectives.SACLoss`; it works on any batch shape, in particular the
    ``[B, T]`` episode batches of the world model, and averages over valid steps only through TorchRL's
    ``loss_mask_key`` (``"auto"`` finds ``("collector", "mask")``). What it adds:

    * **Curiosity in the target.** ``("next", reward)`` := ``("next", extrinsic_reward)`` +
      ``("next", intrinsic_reward)`` (detached), then SAC's TD(0) target reads ``("next", reward)``. If a
      :class:`~torchrl_cdd.losses.KLCuriosity` is given, it is run first to write the intrinsic reward; otherwise
      the intrinsic reward must already be in the batch (e.g. written by a ``KLCuriosityTransform`` on the replay
      buffer). A missing entry raises a ``KeyError`` that names it.
    * **The reference's critic loss** 0.5·MSE per critic (``loss_function="l2"``, ``qvalue_loss_coef=0.5``; fact
      sheet §4.4). TorchRL sums the per-critic losses, which gives each critic exactly its own gradient.
    * **The action prior** −``action_prior_coef``·log N₄(a; 0, I) in the actor loss, on the tanh-squashed action
      (reference_code.rst §4.5, ``normal_alpha``). Default 0.05, the reference's value: the paper's runs had it although the
      paper's G (Eq. 3) omits it; set 0 for plain SAC.
    * **Defaults of the reference:** γ = 0.9 (a plain ``make_value_estimator()`` call, or the lazy default,
      uses it; ``make_value_estimator(gamma=...)`` overrides), target entropy −6 (= −1.5 per dimension, see
      :data:`TARGET_ENTROPY`), α initialised at 1 and learned.

    The training loop drives the actor's update delay (every 2nd update in the reference, reference_code.rst §4.5): the
    loss always returns ``loss_actor``; on the updates without an actor step, leave ``loss_actor`` out of the
    backward pass (or do not step the actor's optimiser). Target critics follow ``SoftUpdate(loss, tau=0.1)``,
    stepped after every critic update (reference_code.rst §4.4).

    Bootstrapping: TorchRL's TD(0) bootstraps through ``("next", "truncated")`` and stops at
    ``("next", "terminated")``, the correct treatment of the 30-step time limit. The reference multiplies by
    (1 − done), i.e. it stops at the time limit too; ``loss.set_keys(terminated="done")`` reproduces that.

    Its relationship with ``SACLoss`` is TorchRL's subclassing contract: it overrides the hooks TorchRL's own losses
    override (``_AcceptedKeys``, ``_forward_value_estimator_keys``, ``_set_in_keys``, ``_compute_target_v2``,
    ``_alpha``, ``_alpha_loss``) and the public terms (``actor_loss``, ``qvalue_v2_loss``, ``alpha_loss`` with
    ``SACLoss``'s signature), and calls the inherited helpers (``_reduce_loss`` through :meth:`masked_mean`,
    ``_vmap_qnetworkN0``); no other code reads a private name of it. The critics' target goes through the loss's
    value estimator (:meth:`q_target`), so ``make_value_estimator`` works as in TorchRL (TD(0), TD(1), TD(λ); any
    other estimator is refused by TorchRL's dispatch, naming the supported ones).

    Args:
        actor_network: a probabilistic actor on ``hidden`` (e.g. ``ProbabilisticActor`` with ``TanhNormal``).
        qvalue_network: Q(h, a) writing ``"state_action_value"``, or a list of ``num_qvalue_nets`` critics built
            one by one (recommended, and what :func:`~torchrl_cdd.trainers.make_agent` gives: each starts from its
            own Xavier-normal draw; a single module is expanded by TorchRL, which re-samples the copies uniformly
            between each tensor's min and max).

    Keyword Args:
        curiosity: optional :class:`~torchrl_cdd.losses.Curiosity` (the paper's:
            :class:`~torchrl_cdd.losses.KLCuriosity`) run on the batch before the loss; its ``intrinsic_reward_key``
            must be ``("next", <intrinsic_reward key>)``.
        action_prior_coef: weight of −log N(a; 0, I) in the actor loss (default 0.05).
        qvalue_loss_coef: factor on TorchRL's critic loss (default 0.5, with ``loss_function="l2"``: 0.5·MSE).
        reference_padding_dilution: if ``True``, the critic loss is divided by all B·T entries instead of the
            valid ones, as the reference does (quirk #8); the actor and α losses are masked means in both cases.
        log_prob_scale: factor on log π wherever it meets α (actor loss, target, α loss). The default 1 uses
            TorchRL's summed log-prob; ``1 / action_dim`` with ``target_entropy=-1.5`` reproduces exactly the
            reference's log-prob averaged over the action dimensions (reference_code.rst quirk #2).
        loss_function, target_entropy, num_qvalue_nets, alpha_init, ``**sac_kwargs``: as in ``SACLoss``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import NormalParamExtractor, TensorDictModule
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
        >>> actor = ProbabilisticActor(
        ...     TensorDictModule(torch.nn.Sequential(MLP(in_features=8, out_features=8), NormalParamExtractor()),
        ...                      in_keys=["hidden"], out_keys=["loc", "scale"]),
        ...     in_keys=["loc", "scale"], distribution_class=TanhNormal, spec=Bounded(-1, 1, (4,)),
        ...     return_log_prob=True)
        >>> critic = ValueOperator(MLP(in_features=12, out_features=1), in_keys=["hidden", "action"])
        >>> loss = CuriositySACLoss(actor, critic)
        >>> B, T = 2, 3
        >>> batch = TensorDict({
        ...     "hidden": torch.randn(B, T, 8), "action": torch.rand(B, T, 4) * 2 - 1,
        ...     "collector": {"mask": torch.ones(B, T, dtype=torch.bool)},
        ...     "next": {"hidden": torch.randn(B, T, 8), "reward": torch.zeros(B, T, 1),
        ...              "intrinsic_reward": torch.rand(B, T, 1),
        ...              "done": torch.zeros(B, T, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(B, T, 1, dtype=torch.bool)}}, [B, T])
        >>> out = loss(batch)
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_actor', 'loss_alpha', 'loss_qvalue']
        >>> sorted(k for k in out.keys() if not k.startswith("loss_"))
        ['alpha', 'entropy', 'intrinsic_reward', 'q_value']
    """

    @dataclass
    class _AcceptedKeys(SACLoss._AcceptedKeys):
        """Keys of :class:`CuriositySACLoss`: SACLoss's, plus the two reward terms it sums.

        Attributes:
            extrinsic_reward: the environment's reward, read under ``"next"``. Defaults to ``"reward"``.
            intrinsic_reward: the curiosity, read under ``"next"``. Defaults to ``"intrinsic_reward"``.
            reward: where the sum is written under ``"next"`` and read by the value estimator. Defaults to
                ``"total_reward"``.
        """

        extrinsic_reward: NestedKey = keys.REWARD
        intrinsic_reward: NestedKey = keys.INTRINSIC_REWARD
        reward: NestedKey = "total_reward"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule,
        *,
        curiosity: Curiosity | None = None,
        action_prior_coef: float = ACTION_PRIOR_COEF,
        qvalue_loss_coef: float = QVALUE_LOSS_COEF,
        loss_function: str = "l2",
        target_entropy: float | str = TARGET_ENTROPY,
        num_qvalue_nets: int = 2,
        alpha_init: float = 1.0,
        reference_padding_dilution: bool = False,
        log_prob_scale: float = 1.0,
        **sac_kwargs,
    ) -> None:
        if "value_network" in sac_kwargs and sac_kwargs["value_network"] is not None:
            raise ValueError("CuriositySACLoss implements SAC v2 (no state-value network); got a value_network.")
        for name, value in (("action_prior_coef", action_prior_coef), ("qvalue_loss_coef", qvalue_loss_coef)):
            if not value >= 0:
                raise ValueError(f"{name} must be non-negative, got {value}.")
        if not log_prob_scale > 0:
            raise ValueError(f"log_prob_scale must be positive, got {log_prob_scale}.")
        if isinstance(alpha_init, bool) or not alpha_init > 0:
            raise ValueError(f"alpha_init must be positive, got {alpha_init!r}.")
        super().__init__(
            actor_network,
            qvalue_network,
            num_qvalue_nets=num_qvalue_nets,
            loss_function=loss_function,
            alpha_init=alpha_init,
            target_entropy=target_entropy,
            **sac_kwargs,
        )
        self.register_buffer("action_prior_coef", torch.tensor(float(action_prior_coef)))
        self.register_buffer("qvalue_loss_coef", torch.tensor(float(qvalue_loss_coef)))
        self.register_buffer("log_prob_scale", torch.tensor(float(log_prob_scale)))
        self.reference_padding_dilution = reference_padding_dilution
        self.curiosity = curiosity
        self._check_curiosity_keys()
        self._set_in_keys()

    # ----------------------------------------------------------------------------------------------------- keys
    def _forward_value_estimator_keys(self, **kwargs) -> None:
        extrinsic, total = self.tensor_keys.extrinsic_reward, self.tensor_keys.reward
        if extrinsic == total:
            raise ValueError(
                f"CuriositySACLoss writes reward + curiosity into ('next', {total!r}); it must differ from the "
                f"extrinsic reward key ('next', {extrinsic!r})."
            )
        super()._forward_value_estimator_keys(**kwargs)
        if "curiosity" in self.__dict__.get("_modules", {}):
            self._check_curiosity_keys()

    def _check_curiosity_keys(self) -> None:
        if self.curiosity is None:
            return
        expected = keys.next_key(self.tensor_keys.intrinsic_reward)
        if self.curiosity.intrinsic_reward_key != expected:
            raise ValueError(
                f"The curiosity module writes {self.curiosity.intrinsic_reward_key!r} but the loss reads {expected!r};"
                " align them (KLCuriosity(intrinsic_reward_key=...) or loss.set_keys(intrinsic_reward=...))."
            )

    def _set_in_keys(self) -> None:
        super()._set_in_keys()
        extra = [keys.next_key(self.tensor_keys.extrinsic_reward)]
        curiosity = getattr(self, "curiosity", None)
        if curiosity is None:
            extra.append(keys.next_key(self.tensor_keys.intrinsic_reward))
        else:
            extra += list(curiosity.in_keys)
        total = keys.next_key(self.tensor_keys.reward)
        self._in_keys = list({*(k for k in self._in_keys if k != total), *extra})

    def make_value_estimator(self, value_type: ValueEstimators | None = None, **hyperparams):
        """As ``SACLoss.make_value_estimator``, with the reference's γ = 0.9 unless ``gamma`` is given."""
        if not (isinstance(value_type, type) or hasattr(value_type, "value_estimate")):
            hyperparams.setdefault("gamma", GAMMA)
        return super().make_value_estimator(value_type, **hyperparams)

    # --------------------------------------------------------------------------------------------------- forward
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's SAC losses, the critics' target being :meth:`q_target` (paper Eq. 4).

        Besides the ``loss_*`` terms, the output holds detached diagnostics, each a mean over the valid steps:
        ``alpha``, ``entropy`` (−log π of fresh actions), ``intrinsic_reward`` and ``q_value``
        (min_i Q_i(h_t, a) for a ~ π(· | h_t), the quantity the actor maximises).
        """
        intrinsic = self.intrinsic_reward(tensordict)
        out = super().forward(tensordict)
        if self.reduction != "none":
            self.add_diagnostics(out, tensordict, intrinsic)
        return out

    def intrinsic_reward(self, tensordict: TensorDictBase) -> torch.Tensor:
        """r^int_t: run the curiosity module, if any (η-weighted, clamped KL, paper Eq. 3), and return the detached
        ``("next", intrinsic_reward)``, checked against the extrinsic reward's shape."""
        if self.curiosity is not None:
            self.curiosity(tensordict)
        extrinsic = keys.require(tensordict, keys.next_key(self.tensor_keys.extrinsic_reward), "CuriositySACLoss")
        intrinsic = keys.require(tensordict, keys.next_key(self.tensor_keys.intrinsic_reward), "CuriositySACLoss")
        if intrinsic.shape != extrinsic.shape:
            raise ValueError(
                f"CuriositySACLoss: intrinsic reward {keys.next_key(self.tensor_keys.intrinsic_reward)!r} has shape "
                f"{tuple(intrinsic.shape)} but the reward {keys.next_key(self.tensor_keys.extrinsic_reward)!r} has "
                f"shape {tuple(extrinsic.shape)}."
            )
        return intrinsic.detach()

    @torch.no_grad()
    def q_target(self, tensordict: TensorDictBase) -> torch.Tensor:
        r"""The critics' target, paper Eq. 4 (one target for both critics):

        .. math::

            y_t = r_t + r^{int}_t + \gamma\,(1 - d_{t+1})
                  \Big[\min_{i=1,2} \bar Q_i(h_{t+1}, a') - \alpha \log \pi(a' \mid h_{t+1})\Big],
            \qquad a' \sim \pi(\cdot \mid h_{t+1})

        * r_t + r^int_t: the extrinsic reward plus the curiosity that :meth:`intrinsic_reward` wrote (it runs first
          in :meth:`forward` and :meth:`sequential_losses`), summed here and only here; the sum is written to
          ``("next", reward)`` (``"total_reward"``), where a reader finds it.
        * Q̄_i: the twin *target* critics (Polyak averages, :class:`~torchrl.objectives.SoftUpdate`); a' is a fresh
          sample of the current actor; α·log π is the entropy bonus, α being :attr:`_alpha` (on the reference's
          scale, see ``log_prob_scale``).
        * d_{t+1}: ``("next", terminated)``; with ``fidelity="reference"`` the run points it at ``done``, so the
          target also stops at the 30-step limit (:doc:`/differences`).

        Given the summed reward under the loss's reward key, TorchRL's own SAC v2 target *is* this equation
        (twin target critics, a fresh action of the current actor, min over critics of Q̄ − α log π, then the loss's
        value estimator), so this method writes the sum and hands over to
        :meth:`SACLoss._compute_target_v2 <torchrl.objectives.SACLoss._compute_target_v2>`. The only hook TorchRL
        offers for the target is that private method; no public one exists. With the default TD(0) estimator the
        result is the equation above; ``make_value_estimator(ValueEstimators.TDLambda, lmbda=...)`` gives the TD(λ)
        return of the same soft values along the episode's time dimension (the last batch dimension). Returns ``y``
        without its trailing feature dimension, as TorchRL's SAC v2 target.
        """
        extrinsic = keys.require(tensordict, keys.next_key(self.tensor_keys.extrinsic_reward), "CuriositySACLoss")
        curiosity = keys.require(tensordict, keys.next_key(self.tensor_keys.intrinsic_reward), "CuriositySACLoss")
        tensordict.set(keys.next_key(self.tensor_keys.reward), extrinsic + curiosity.detach())
        return super()._compute_target_v2(tensordict)

    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        """SACLoss's target hook: :meth:`q_target` (paper Eq. 4)."""
        return self.q_target(tensordict)

    def add_diagnostics(self, out: TensorDictBase, tensordict: TensorDictBase, intrinsic: torch.Tensor) -> None:
        """Write the detached diagnostics of :meth:`forward` into ``out`` (also used by
        :meth:`SequentialSACLosses.metrics`): the mean curiosity, the valid-step entropy, α and the policy's Q."""
        mean_intrinsic = self._reduce_loss(intrinsic.squeeze(-1), tensordict=tensordict, reduction="mean")
        out.set("intrinsic_reward", mean_intrinsic.detach())
        # SACLoss logs the entropy as a plain mean, padding included; log the mean over valid steps instead.
        out.set("entropy", self._valid_entropy)
        out.set("alpha", self.log_alpha.detach().exp())  # α itself, without log_prob_scale
        out.set("q_value", self._policy_q)

    def sequential_losses(self, tensordict: TensorDictBase) -> SequentialSACLosses:
        """The three SAC terms one at a time, for the reference's update order (reference_code.rst §4.9, steps 2-4).

        The reference steps the critics (and their targets) first, then computes the actor loss on the *updated*
        critics, then the α loss on a *fresh* action drawn from the *updated* actor. A single forward pass cannot
        do that; this returns three callables that the training loop calls in that order, each after the previous
        term's optimiser step (:class:`~torchrl_cdd.trainers.CDDOptimizationStepper` with ``fidelity="reference"``).
        """
        intrinsic = self.intrinsic_reward(tensordict)
        return SequentialSACLosses(self, tensordict, intrinsic)

    def fresh_log_prob(self, tensordict: TensorDictBase) -> torch.Tensor:
        """log π(a | h_t) of a new, detached sample a ~ π(· | h_t) drawn with the actor's current weights."""
        with (
            torch.no_grad(),
            set_exploration_type(ExplorationType.RANDOM),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            _, log_prob = compute_rsample_log_prob(self.actor_network.get_dist(tensordict))
        return log_prob

    def alpha_loss(self, log_prob: torch.Tensor) -> torch.Tensor:
        """−log α·(log π + target entropy) per step (reference_code.rst §4.6), as ``SACLoss.alpha_loss`` (the same
        signature; log π on the reference's scale, ``log_prob_scale``); :meth:`masked_mean` reduces it."""
        return self._alpha_loss(log_prob.detach())

    @torch.no_grad()
    def q_action_spread(self, tensordict: TensorDictBase, actions: torch.Tensor) -> torch.Tensor:
        """How much the critics' value depends on the action: at each valid step of ``tensordict``, the standard
        deviation of min_i Q_i(h_t, a) over the ``[K, action]`` ``actions``; its mean over the valid steps. A
        diagnostic (no gradient, no random draw): near 0, the critics cannot tell the actor which way to move."""
        action_key = self.tensor_keys.action
        states = tensordict.select(*(k for k in self.qvalue_network.in_keys if k != action_key), strict=False)
        k = actions.shape[0]
        q_input = states.unsqueeze(0).expand(k, *states.batch_size).clone(recurse=False)
        q_input.set(action_key, actions.reshape(k, *(1,) * states.batch_dims, -1).expand(k, *states.batch_size, -1))
        q = self._vmap_qnetworkN0(q_input, self._cached_detached_qvalue_params)
        min_q = q.get(self.tensor_keys.state_action_value).min(0)[0].squeeze(-1)  # [K, *batch]
        return self.masked_mean(min_q.std(0), tensordict, weighted=False)

    def masked_mean(
        self, values: torch.Tensor, tensordict: TensorDictBase, *, weighted: bool = True, reduction: str | None = None
    ) -> torch.Tensor:
        """Per-step ``values`` reduced as the loss reduces its terms: over the valid steps of ``tensordict``'s mask
        (``("collector", "mask")``), with the replay's priority weights where ``weighted`` and the batch has them;
        ``reduction`` (default: the loss's own, ``"mean"``) as TorchRL's."""
        weights = self._maybe_get_priority_weight(tensordict) if weighted else None
        return self._reduce_loss(values, tensordict=tensordict, weights=weights, reduction=reduction)

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """``α·log π(a | h) − min_i Q_i(h, a) − action_prior_coef·log N(a; 0, I)``, with ``a ~ π(· | h)`` reparameterised.

        reference_code.rst §4.5; the Q networks enter with detached parameters, so only the actor gets a gradient.

        Why not ``SACLoss.actor_loss`` plus a term: the action prior needs the reparameterised action ``a`` of the
        same sample, which TorchRL's method draws and drops (it returns only ``log_prob``), and a second draw would
        be another action. The rest is TorchRL's computation, step for step; the valid-step entropy and the policy's
        Q are kept for the diagnostics.
        """
        with (
            set_exploration_type(ExplorationType.RANDOM),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            action, log_prob = compute_rsample_log_prob(self.actor_network.get_dist(tensordict))
        q_input = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        q_input.set(self.tensor_keys.action, action)
        q_values = self._vmap_qnetworkN0(q_input, self._cached_detached_qvalue_params)
        min_q = q_values.get(self.tensor_keys.state_action_value).min(0)[0].squeeze(-1)
        if log_prob.shape != min_q.shape:
            raise RuntimeError(f"log-prob shape {tuple(log_prob.shape)} != Q shape {tuple(min_q.shape)}.")
        per_step = self._alpha * log_prob - min_q - self.action_prior_coef * _standard_normal_log_prob(action)
        loss = self._reduce_loss(per_step, tensordict=tensordict, weights=self._maybe_get_priority_weight(tensordict))
        self._valid_entropy = -self._reduce_loss(log_prob.detach(), tensordict=tensordict, reduction="mean")
        self._policy_q = self._reduce_loss(min_q.detach(), tensordict=tensordict, reduction="mean")
        return loss, {"log_prob": log_prob.detach()}

    @property
    def _alpha(self) -> torch.Tensor:
        # α enters SACLoss only as α·log π (actor loss and target): scaling it scales log π there.
        return super()._alpha * self.log_prob_scale

    def _alpha_loss(self, log_prob: torch.Tensor) -> torch.Tensor:
        return super()._alpha_loss(log_prob * self.log_prob_scale)

    def qvalue_v2_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """TorchRL's twin-critic loss × ``qvalue_loss_coef`` (0.5·MSE per critic by default, reference_code.rst §4.4)."""
        loss, metadata = super().qvalue_v2_loss(tensordict)
        loss = loss * self.qvalue_loss_coef
        if self.reference_padding_dilution and self.reduction == "mean":
            loss = loss * self._valid_fraction(tensordict, loss)
        return loss, metadata

    def _valid_fraction(self, tensordict: TensorDictBase, like: torch.Tensor) -> torch.Tensor:
        found = keys.find_mask(tensordict, self._loss_mask_keys())
        if found is None:
            return torch.ones((), dtype=like.dtype, device=like.device)
        return found[1].float().mean().to(like.dtype)


class SequentialSACLosses:
    """The SAC terms of one batch, computed one at a time (:meth:`CuriositySACLoss.sequential_losses`).

    Call :meth:`qvalue`, step the critics and their targets, call :meth:`actor`, step the actor, then call
    :meth:`alpha`; :meth:`metrics` gives the same diagnostics as :meth:`CuriositySACLoss.forward`.
    """

    def __init__(self, loss: CuriositySACLoss, tensordict: TensorDictBase, intrinsic: torch.Tensor) -> None:
        self.loss = loss
        self.tensordict = tensordict
        self.intrinsic = intrinsic
        self.values: dict[str, torch.Tensor] = {}

    def qvalue(self) -> torch.Tensor:
        """The critic loss on the current critics (target from the target critics and the current actor)."""
        self.values["loss_qvalue"], _ = self.loss.qvalue_v2_loss(self.tensordict)
        return self.values["loss_qvalue"]

    def actor(self) -> torch.Tensor:
        """The actor loss on the current (already stepped) critics."""
        self.values["loss_actor"], _ = self.loss.actor_loss(self.tensordict)
        return self.values["loss_actor"]

    def alpha(self) -> torch.Tensor:
        """The α loss on a fresh sample of the current (already stepped) actor; α is read before its own step."""
        self.values["alpha"] = self.loss.log_alpha.detach().exp()
        log_prob = self.loss.fresh_log_prob(self.tensordict)
        self.values["alpha_log_prob"] = self.loss.masked_mean(
            log_prob, self.tensordict, weighted=False, reduction="mean"
        )
        self.values["loss_alpha"] = self.loss.masked_mean(self.loss.alpha_loss(log_prob), self.tensordict)
        return self.values["loss_alpha"]

    def metrics(self) -> TensorDictBase:
        """The computed terms and the diagnostics (``alpha``, ``entropy``, ``intrinsic_reward``, ``q_value``)."""
        out = TensorDict({k: v for k, v in self.values.items() if k != "alpha"}, [])
        self.loss.add_diagnostics(out, self.tensordict, self.intrinsic)
        if "alpha" in self.values:
            out.set("alpha", self.values["alpha"])
        return out


def _standard_normal_log_prob(action: torch.Tensor) -> torch.Tensor:
    """log N(a; 0, I) summed over the last dimension (the reference's 4-D policy prior, reference_code.rst §4.5)."""
    return -0.5 * action.pow(2).sum(-1) - 0.5 * action.shape[-1] * math.log(2 * math.pi)
