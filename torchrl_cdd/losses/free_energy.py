"""FreeEnergyLoss: the world model's evidence free energy F, per modality (paper Eq. 1 / S3; reference_code.rst §4.2).

.. math::

    F = \\sum_m \\beta_m \\, \\overline{D_{KL}}[q_m(z_t) \\| p_m(z_t)]
        \\; + \\; \\sum_m \\upsilon_m \\, \\mathrm{NLL}_m(o^m_{t+1} \\mid h_t, a_t),

averaged over the valid frames / steps of a padded episode batch. The complexity (first sum) is the KL between the
posterior and the prior of each modality's latent, averaged over the latent dimensions, on every frame 0..T of the
episode; the accuracy (second sum) is the negative log-likelihood of the next observation under the decoder:
Bernoulli (binary cross-entropy) for vision, Gaussian with fixed variance (mean squared error) for touch and
proprioception, categorical (cross-entropy over the 3 tokens) for the command and feedback voices.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.envs.utils import ExplorationType
from torchrl.objectives import LossModule

from torchrl_cdd import keys
from torchrl_cdd.modules.modalities import PAPER_MODALITIES, Likelihood, Modality

__all__ = ["FreeEnergyLoss", "BETA", "UPSILON", "LIKELIHOODS", "Likelihood"]

#: Complexity weights β_m of the paper's modalities (reference_code.rst §4.2; the modality table).
BETA: dict[str, float] = {m.name: m.beta for m in PAPER_MODALITIES}
#: Accuracy weights υ_m (reference_code.rst §4.2: vision_scaler 5, touch_scaler 0.3, prop_scaler 0.01, voice_scaler 3).
UPSILON: dict[str, float] = {m.name: m.upsilon for m in PAPER_MODALITIES}
#: The decoder likelihood of each of the paper's modalities (reference_code.rst §4.2).
LIKELIHOODS: dict[str, Likelihood] = {m.name: m.likelihood for m in PAPER_MODALITIES}


def _as_tuple(key: NestedKey) -> tuple[str, ...]:
    return (key,) if isinstance(key, str) else tuple(key)


class FreeEnergyLoss(LossModule):
    """Per-modality complexity β_m·KL and accuracy υ_m·NLL of a world model over padded episodes (paper Eq. 1/S3).

    The loss runs ``world_model`` on (a shallow copy of) the ``[B, T]`` episode batch. The world model must write,
    per modality m (``torchrl_cdd.modules`` contract, see ``docs/keys.rst``):

    * ``("kl", m)`` [B, T, 1] for frames 0..T-1 and ``("next", "kl", m)`` [B, T, 1] for frames 1..T: KL(q || p)
      averaged over the latent dimensions (reference_code.rst §3.2, §4.2);
    * ``("prediction", m)`` [B, T, ...]: the decoder's prediction of ``("next", m)`` from (h_t, enc(a_t));
      probabilities in [0, 1] for ``"bernoulli"``, values for ``"mse"``, logits ``[..., n_tokens, vocab]`` for
      ``"categorical"`` (targets are int64 token ids);
    * ``hidden`` (h_t) and ``("next", "hidden")`` (h_{t+1}).

    **Complexity** of m: β_m × the mean of the KL over the *valid frames*: frame 0 (root, ``("kl", m)[:, 0]``) and
    frame t+1 (``("next", "kl", m)[:, t]``) of every valid step t. **Accuracy** of m: υ_m × the mean over the valid
    steps t of the NLL of ``("next", m)`` at t: binary cross-entropy averaged over C, H, W (vision), squared error
    averaged over the features (touch, proprioception), cross-entropy averaged over the 3 token positions (voices).

    Padding: valid steps come from TorchRL's ``loss_mask_key`` (``"auto"``: ``("collector", "mask")``; absent:
    every step is valid). By default the means run over valid entries only, so padding never dilutes the loss. The
    reference divides by all B·T (accuracy) and B·(T+1) (complexity) entries instead (reference_code.rst §7, quirk #8):
    ``reference_padding_dilution=True`` reproduces that. ``reduction="sum"`` sums the valid entries;
    ``reduction="none"`` returns per-frame complexity ``[B, T+1]`` (frame 0 first) and per-step accuracy ``[B, T]``,
    zero where invalid.

    Outputs: ``loss_complexity_<m>`` and ``loss_accuracy_<m>`` for every m, and (for ``"mean"`` / ``"sum"``) the
    unweighted logging scalars ``kl_<m>`` and ``nll_<m>`` (means over the valid frames and steps, whatever the
    reduction and the padding dilution) and the total ``free_energy`` (all detached).

    Side effect (for the SAC loss and the curiosity): it writes the *detached* ``hidden``, ``("next", "hidden")``,
    ``("kl", m)`` and ``("next", "kl", m)`` into the input tensordict. Every other world-model output stays in the
    copy.

    Sampling: the free energy's expectation over q (paper Eq. S3) is estimated with reparameterised posterior
    samples, so the loss runs under ``ExplorationType.RANDOM`` (``deterministic_sampling_mode``), not TorchRL's
    loss default ``DETERMINISTIC``.

    Args:
        world_model: a ``TensorDictModuleBase`` writing the keys above.

    Keyword Args:
        beta: β_m per modality (default: the world model's modality table, ``world_model.modality_table``, where it
            has one, else :data:`BETA`, the paper's; reference_code.rst §4.2). Its keys are the modalities of the loss.
        upsilon: υ_m per modality (default: the same table's, or :data:`UPSILON`); same keys as ``beta``.
        likelihoods: the NLL of each modality (default: the same table's, or :data:`LIKELIHOODS`).
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"``.
        reference_padding_dilution: divide by every entry, padding included (quirk #8). Default ``False``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> class TouchModel(torch.nn.Module):  # a toy "world model" with one modality
        ...     def __init__(self):
        ...         super().__init__()
        ...         self.w = torch.nn.Parameter(torch.zeros(16))
        ...     def forward(self, h, nh):
        ...         kl = self.w.pow(2).mean().expand(*h.shape[:-1], 1)
        ...         return kl, kl, torch.sigmoid(self.w).expand(*h.shape[:-1], 16), h, nh
        >>> wm = TensorDictModule(TouchModel(), in_keys=["hidden", ("next", "hidden")],
        ...     out_keys=[("kl", "touch"), ("next", "kl", "touch"), ("prediction", "touch"), "hidden",
        ...               ("next", "hidden")])
        >>> loss = FreeEnergyLoss(wm, beta={"touch": 0.1}, upsilon={"touch": 0.3})
        >>> batch = TensorDict({"hidden": torch.zeros(2, 5, 8),
        ...     "next": {"hidden": torch.zeros(2, 5, 8), "touch": torch.full((2, 5, 16), 0.5)}}, [2, 5])
        >>> out = loss(batch)
        >>> out["free_energy"]
        tensor(0.)
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable keys of :class:`FreeEnergyLoss`.

        Attributes:
            hidden: h_t at the root and h_{t+1} under ``"next"``. Defaults to ``"hidden"``.
            kl: prefix of the per-modality KL, ``(kl, m)`` and ``("next", kl, m)``. Defaults to ``"kl"``.
            prediction: prefix of the decoders' predictions ``(prediction, m)``. Defaults to ``"prediction"``.
            vision, touch, proprioception, command, feedback: the observation entries predicted (read under
                ``"next"``). Default to the modality names.
        """

        hidden: NestedKey = keys.HIDDEN
        kl: NestedKey = "kl"
        prediction: NestedKey = "prediction"
        vision: NestedKey = keys.VISION
        touch: NestedKey = keys.TOUCH
        proprioception: NestedKey = keys.PROPRIOCEPTION
        command: NestedKey = keys.COMMAND
        feedback: NestedKey = keys.FEEDBACK

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    deterministic_sampling_mode = ExplorationType.RANDOM

    def __init__(
        self,
        world_model: TensorDictModuleBase,
        *,
        beta: Mapping[str, float] | None = None,
        upsilon: Mapping[str, float] | None = None,
        likelihoods: Mapping[str, Likelihood] | None = None,
        reduction: Literal["mean", "sum", "none"] = "mean",
        reference_padding_dilution: bool = False,
    ) -> None:
        super().__init__()
        if reduction not in ("mean", "sum", "none"):
            raise ValueError(f"reduction must be 'mean', 'sum' or 'none', got {reduction!r}.")
        # defaults: the world model's own modality table (a CDDWorldModel's), else the paper's
        table = getattr(world_model, "modality_table", PAPER_MODALITIES)
        beta = dict({m.name: m.beta for m in table} if beta is None else beta)
        table_upsilon = {m.name: m.upsilon for m in table}
        upsilon = dict({m: table_upsilon[m] for m in beta if m in table_upsilon} if upsilon is None else upsilon)
        if set(beta) != set(upsilon):
            raise ValueError(
                f"beta and upsilon must name the same modalities, got {sorted(beta)} and {sorted(upsilon)}."
            )
        if not beta:
            raise ValueError("FreeEnergyLoss needs at least one modality.")
        likelihoods = {**{m.name: m.likelihood for m in table}, **(likelihoods or {})}
        for m in beta:
            if m not in likelihoods:
                raise ValueError(f"No likelihood for modality {m!r}; pass likelihoods={{{m!r}: ...}}.")
            if likelihoods[m] not in ("bernoulli", "mse", "categorical"):
                raise ValueError(f"Unknown likelihood {likelihoods[m]!r} for {m!r}.")
            for name, weights in (("beta", beta), ("upsilon", upsilon)):
                if not float(weights[m]) >= 0.0:
                    raise ValueError(f"{name}[{m!r}] must be non-negative, got {weights[m]}.")
        self.world_model = world_model
        self.modalities: tuple[str, ...] = tuple(beta)
        self.likelihoods: dict[str, Likelihood] = {m: likelihoods[m] for m in self.modalities}
        for m in self.modalities:
            self.register_buffer(f"beta_{m}", torch.tensor(float(beta[m])))
            self.register_buffer(f"upsilon_{m}", torch.tensor(float(upsilon[m])))
        self.reduction = reduction
        self.reference_padding_dilution = reference_padding_dilution

    @classmethod
    def from_modalities(
        cls, world_model: TensorDictModuleBase, modalities: Sequence[Modality], **kwargs: object
    ) -> FreeEnergyLoss:
        """The loss with each modality's β, υ and likelihood from a modality table
        (:mod:`~torchrl_cdd.modules.modalities`); ``kwargs`` are the other keywords."""
        return cls(
            world_model,
            beta={m.name: m.beta for m in modalities},
            upsilon={m.name: m.upsilon for m in modalities},
            likelihoods={m.name: m.likelihood for m in modalities},
            **kwargs,
        )

    # ------------------------------------------------------------------------------------------------ keys
    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def observation_key(self, modality: str) -> NestedKey:
        """The observation entry of ``modality`` (read under ``"next"``)."""
        return getattr(self.tensor_keys, modality, modality)

    def kl_key(self, modality: str, *, next: bool = False) -> NestedKey:
        key = (*_as_tuple(self.tensor_keys.kl), modality)
        return ("next", *key) if next else key

    def prediction_key(self, modality: str) -> NestedKey:
        return (*_as_tuple(self.tensor_keys.prediction), modality)

    @property
    def in_keys(self) -> list[NestedKey]:
        return [("next", *_as_tuple(self.observation_key(m))) for m in self.modalities]

    @property
    def out_keys(self) -> list[NestedKey]:
        out = [f"loss_{kind}_{m}" for m in self.modalities for kind in ("complexity", "accuracy")]
        if self.reduction != "none":
            out += [f"{kind}_{m}" for m in self.modalities for kind in ("kl", "nll")] + ["free_energy"]
        return out

    # -------------------------------------------------------------------------------------------- helpers
    def _mask(self, tensordict: TensorDictBase) -> torch.Tensor:
        if tensordict.batch_dims < 1:
            raise ValueError("FreeEnergyLoss needs a batch with a time dimension (last batch dim), got batch [].")
        found = keys.find_mask(tensordict, self._loss_mask_keys())
        if found is None:
            return torch.ones(tensordict.batch_size, dtype=torch.bool, device=tensordict.device)
        mask_key, mask = found
        mask = mask.bool()
        while mask.ndim > tensordict.batch_dims and mask.shape[-1] == 1:
            mask = mask.squeeze(-1)
        if mask.shape != tensordict.batch_size:
            raise ValueError(
                f"FreeEnergyLoss: mask {mask_key!r} has shape {tuple(mask.shape)}, expected the batch shape "
                f"{tuple(tensordict.batch_size)}."
            )
        return mask

    def _reduce(self, values: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        values = torch.where(valid, values, torch.zeros_like(values))
        if self.reduction == "none":
            return values
        total = values.sum()
        if self.reduction == "sum":
            return total
        count = valid.numel() if self.reference_padding_dilution else valid.sum().clamp_min(1)
        return total / count

    def _nll(self, modality: str, prediction: torch.Tensor, target: torch.Tensor, batch_dims: int) -> torch.Tensor:
        likelihood = self.likelihoods[modality]
        if likelihood == "categorical":
            if target.is_floating_point():
                raise TypeError(
                    f"FreeEnergyLoss: the {modality!r} target must hold integer token ids, got {target.dtype}."
                )
            if prediction.shape[:-1] != target.shape:
                raise ValueError(
                    f"FreeEnergyLoss: {modality!r} logits {tuple(prediction.shape)} do not match token ids "
                    f"{tuple(target.shape)} (expected logits [..., n_tokens, vocab])."
                )
            nll = F.cross_entropy(prediction.flatten(0, -2), target.flatten().long(), reduction="none")
            return nll.view(target.shape).flatten(batch_dims).mean(-1)
        if prediction.shape != target.shape:
            raise ValueError(
                f"FreeEnergyLoss: prediction of {modality!r} has shape {tuple(prediction.shape)} but the target has "
                f"{tuple(target.shape)}."
            )
        target = target.to(prediction.dtype)
        if likelihood == "bernoulli":
            nll = F.binary_cross_entropy(prediction, target, reduction="none")
        else:
            nll = (prediction - target).pow(2)
        return nll.flatten(batch_dims).mean(-1)

    # -------------------------------------------------------------------------------------------- forward
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Run the world model, compute F's terms, and write the detached latents and KL back into the input."""
        mask = self._mask(tensordict)
        batch_dims = tensordict.batch_dims
        work = self.world_model(tensordict.copy())
        if work is None:
            raise RuntimeError("FreeEnergyLoss: the world model returned None instead of a tensordict.")
        frame0_valid = mask[..., :1]
        frames_valid = torch.cat([frame0_valid, mask], dim=-1)  # frame 0, then frame t+1 of each step t

        out: dict[str, torch.Tensor] = {}
        free_energy = torch.zeros((), device=mask.device)
        write_back: dict[NestedKey, torch.Tensor] = {}
        for m in self.modalities:
            kl_root = keys.require(work, self.kl_key(m), "FreeEnergyLoss", "KL of frames 0..T-1")
            kl_next = keys.require(work, self.kl_key(m, next=True), "FreeEnergyLoss", "KL of frames 1..T")
            for key, kl in ((self.kl_key(m), kl_root), (self.kl_key(m, next=True), kl_next)):
                if kl.shape != (*tensordict.batch_size, 1):
                    raise ValueError(
                        f"FreeEnergyLoss: {key!r} has shape {tuple(kl.shape)}, expected "
                        f"{(*tensordict.batch_size, 1)} (dim-averaged KL)."
                    )
                write_back[key] = kl.detach()
            kl_frames = torch.cat([kl_root[..., :1, 0], kl_next[..., 0]], dim=-1)  # [B, T+1]
            complexity = self._reduce(kl_frames, frames_valid)

            prediction = keys.require(work, self.prediction_key(m), "FreeEnergyLoss", f"prediction of {m}")
            target_key = ("next", *_as_tuple(self.observation_key(m)))
            target = keys.require(tensordict, target_key, "FreeEnergyLoss", f"observation {m} at t+1")
            nll = self._nll(m, prediction, target, batch_dims)
            accuracy = self._reduce(nll, mask)

            beta, upsilon = getattr(self, f"beta_{m}"), getattr(self, f"upsilon_{m}")
            out[f"loss_complexity_{m}"] = beta * complexity
            out[f"loss_accuracy_{m}"] = upsilon * accuracy
            if self.reduction != "none":  # logging: means over the valid entries, whatever the loss's reduction
                out[f"kl_{m}"] = _valid_mean(kl_frames, frames_valid)
                out[f"nll_{m}"] = _valid_mean(nll, mask)
                free_energy = free_energy + (beta * complexity + upsilon * accuracy).detach()
        if self.reduction != "none":
            out["free_energy"] = free_energy

        hidden_key = self.tensor_keys.hidden
        next_hidden_key = ("next", *_as_tuple(hidden_key))
        write_back[hidden_key] = keys.require(work, hidden_key, "FreeEnergyLoss", "h_t").detach()
        write_back[next_hidden_key] = keys.require(work, next_hidden_key, "FreeEnergyLoss", "h_{t+1}").detach()
        for key, value in write_back.items():
            tensordict.set(key, value)
        return TensorDict(out, batch_size=[])


def _valid_mean(values: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """The detached mean of ``values`` over the entries where ``valid`` is set (0 if none)."""
    values = values.detach()
    return torch.where(valid, values, torch.zeros_like(values)).sum() / valid.sum().clamp_min(1)
