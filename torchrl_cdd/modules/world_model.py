"""The forward model over a batch of whole episodes: encoders, VRNN rollout and decoders (docs/keys.rst).

:class:`CDDWorldModel` is a :class:`~tensordict.nn.TensorDictModuleBase` that reads the collector's padded layout,
``[B, T]`` with ``("collector", "mask")`` (each row starts at an episode start), and builds T + 1 frames:

* frame 0 is the root observation at t = 0, frame t + 1 is ``("next", m)`` at t (so padding never leaks in);
* the previous action of frame 0 is ``prev_action[:, 0]`` (zero at an episode start), of frame t + 1 ``action[:, t]``;
* frame 0 is valid where step 0 is, frame t + 1 where step t is.

Encoders and decoders run in one batched call each. With ``fidelity="reference"`` (default) they see every frame,
padding included, as the reference does: its buffer feeds the padded zeros to its BatchNorms, so their batch
statistics include them. With ``"improved"`` they see the valid frames only, so the statistics are those of real
data. It writes,
for every modality m (reference_code.rst §3.2, §3.3, §4.2):

* ``hidden`` = h_t (frame t) and ``("next", "hidden")`` = h_{t+1} (frame t + 1), ``[B, T, 256]``;
* ``("posterior", m, "loc" | "scale")``, ``("prior", m, ...)``, ``("latent", m)``, ``("kl", m)`` ``[B, T, ...]`` for
  frames 0..T-1 at the root and frames 1..T under ``"next"``; the KL is averaged over the latent dimensions;
* ``("prediction", m)`` ``[B, T, ...]``: the decoders' prediction of ``("next", m)`` from (h_t, enc(a_t)).

Under ``torch.vmap`` (stacked world models, one per robot; ``tests/test_vmap.py``) it needs ``fidelity="reference"``,
skips the checks that read values, and gives each stacked model its own numbers (docs/scaling.rst).

At padded positions every output is neutral: zeros, except the scales (ones, i.e. the posterior equals the prior
N(0, I) there and the KL is zero). Sums over time therefore need no mask for the KL; the losses mask anyway.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from torchrl_cdd import keys
from torchrl_cdd.fidelity import Fidelity, FidelityFlags, fidelity_flags
from torchrl_cdd.modules._utils import check_episode_batch
from torchrl_cdd.modules.encoders import DROPOUT
from torchrl_cdd.modules.modalities import (
    PAPER_MODALITIES,
    Modality,
    check_modalities,
    make_observation_decoders,
    make_observation_encoders,
    modality_names,
)
from torchrl_cdd.modules.sizes import WorldModelSizes
from torchrl_cdd.modules.vrnn import SCALE_MAX, SCALE_MIN, VRNN
from torchrl_cdd.tensor_ops import (
    can_read_values,
    gather_valid,
    scatter_valid,
    shortcut_reads_allowed,
    value_checks_on,
)

__all__ = ["CDDWorldModel", "OBSERVATION_SHAPES", "observation_shapes"]


def observation_shapes(
    sizes: WorldModelSizes = WorldModelSizes(), modalities: Sequence[Modality] = PAPER_MODALITIES
) -> dict[str, tuple[tuple[int, ...], str]]:
    """Each modality's observation shape and dtype kind (``"float"`` or ``"int"``) with ``sizes``: what a model
    checks its batches against (docs/keys.rst)."""
    return {m.name: (m.observation_shape(sizes), m.dtype_kind) for m in modalities}


#: The paper's observation shapes and dtype kinds (docs/keys.rst).
OBSERVATION_SHAPES: dict[str, tuple[tuple[int, ...], str]] = observation_shapes()


def _per_frame_keys(modalities: Sequence[str], prefix: tuple[str, ...] = ()) -> list[NestedKey]:
    out: list[NestedKey] = []
    for m in modalities:
        out += [
            prefix + keys.posterior(m, "loc"),
            prefix + keys.posterior(m, "scale"),
            prefix + keys.prior(m, "loc"),
            prefix + keys.prior(m, "scale"),
            prefix + keys.latent(m),
            prefix + keys.kl(m),
        ]
    return out


class CDDWorldModel(TensorDictModuleBase):
    """Per-modality VRNN forward model of the paper (Materials and Methods; Tables S2-S7; reference_code.rst §3).

    Args:
        sizes: every size of the model (:class:`~torchrl_cdd.modules.sizes.WorldModelSizes`; the paper's by
            default: images (4, 16, 16), encodings (128, 20, 4, 256, 8), latents (128, 20, 4, 256, 16), h 256).
        modalities: the modality table (:data:`~torchrl_cdd.modules.modalities.PAPER_MODALITIES` by default): one
            encoder, latent and decoder per entry, built in its order.
        dropout: dropout probability (0.001).
        agent_voice: reproduce the reference's layer shapes with the robot's own (always-silent) voice as an extra
            input to every prior/posterior head (see :class:`~torchrl_cdd.modules.vrnn.VRNN`). Default ``False``.
        scale_min, scale_max: σ clamp of every Gaussian head (e^-20, e^2).
        fidelity: ``"reference"`` (default): the encoders' and decoders' BatchNorm statistics include the padded
            frames, and (without ``agent_voice``) the prior/posterior heads start from the reference's initial
            distribution (:class:`~torchrl_cdd.modules.vrnn.VRNN`); ``"improved"``: valid frames only, and
            Xavier-normal on each head's own fan-in.

    Example:
        >>> wm = CDDWorldModel()
        >>> td = wm(batch)  # batch: [B, T] padded episodes, see docs/keys.rst
        >>> td["next", "kl", "vision"].shape  # [B, T, 1]
    """

    def __init__(
        self,
        sizes: WorldModelSizes = WorldModelSizes(),
        *,
        modalities: Sequence[Modality] = PAPER_MODALITIES,
        dropout: float = DROPOUT,
        agent_voice: bool = False,
        scale_min: float = SCALE_MIN,
        scale_max: float = SCALE_MAX,
        fidelity: Fidelity | FidelityFlags = "reference",
    ) -> None:
        super().__init__()
        self.fidelity = fidelity_flags(fidelity)
        self.sizes = sizes
        #: the modality table the model was built from
        self.modality_table = table = check_modalities(modalities)
        self.modalities = modality_names(table)
        self.observation_shapes = observation_shapes(sizes, table)
        self.action_size = sizes.action_size
        self.hidden_size = sizes.hidden_size

        self.encoders = make_observation_encoders(sizes, dropout=dropout, modalities=table)
        self.vrnn = VRNN(
            sizes,
            modalities=table,
            agent_voice=agent_voice,
            scale_min=scale_min,
            scale_max=scale_max,
            dropout=dropout,
            fidelity=self.fidelity,
        )
        self.decoders = make_observation_decoders(
            sizes, in_features=sizes.hidden_size + sizes.action_embedding, dropout=dropout, modalities=table
        )
        names = self.modalities
        self.in_keys = (
            list(names) + [("next", m) for m in names] + [keys.PREV_ACTION, keys.ACTION, keys.IS_INIT, keys.MASK]
        )
        self.out_keys = (
            [keys.HIDDEN, ("next", keys.HIDDEN)]
            + _per_frame_keys(names)
            + _per_frame_keys(names, ("next",))
            + [keys.prediction(m) for m in names]
        )

    @property
    def action_encoder(self) -> nn.Module:
        """enc(a): shared by the VRNN's conditions and the decoders' inputs (reference_code.rst §3.1)."""
        return self.vrnn.action_encoder

    # ----------------------------------------------------------------------------------------------------------
    def _check_inputs(self, td: TensorDictBase) -> tuple[int, int]:
        return check_episode_batch(
            td, owner="CDDWorldModel", observation_shapes=self.observation_shapes, action_size=self.action_size
        )

    def forward(self, tensordict: TensorDictBase, *, noise: Mapping[str, torch.Tensor] | None = None) -> TensorDictBase:
        """Run the forward model over the episodes in ``tensordict`` and write the outputs into it.

        Args:
            tensordict: ``[B, T]`` episodes (docs/keys.rst).
            noise: optional ε per modality, ``[B, T + 1, d_m]`` (one row per frame); drawn otherwise.
        """
        b, t = self._check_inputs(tensordict)
        td = tensordict
        mask, frame_valid, frame_init = self._frame_layout(td, b, t)
        embeddings, all_valid = self._encode(td, frame_valid, b, t)
        prev_actions = torch.cat([td.get(keys.PREV_ACTION)[:, :1], td.get(keys.ACTION)], dim=1)
        # rows restart at frame 0 only (one episode per row): no read of where they restart
        out = self.vrnn.rollout(prev_actions, embeddings, is_init=frame_init, noise=noise, restart_frames=(0,))
        predictions = self._decode(out, mask, b, t)
        self._write(td, out, predictions, frame_valid, all_valid, t)
        return td

    def _frame_layout(
        self, td: TensorDictBase, b: int, t: int
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """The steps' mask ``[B, T]``, the T + 1 frames' validity ``[B, T + 1]`` (frame 0 valid where step 0 is,
        frame t + 1 where step t is) and the frames' ``is_init`` (set at frame 0 only; ``None`` without it).

        Raises:
            ValueError: ``is_init`` is set at a valid step t > 0 (a row that does not hold one episode).
        """
        mask = td.get(keys.MASK, None)
        if mask is None:
            mask = torch.ones(b, t, dtype=torch.bool, device=td.get(keys.ACTION).device)
        else:
            mask = mask.reshape(b, t).bool()
        frame_valid = torch.cat([mask[:, :1], mask], dim=1)  # [B, T + 1]
        is_init = td.get(keys.IS_INIT, None)
        if is_init is None:
            return mask, frame_valid, None
        is_init = is_init.reshape(b, t).bool()
        if value_checks_on() and can_read_values(is_init) and bool((is_init[:, 1:] & mask[:, 1:]).any()):
            raise ValueError(
                "CDDWorldModel expects one episode per row (the collector's padded layout, rows starting at an "
                "episode start), but 'is_init' is set at a valid step t > 0"
            )
        return mask, frame_valid, torch.cat([is_init[:, :1], torch.zeros_like(is_init)], dim=1)

    def _encode(
        self, td: TensorDictBase, frame_valid: torch.Tensor, b: int, t: int
    ) -> tuple[dict[str, torch.Tensor], bool]:
        """e_{t,m} of the T + 1 frames of every modality (reference_code.rst §3.1), ``[B, T + 1, e_m]``, and
        whether every frame is valid (``False`` where it is not read:
        :func:`~torchrl_cdd.tensor_ops.shortcut_reads_allowed`).

        One batched call per modality, over the valid frames only ("improved") or over every frame, padding
        included, as the reference (its BatchNorm statistics then include the padded zeros).
        """
        readable = can_read_values(frame_valid)
        if not readable and not torch.compiler.is_compiling() and not self.fidelity.batchnorm_over_padding:
            raise ValueError(
                "CDDWorldModel under torch.vmap needs the fidelity flag batchnorm_over_padding (fidelity='reference'): "
                "without it each network's valid "
                "frames, whose number differs from network to network"
            )
        # unknown where values cannot be read, or not read where a read waits for the device: then mask as if
        # some frame were padded (the same numbers)
        all_valid = shortcut_reads_allowed(frame_valid) and bool(frame_valid.all())
        every_frame = all_valid or self.fidelity.batchnorm_over_padding
        frame_index = None if every_frame else frame_valid.reshape(-1).nonzero().squeeze(1)
        embeddings = {}
        for m in self.modalities:
            frames = torch.cat([td.get(m)[:, :1], td.get(("next", m))], dim=1)
            encoded = self.encoders[m](gather_valid(frames, frame_index))
            embeddings[m] = scatter_valid(encoded, frame_index, (b, t + 1))
        return embeddings, all_valid

    def _decode(
        self, out: Mapping[NestedKey, torch.Tensor], mask: torch.Tensor, b: int, t: int
    ) -> dict[str, torch.Tensor]:
        """The decoders' prediction of ``("next", m)`` from (h_t, enc(a_t)) (reference_code.rst §3.3), ``[B, T, ...]``,
        over the valid steps only or (reference) every step."""
        every_step = self.fidelity.batchnorm_over_padding or (shortcut_reads_allowed(mask) and bool(mask.all()))
        step_index = None if every_step else mask.reshape(-1).nonzero().squeeze(1)
        dec_in = torch.cat([out[keys.HIDDEN][:, :t], out["action_embedding"][:, 1:]], dim=-1)
        dec_in = gather_valid(dec_in, step_index)
        return {m: scatter_valid(self.decoders[m](dec_in), step_index, (b, t)) for m in self.modalities}

    def _write(
        self,
        td: TensorDictBase,
        out: Mapping[NestedKey, torch.Tensor],
        predictions: Mapping[str, torch.Tensor],
        frame_valid: torch.Tensor,
        all_valid: bool,
        t: int,
    ) -> None:
        """Write frames 0..T-1 at the root and frames 1..T under ``"next"``, and the predictions; neutral values
        (zeros, ones for the scales) at padded frames."""
        valid = frame_valid.unsqueeze(-1)
        for key in [keys.HIDDEN, *_per_frame_keys(self.modalities)]:
            value = out[key]
            if not all_valid:
                neutral = 1.0 if key[-1] == "scale" else 0.0
                value = torch.where(
                    valid, value, torch.full_like(value, neutral) if neutral else torch.zeros_like(value)
                )
            td.set(key, value[:, :t])
            td.set(("next", key) if isinstance(key, str) else ("next", *key), value[:, 1:])
        for m in self.modalities:
            td.set(keys.prediction(m), predictions[m])
