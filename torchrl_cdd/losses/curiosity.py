"""KL curiosity: the clamped, η-weighted information gain of each transition, as an intrinsic reward.

The paper's curiosity term (Eq. 3/G and the Q target of Eq. 4) is the complexity of the free energy seen from the
actor's side: η·D_KL[q(z_{t+1} | o_{t+1}, h_t) || p(z_{t+1} | h_t)], the information that the consequence of action
a_t brought to the world model. With one latent per modality (reference_code.rst §4.3) the intrinsic reward of transition t is

.. math::

    r^{\\text{int}}_t = \\sum_m \\eta_m \\cdot \\operatorname{clamp}(D^{m}_{KL, t+1}, 0, d_{\\max}),

where :math:`D^{m}_{KL,t+1}` is the KL of step t+1 averaged over the latent dimensions of modality m and
:math:`d_{\\max} = 1` (reference_code.rst §4.3). In a TorchRL batch the KL of step t+1 sits at ``("next", "kl", m)`` of
transition t (see :mod:`torchrl_cdd.keys`), so reading ``"next"`` performs the one-step shift.

Two components, after TorchRL's ``RNDTransform`` / ``RNDLoss`` split:

* :class:`KLCuriosity`, a ``TensorDictModuleBase`` that turns per-modality KL entries (or the prior and posterior
  ``loc``/``scale`` of any Gaussian world model) into ``("next", "intrinsic_reward")``, per-modality terms for
  logging, and a summed reward key that any TorchRL loss can read through ``set_keys(reward=...)``;
* :class:`KLCuriosityTransform`, the same computation as a TorchRL ``Transform``, optionally running a world model
  first, for a replay buffer (``rb.append_transform``) or an environment pipeline (``TransformedEnv``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform
from torchrl.envs.transforms.rnd import RunningMeanStd

from torchrl_cdd import keys
from torchrl_cdd.modules.modalities import PAPER_MODALITIES, Modality, condition_eta, eta_presets
from torchrl_cdd.tensor_ops import broadcast_mask, gaussian_kl, value_checks_on

__all__ = [
    "DecayingMeanStd",
    "ETA_PRESETS",
    "DKL_MAX",
    "gaussian_kl",
    "resolve_eta",
    "KLCuriosity",
    "KLCuriosityTransform",
]

#: The clamp on each modality's KL before weighting (reference_code.rst §4.3, ``dkl_max``).
DKL_MAX: float = 1.0

#: η per modality for the paper's three conditions (paper Table S9; reference_code.rst §4.3), from the modality table.
#: The command voice's η is 0 in every condition: its KL is a complexity term of the free energy only.
ETA_PRESETS: dict[str, dict[str, float]] = eta_presets(PAPER_MODALITIES)


def resolve_eta(eta: str | Mapping[str, float]) -> dict[str, float]:
    """Return the η mapping of a preset name (``"none"``, ``"sensory_motor"``, ``"all"``) or validate a mapping.

    Raises:
        ValueError: unknown preset, empty mapping, or a negative / non-finite η.
    """
    if isinstance(eta, str):
        if eta not in ETA_PRESETS:
            raise ValueError(f"Unknown curiosity preset {eta!r}; expected one of {sorted(ETA_PRESETS)}.")
        return dict(ETA_PRESETS[eta])
    if not isinstance(eta, Mapping) or not eta:
        raise ValueError(f"eta must be a preset name or a non-empty mapping modality -> weight, got {eta!r}.")
    out: dict[str, float] = {}
    for modality, weight in eta.items():
        weight = float(weight)
        if not (weight >= 0.0 and weight < float("inf")):
            raise ValueError(f"eta[{modality!r}] must be a finite non-negative number, got {weight}.")
        out[str(modality)] = weight
    return out


class DecayingMeanStd(RunningMeanStd):
    """TorchRL's ``RunningMeanStd`` with a forgetting factor: before each update the past's count is multiplied by
    ``decay``, so the statistics are an exponentially weighted mean and variance over roughly the last
    ``batch / (1 - decay)`` values; ``decay=1`` keeps them all. The same buffers, so the same state dict.

    Unlike ``RunningMeanStd``, it starts from no data (count 0) rather than from a variance of 1 with a count of
    10⁻⁴: that prior is a unit of its own, and it would dominate the statistics of a bonus of order 10⁻⁶ for
    millions of updates. The first update takes the batch's mean and variance as they are.

    Args:
        decay: the weight the past keeps at each update, in (0, 1].
    """

    def __init__(self, decay: float = 1.0) -> None:
        if not 0 < decay <= 1:
            raise ValueError(f"decay must be in (0, 1], got {decay}.")
        super().__init__(shape=())
        self.count.zero_()
        self.var.zero_()
        self.decay = float(decay)

    def update(self, x: torch.Tensor) -> None:
        """Discount the past by :attr:`decay`, then merge the batch ``x`` (Welford's parallel update)."""
        if self.decay != 1.0:
            self.count.mul_(self.decay)
        super().update(x)

    def extra_repr(self) -> str:
        return f"decay={self.decay}"


class KLCuriosity(TensorDictModuleBase):
    """Intrinsic reward Σ_m η_m·clamp(KL_m, 0, dkl_max) from per-modality KL or Gaussian parameters.

    Reads, for every modality m of ``eta``, either a precomputed dim-averaged KL (``source="kl"``, default key
    ``("next", "kl", m)``) or the posterior and prior ``loc``/``scale`` (``source="gaussian"``, default keys
    ``("next", "posterior", m, "loc")`` ... ``("next", "prior", m, "scale")``), from which it computes the
    dim-averaged Gaussian KL itself (:func:`gaussian_kl`). Any world model can therefore feed it: ours with five
    latents, or, e.g., an RSSM with a single latent (``eta={"state": 1.0}``, ``source="gaussian"`` and its keys).

    It writes (all detached; curiosity is a target for the critic, never a path for gradients):

    * ``intrinsic_reward_key`` (default ``("next", "intrinsic_reward")``), shaped like the KL (``[..., 1]``);
    * ``(*curiosity_key, m)`` (default ``("next", "curiosity", m)``), the term η_m·clamp(KL_m), for logging;
    * ``total_reward_key`` (default ``("next", "total_reward")``) = ``reward_key`` + intrinsic reward. Point a
      TorchRL loss at it with ``loss.set_keys(reward="total_reward")``. ``None`` skips it.

    Where ``mask_key`` (default ``("collector", "mask")``) is present, padded steps get zero curiosity, as in the
    reference (the KL is masked before the clamp, reference_code.rst §4.3). Where it is absent, every step counts.

    The KL of step t+1 rewards transition t (paper Eq. 4, reference_code.rst §4.3): with TorchRL's layout that is simply
    the ``"next"`` entry of transition t, which is why the default keys start with ``"next"``.

    Args:
        eta: a preset of :data:`ETA_PRESETS` (``"none"``, ``"sensory_motor"``, ``"all"``; paper Table S9) or a
            mapping modality -> η. Defaults to ``"all"``.

    Keyword Args:
        dkl_max: upper clamp on each modality's KL (reference_code.rst §4.3: 1). ``None``: no upper clamp. The lower clamp
            at 0 always applies.
        source: ``"kl"`` (read precomputed KL) or ``"gaussian"`` (compute it from loc/scale).
        kl_keys: per-modality KL keys overriding ``("next", "kl", m)``.
        posterior_keys / prior_keys: per-modality ``(loc_key, scale_key)`` overriding the defaults.
        intrinsic_reward_key, curiosity_key, reward_key, total_reward_key, mask_key: see above.
        check_finite: raise on a NaN/inf KL (a sync per call; default ``True``).
        normalize: divide the intrinsic reward by the running standard deviation of the raw Σ_m η_m·clamp(KL_m)
            (:class:`DecayingMeanStd`, TorchRL's ``RunningMeanStd`` without its unit prior, updated on every call
            with the unpadded steps while :attr:`update_statistics` is ``True``; not mean-subtracted, so the bonus
            stays non-negative), as
            ``RNDTransform(normalize_reward=True)`` does. The update does not follow train/eval mode, because a
            replay buffer puts its transforms in eval mode; set ``update_statistics = False`` to freeze them (for
            an evaluation rollout, say).
            Default ``False``: the paper's raw bonus. Use it when the raw KL is small against the task's reward, or
            drifts as the world model learns (docs: "Curiosity in your own TorchRL agent", "The reward's scale").
        normalize_decay: with ``normalize``, the weight the statistics' past keeps at each update
            (:class:`DecayingMeanStd`; default 1, all of the past, as ``RunningMeanStd``). Below 1 the scale follows
            the last ``batch / (1 - normalize_decay)`` values or so: for a bonus whose size falls by orders of
            magnitude as its model learns, all-time statistics stay dominated by the first, large values and the
            normalised bonus vanishes (docs: "Curiosity in your own TorchRL agent", "The reward's scale").
        normalized_clip: with ``normalize``, the normalised bonus is clipped to ``[0, normalized_clip]`` (default 5,
            as in ``RNDTransform``); ``None``: no clip. Ignored without ``normalize``.
        coefficient: the bonus's weight in the total reward, applied last (default 1). With ``normalize`` it is the
            bonus in units of its running standard deviation.

    The per-modality terms are always the raw η_m·clamp(KL_m); only ``intrinsic_reward_key`` (and so the total) is
    normalised and weighted.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> cur = KLCuriosity({"state": 0.5}, kl_keys={"state": ("next", "kl_state")})
        >>> td = TensorDict({"next": {"kl_state": torch.tensor([[0.4], [3.0]]), "reward": torch.zeros(2, 1)}}, [2])
        >>> cur(td)["next", "total_reward"].squeeze(-1)
        tensor([0.2000, 0.5000])
    """

    def __init__(
        self,
        eta: str | Mapping[str, float] = "all",
        *,
        dkl_max: float | None = DKL_MAX,
        source: str = "kl",
        kl_keys: Mapping[str, NestedKey] | None = None,
        posterior_keys: Mapping[str, tuple[NestedKey, NestedKey]] | None = None,
        prior_keys: Mapping[str, tuple[NestedKey, NestedKey]] | None = None,
        intrinsic_reward_key: NestedKey = ("next", keys.INTRINSIC_REWARD),
        curiosity_key: NestedKey | None = ("next", "curiosity"),
        reward_key: NestedKey = ("next", keys.REWARD),
        total_reward_key: NestedKey | None = ("next", "total_reward"),
        mask_key: NestedKey | None = keys.MASK,
        check_finite: bool = True,
        normalize: bool = False,
        normalize_decay: float = 1.0,
        normalized_clip: float | None = 5.0,
        coefficient: float = 1.0,
    ) -> None:
        super().__init__()
        if not 0 < normalize_decay <= 1:
            raise ValueError(f"normalize_decay must be in (0, 1], got {normalize_decay}.")
        self.eta = resolve_eta(eta)
        if not (coefficient >= 0 and coefficient < float("inf")):
            raise ValueError(f"coefficient must be a finite non-negative number, got {coefficient}.")
        if normalized_clip is not None and not (normalized_clip > 0 and normalized_clip < float("inf")):
            raise ValueError(f"normalized_clip must be a finite positive number or None, got {normalized_clip}.")
        self.coefficient = float(coefficient)
        self.normalize = bool(normalize)
        self.normalized_clip = normalized_clip
        #: Running statistics of the raw bonus (``normalize=True`` only); in the state dict, so a checkpoint keeps them.
        self.reward_rms: DecayingMeanStd | None = DecayingMeanStd(normalize_decay) if self.normalize else None
        #: Whether a call updates :attr:`reward_rms` (``normalize=True`` only).
        self.update_statistics: bool = True
        if dkl_max is not None and not dkl_max > 0:
            raise ValueError(f"dkl_max must be positive or None, got {dkl_max}.")
        self.dkl_max = dkl_max
        if source not in ("kl", "gaussian"):
            raise ValueError(f"source must be 'kl' or 'gaussian', got {source!r}.")
        self.source = source
        self.check_finite = check_finite
        self._set_modality_keys(kl_keys, posterior_keys, prior_keys)
        self.intrinsic_reward_key = unravel_key(intrinsic_reward_key)
        self.curiosity_key = None if curiosity_key is None else unravel_key(curiosity_key)
        self.reward_key = unravel_key(reward_key)
        self.total_reward_key = None if total_reward_key is None else unravel_key(total_reward_key)
        self.mask_key = None if mask_key is None else unravel_key(mask_key)
        self._refresh_keys()

    @classmethod
    def from_modalities(cls, modalities: Sequence[Modality], condition: str = "all", **kwargs: object) -> KLCuriosity:
        """The curiosity of a modality table (:mod:`~torchrl_cdd.modules.modalities`): each modality's η in the
        curiosity ``condition`` (Table S9) and its KL key (``curiosity_key``); ``kwargs`` are the other keywords."""
        eta = condition_eta(modalities, condition)
        return cls(eta, kl_keys={m.name: m.curiosity_key for m in modalities}, **kwargs)

    def _set_modality_keys(
        self,
        kl_keys: Mapping[str, NestedKey] | None,
        posterior_keys: Mapping[str, tuple[NestedKey, NestedKey]] | None,
        prior_keys: Mapping[str, tuple[NestedKey, NestedKey]] | None,
    ) -> None:
        """Each modality of η's keys: its KL D_KL,m of the bonus Σ_m η_m·clamp(D_KL,m, 0, d_max) (paper Eq. 3/G;
        reference_code.rst §4.3), or its posterior and prior ``(loc, scale)`` with ``source="gaussian"``; the
        defaults of :mod:`torchrl_cdd.keys` where a mapping leaves a modality out.

        Raises:
            ValueError: a mapping names a modality that is not in η.
        """
        modalities = list(self.eta)
        for name, mapping in (("kl_keys", kl_keys), ("posterior_keys", posterior_keys), ("prior_keys", prior_keys)):
            unknown = set(mapping or {}) - set(modalities)
            if unknown:
                raise ValueError(f"{name} names modalities {sorted(unknown)} that are not in eta {modalities}.")
        self.kl_keys: dict[str, NestedKey] = {
            m: unravel_key((kl_keys or {}).get(m, keys.next_key(keys.kl(m)))) for m in modalities
        }
        self.posterior_keys: dict[str, tuple[NestedKey, NestedKey]] = {
            m: tuple(unravel_key(k) for k in (posterior_keys or {}).get(m, _default_gaussian("posterior", m)))
            for m in modalities
        }
        self.prior_keys: dict[str, tuple[NestedKey, NestedKey]] = {
            m: tuple(unravel_key(k) for k in (prior_keys or {}).get(m, _default_gaussian("prior", m)))
            for m in modalities
        }

    def _refresh_keys(self) -> None:
        if self.source == "kl":
            in_keys: list[NestedKey] = list(self.kl_keys.values())
        else:
            in_keys = [k for m in self.eta for k in (*self.posterior_keys[m], *self.prior_keys[m])]
        if self.total_reward_key is not None:
            in_keys.append(self.reward_key)
        out_keys: list[NestedKey] = [self.intrinsic_reward_key]
        if self.curiosity_key is not None:
            out_keys += [self.term_key(m) for m in self.eta]
        if self.total_reward_key is not None:
            out_keys.append(self.total_reward_key)
        self.in_keys = in_keys
        self.out_keys = out_keys

    @property
    def terms(self) -> tuple[str, ...]:
        """The modalities whose term the dashboards show: those with η > 0, in η's order (one with η = 0 adds
        nothing, and its chart would be a flat zero); none where ``curiosity_key`` is ``None``
        (:class:`~torchrl_cdd.losses.Curiosity`)."""
        if self.curiosity_key is None:
            return ()
        return tuple(m for m, weight in self.eta.items() if weight > 0)

    def term_key(self, modality: str) -> NestedKey:
        """The key of modality ``modality``'s term η_m·clamp(KL_m) (``(*curiosity_key, m)``)."""
        if self.curiosity_key is None:
            raise RuntimeError("curiosity_key is None: per-modality terms are not written.")
        return unravel_key((self.curiosity_key, modality))

    def kl(self, tensordict: TensorDictBase, modality: str) -> torch.Tensor:
        """The dim-averaged KL of ``modality`` read (or computed) from ``tensordict``, shape ``[..., 1]``."""
        owner = type(self).__name__
        if self.source == "kl":
            key = self.kl_keys[modality]
            value = keys.require(tensordict, key, owner)
        else:
            (q_loc, q_scale), (p_loc, p_scale) = self.posterior_keys[modality], self.prior_keys[modality]
            value = gaussian_kl(
                keys.require(tensordict, q_loc, owner),
                keys.require(tensordict, q_scale, owner),
                keys.require(tensordict, p_loc, owner),
                keys.require(tensordict, p_scale, owner),
            )
            key = q_loc
        if not value.is_floating_point():
            raise TypeError(f"{owner}: the KL of {modality!r} ({key!r}) must be floating point, got {value.dtype}.")
        if value.ndim == 0 or value.shape[-1] != 1:
            raise ValueError(
                f"{owner}: the KL of {modality!r} ({key!r}) must have a trailing dimension of size 1 (dim-averaged "
                f"KL, reference_code.rst §4.2), got shape {tuple(value.shape)}."
            )
        if self.check_finite and value_checks_on() and not torch.isfinite(value).all():
            raise ValueError(f"{owner}: the KL of {modality!r} ({key!r}) contains NaN or inf.")
        return value

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write the intrinsic reward, the per-modality terms and the summed reward into ``tensordict``."""
        mask = None if self.mask_key is None else tensordict.get(self.mask_key, default=None)
        total: torch.Tensor | None = None
        for modality, weight in self.eta.items():
            kl = self.kl(tensordict, modality).detach()
            term = weight * kl.clamp(0.0, self.dkl_max)
            if mask is not None:
                term = torch.where(broadcast_mask(mask, term), term, torch.zeros_like(term))
            if self.curiosity_key is not None:
                tensordict.set(self.term_key(modality), term)
            total = term if total is None else total + term
        total = self._scale(total, mask)
        tensordict.set(self.intrinsic_reward_key, total)
        if self.total_reward_key is not None:
            reward = keys.require(tensordict, self.reward_key, type(self).__name__)
            if reward.shape != total.shape:
                raise ValueError(
                    f"{type(self).__name__}: reward {self.reward_key!r} has shape {tuple(reward.shape)} but the "
                    f"intrinsic reward has shape {tuple(total.shape)}."
                )
            tensordict.set(self.total_reward_key, reward + total.to(reward.dtype))
        return tensordict

    def _scale(self, bonus: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """Normalise (``normalize``) and weight (``coefficient``) the raw bonus Σ_m η_m·clamp(KL_m)."""
        if self.reward_rms is not None:
            if self.update_statistics:
                valid = bonus if mask is None else bonus[broadcast_mask(mask, bonus)]
                if valid.numel():
                    self.reward_rms.to(bonus.device).update(valid)
            bonus = bonus / self.bonus_scale().to(bonus.dtype)
            if self.normalized_clip is not None:
                bonus = bonus.clamp(max=self.normalized_clip)
        return bonus * self.coefficient if self.coefficient != 1.0 else bonus

    def bonus_scale(self) -> torch.Tensor:
        """The divisor of ``normalize``: the running standard deviation, floored relative to the running mean (at
        10⁻⁶ of it, and at 10⁻²⁰ where both are 0; 1 before any statistics), so that it imposes no unit of its own:
        a bonus of order 10⁻⁶ is normalised as one of order 1 is. (An absolute floor, such as a variance of at least
        10⁻⁸, would silently cap every bonus whose spread is below 10⁻⁴.)"""
        if self.reward_rms is None:
            raise RuntimeError("bonus_scale needs normalize=True.")
        rms = self.reward_rms
        scale = rms.var.clamp_min(0.0).sqrt().clamp_min(1e-6 * rms.mean.abs()).clamp_min(1e-20)
        # no statistics yet (update_statistics was False from the start): no scaling; torch.where, not a host sync
        return torch.where(rms.count > 0, scale, torch.ones_like(scale))

    def extra_repr(self) -> str:
        scale = ""
        if self.reward_rms is not None:
            scale = f", normalize=True, normalize_decay={self.reward_rms.decay}, normalized_clip={self.normalized_clip}"
        return f"eta={self.eta}, dkl_max={self.dkl_max}, source={self.source!r}, coefficient={self.coefficient}{scale}"


def _default_gaussian(kind: str, modality: str) -> tuple[NestedKey, NestedKey]:
    make = keys.posterior if kind == "posterior" else keys.prior
    return keys.next_key(make(modality, "loc")), keys.next_key(make(modality, "scale"))


def _strip_next(key: NestedKey, what: str) -> NestedKey:
    key = keys.as_tuple(unravel_key(key))
    if key[0] != "next" or len(key) < 2:
        raise ValueError(f"In an environment pipeline every {what} key must live under 'next', got {key!r}.")
    return unravel_key(key[1:])


class KLCuriosityTransform(Transform):
    """:class:`KLCuriosity` as a TorchRL ``Transform``, for replay buffers and environment pipelines.

    * **Replay buffer** (``rb.append_transform(t)``; recommended off-policy): on every ``rb.sample()``
      :meth:`forward` runs ``world_model`` (if given) on the sampled batch under ``torch.no_grad()`` and writes the
      curiosity entries. The bonus is then recomputed with the *current* world model, never stale.
    * **Environment** (``TransformedEnv(env, t)``): on every step, ``_step`` builds the transition (root o_t,
      a_t and the new ``"next"`` entries), runs ``world_model`` on a copy, and adds exactly two entries to the step's
      output: the intrinsic reward and the total reward (``intrinsic_reward_key`` and ``total_reward_key`` without
      their leading ``"next"``). Both are registered in the observation spec, with the reward's shape, and are 0 at
      a reset, as ``RewardSum``'s episode reward is. The reward spec is left as it is, so ``env.reward_key`` is still
      the task's reward and ``RewardSum()`` sums the task's return. A loss reads the total through
      ``set_keys(reward="total_reward")``. The per-modality terms are logging entries for replay batches and are not
      written in an environment.

    The world model's intermediate outputs (posterior, prior, ...) stay in a scratch copy: only the curiosity keys
    reach the caller. The transform does not change the world model's train/eval mode; put it in the mode you
    want (eval for BatchNorm running statistics).

    Args:
        curiosity: a :class:`KLCuriosity`, or a preset name / η mapping to build one from ``curiosity_kwargs``.

    Keyword Args:
        world_model: optional ``TensorDictModuleBase`` run first; it must write the keys ``curiosity`` reads.
        ``**curiosity_kwargs``: forwarded to :class:`KLCuriosity` when ``curiosity`` is not an instance.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import ReplayBuffer, LazyTensorStorage
        >>> t = KLCuriosityTransform({"state": 1.0}, kl_keys={"state": ("next", "kl")})
        >>> rb = ReplayBuffer(storage=LazyTensorStorage(10), batch_size=4)
        >>> _ = rb.append_transform(t)
        >>> _ = rb.extend(TensorDict({"next": {"kl": torch.full((10, 1), 2.0), "reward": torch.ones(10, 1)}}, [10]))
        >>> rb.sample()["next", "total_reward"].squeeze(-1)
        tensor([2., 2., 2., 2.])
    """

    def __init__(
        self,
        curiosity: KLCuriosity | str | Mapping[str, float] = "all",
        *,
        world_model: TensorDictModuleBase | None = None,
        **curiosity_kwargs,
    ) -> None:
        if isinstance(curiosity, KLCuriosity):
            if curiosity_kwargs:
                raise TypeError(f"Pass either a KLCuriosity or its keyword arguments, not both: {curiosity_kwargs}.")
        else:
            curiosity = KLCuriosity(curiosity, **curiosity_kwargs)
        if curiosity.total_reward_key is None:
            raise ValueError("KLCuriosityTransform needs a total_reward_key (the summed reward a loss reads).")
        # In an environment the transform adds exactly these two entries of a step's "next" tensordict.
        env_keys = [
            _strip_next(curiosity.intrinsic_reward_key, "output"),
            _strip_next(curiosity.total_reward_key, "output"),
        ]
        super().__init__(in_keys=[], out_keys=env_keys)
        self.curiosity = curiosity
        self.world_model = world_model

    def _compute(self, tensordict: TensorDictBase) -> TensorDictBase:
        scratch = tensordict.copy()
        with torch.no_grad():
            if self.world_model is not None:
                scratch = self.world_model(scratch)
            scratch = self.curiosity(scratch)
        return scratch

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Replay-buffer / offline use: write the curiosity entries into ``tensordict`` (keys as configured)."""
        scratch = self._compute(tensordict)
        for key in self.curiosity.out_keys:
            tensordict.set(key, scratch.get(key))
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        transition = tensordict.exclude("next")
        transition.set("next", next_tensordict.copy())
        scratch = self._compute(transition)
        for key in (self.curiosity.intrinsic_reward_key, self.curiosity.total_reward_key):
            next_tensordict.set(_strip_next(key, "output"), scratch.get(key))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        shape, device = self._reward_shape()
        for key in self.out_keys:
            tensordict_reset.set(key, torch.zeros(shape, device=device, dtype=torch.float32))
        return tensordict_reset

    def _reward_shape(self) -> tuple[torch.Size, torch.device | None]:
        """Shape and device of the task's reward, which the two entries copy."""
        parent = self.parent
        reward_spec = parent.full_reward_spec if parent is not None else None
        if reward_spec is None:
            raise RuntimeError("KLCuriosityTransform needs a parent environment to build its specs.")
        reward_key = _strip_next(self.curiosity.reward_key, "reward")
        candidates = [reward_key, *parent.reward_keys]
        for key in candidates:
            if key in reward_spec.keys(True, True):
                return reward_spec[key].shape, reward_spec[key].device
        raise KeyError(f"KLCuriosityTransform: the reward {reward_key!r} is not in the reward spec {reward_spec}.")

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape, device = self._reward_shape()
        for key in self.out_keys:
            observation_spec[key] = Unbounded(shape=shape, device=device, dtype=torch.float32)
        return observation_spec
