"""The variational RNN: one Gaussian latent per modality and a GRU core (paper Algorithm 1; reference_code.rst §3.2).

At frame t (``h_{t-1}`` the carried belief, ``a_{t-1}`` the previous action, ``e_{t,m}`` the encoding of o_{t,m}):

* condition ``c_t = [h_{t-1}, enc(a_{t-1})]`` (264; 520 with the reference's agent voice, see ``agent_voice``);
* prior ``p(z_{t,m} | c_t)`` and posterior ``q(z_{t,m} | c_t, e_{t,m})`` for each modality with a learned prior
  (the paper's vision, touch, proprioception and feedback): ``μ = tanh(Linear)``, ``σ = softplus(Linear)`` clamped to
  ``[e^-20, e^2]``;
* a modality with a ``standard_normal`` prior (the paper's command) has the posterior ``q(z_{t,c} | e_{t,c})``, which
  sees its encoding only (a "PB-like" 16-d vector), and the prior N(0, I);
* ``z_{t,m} = μ^q + σ^q · ε`` (reparameterised), ``h_t = GRU(h_{t-1}, [z_v, z_ta, z_p, z_fw, z_cw])`` (424 → 256):
  the learned-prior latents in the table's order, then the fixed-prior ones (:attr:`VRNN.core_order`). The
  reference's hand-written GRU with τ = 1 equals :class:`torch.nn.GRUCell`.

The modalities are those of a modality table (:mod:`~torchrl_cdd.modules.modalities`; the paper's by default).

KL(q ‖ p) is analytic, per dimension, then **averaged over the latent dimensions** (reference_code.rst §3.2, §4.2).

Two forms share the parameters: :meth:`VRNN.step` (one frame; acting) and :meth:`VRNN.rollout` (``[B, T]``
frames; training), which zeroes the belief and the previous action wherever ``is_init`` is set. For speed the
rollout computes everything that does not depend on the recurrence (the posterior's observation term, the action
term, the command posterior, the priors and the KLs) in batched calls outside the time loop; inside the loop only
``h_{t-1} @ W_h``, the posterior squashing, the sample and the GRU cell remain. Both forms give the same numbers.

Outputs use the key schema of :mod:`torchrl_cdd.keys`: ``("posterior", m, "loc" | "scale")``, ``("prior", m, ...)``,
``("latent", m)``, ``("kl", m)``, ``"hidden"`` (h_t) and ``"belief"`` (the h_{t-1} actually used, after resets).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence

import torch
import torch.nn.functional as F
from tensordict.utils import NestedKey
from torch import nn

from torchrl_cdd import keys
from torchrl_cdd.fidelity import Fidelity, FidelityFlags, fidelity_flags
from torchrl_cdd.language import SILENCE, VOICE_LENGTH
from torchrl_cdd.modules._utils import check_features, gru_cell, xavier_normal_blocks_
from torchrl_cdd.modules.encoders import DROPOUT, ActionEncoder, VoiceEncoder
from torchrl_cdd.modules.modalities import PAPER_MODALITIES, Modality, check_modalities, modality_names
from torchrl_cdd.modules.sizes import WorldModelSizes
from torchrl_cdd.tensor_ops import gaussian_kl, shortcut_reads_allowed, standard_normal_kl

__all__ = ["VRNN", "SCALE_MIN", "SCALE_MAX", "STATE_MODALITIES", "CORE_ORDER"]

#: σ bounds of every Gaussian head (reference_code.rst §3, ``std_min`` / ``std_max``).
SCALE_MIN = math.exp(-20.0)
SCALE_MAX = math.exp(2.0)

#: The paper's modalities whose prior and posterior are conditioned on (h_{t-1}, enc(a_{t-1})).
STATE_MODALITIES: tuple[str, ...] = modality_names(m for m in PAPER_MODALITIES if m.prior == "learned")
#: Order in which the paper's samples are concatenated into the GRU core's input (reference_code.rst §3.2:
#: 128 + 20 + 4 + 256 + 16).
CORE_ORDER: tuple[str, ...] = STATE_MODALITIES + modality_names(
    m for m in PAPER_MODALITIES if m.prior == "standard_normal"
)


class VRNN(nn.Module):
    """Per-modality priors/posteriors and the GRU core of the forward model (reference_code.rst §3.2).

    The reference has two Linear layers (μ and σ) per head; here they are fused, one matrix for all the prior heads
    and one for the state part of all the posterior heads, with the observation part of each posterior kept as
    its own bias-free matrix (``posterior_embedding[m]``). The parameter count and the initial distribution
    (Xavier-normal per original layer, zero biases) are the reference's. A modality with a fixed N(0, I) prior has
    its posterior head ``<name>_posterior`` (the paper's ``command_posterior``).

    Args:
        sizes: the world model's sizes (:class:`~torchrl_cdd.modules.sizes.WorldModelSizes`); the VRNN reads the
            encoder output sizes e_m, the latent sizes d_m (128, 20, 4, 256, 16), the GRU core's width
            (``pvrnn_mtrnn_size`` 256), the action's dimensions (4) and enc(a)'s size (8).
        modalities: the modality table (:data:`~torchrl_cdd.modules.modalities.PAPER_MODALITIES` by default): the
            latents, their sizes and their priors.
        agent_voice: if ``True``, reproduce the reference's layer shapes: the robot's own voice output (always
            silence in the paper's "parenting" mode) is encoded by a third :class:`VoiceEncoder` and appended to
            every prior/posterior condition (264 → 520). Off by default: the paper's model has no such input.
        scale_min, scale_max: σ clamp (e^-20, e^2).
        dropout: dropout of the agent-voice encoder (only with ``agent_voice``).
        fidelity: with ``agent_voice=False``, ``"reference"`` (default) draws the prior/posterior heads' weights as
            if their condition still held the 256-wide silent voice encoding (fan-in 520 + e_m instead of 264 +
            e_m, reference_code.rst §3.2), the reference's initial distribution; ``"improved"`` uses the layers' own fan-in,
            so the weights start 1.22-1.38× wider.
    """

    def __init__(
        self,
        sizes: WorldModelSizes = WorldModelSizes(),
        *,
        modalities: Sequence[Modality] = PAPER_MODALITIES,
        agent_voice: bool = False,
        scale_min: float = SCALE_MIN,
        scale_max: float = SCALE_MAX,
        dropout: float = DROPOUT,
        fidelity: Fidelity | FidelityFlags = "reference",
    ) -> None:
        super().__init__()
        if not 0.0 < scale_min < scale_max:
            raise ValueError(f"need 0 < scale_min < scale_max, got {scale_min} and {scale_max}")
        table = check_modalities(modalities)
        self.sizes = sizes
        self.modalities = modality_names(table)
        #: the learned-prior modalities (fused heads) and the fixed-prior ones, in the table's order
        self.state_modalities = modality_names(m for m in table if m.prior == "learned")
        self.fixed_modalities = modality_names(m for m in table if m.prior == "standard_normal")
        #: the order of the latents in the GRU core's input
        self.core_order = self.state_modalities + self.fixed_modalities
        self.hidden_size = hidden_size = sizes.hidden_size
        self.action_size = sizes.action_size
        self.scale_min = float(scale_min)
        self.scale_max = float(scale_max)
        self.embedding_sizes: dict[str, int] = {m.name: m.embedding_size(sizes) for m in table}
        self.latent_sizes: dict[str, int] = {m.name: m.latent_size(sizes) for m in table}
        self._state_sizes = [self.latent_sizes[m] for m in self.state_modalities]
        self.state_latent = sum(self._state_sizes)  # D = 408 by default
        self.agent_voice = agent_voice

        self.action_encoder = ActionEncoder(in_features=sizes.action_size, out_features=sizes.action_embedding)
        self.agent_voice_encoder = (
            VoiceEncoder(out_features=sizes.voice_embedding, dropout=dropout, name="agent voice")
            if agent_voice
            else None
        )
        #: size of the condition c_t = [h_{t-1}, enc(a_{t-1})(, enc(agent voice))]
        self.condition_size = hidden_size + sizes.action_embedding + (sizes.voice_embedding if agent_voice else 0)
        #: the fan-in the prior/posterior heads' init assumes: with ``fidelity="reference"`` and no agent voice,
        #: the reference's, whose condition still held the silent voice encoding (reference_code.rst §3.2)
        silent_voice = fidelity_flags(fidelity).silent_voice_init and not agent_voice
        self._init_condition_size = self.condition_size + (sizes.voice_embedding if silent_voice else 0)

        d_total = self.state_latent
        # rows: [loc_v, loc_ta, loc_p, loc_fw, scale_v, scale_ta, scale_p, scale_fw]
        self.prior = nn.Linear(self.condition_size, 2 * d_total)
        self.posterior_condition = nn.Linear(self.condition_size, 2 * d_total)
        # rows: [loc_m, scale_m]
        self.posterior_embedding = nn.ModuleDict(
            {m: nn.Linear(self.embedding_sizes[m], 2 * self.latent_sizes[m], bias=False) for m in self.state_modalities}
        )
        for m in self.fixed_modalities:  # registered as <name>_posterior: the paper's command_posterior
            self.add_module(f"{m}_posterior", nn.Linear(self.embedding_sizes[m], 2 * self.latent_sizes[m]))
        fixed_latent = sum(self.latent_sizes[m] for m in self.fixed_modalities)
        self.core = nn.GRUCell(d_total + fixed_latent, hidden_size)
        self.reset_parameters()

    def fixed_posterior(self, modality: str) -> nn.Linear:
        """q(z_m | e_m)'s head of a modality with a fixed N(0, I) prior."""
        return getattr(self, f"{modality}_posterior")

    @torch.no_grad()
    def reset_parameters(self) -> None:
        """The reference's init: Xavier-normal per original (unfused) layer, zero biases (reference_code.rst §3)."""
        rows = self._state_sizes * 2
        xavier_normal_blocks_(self.prior.weight, rows, self._init_condition_size)
        post_fan_in = [self._init_condition_size + self.embedding_sizes[m] for m in self.state_modalities] * 2
        xavier_normal_blocks_(self.posterior_condition.weight, rows, post_fan_in)
        for m in self.state_modalities:
            d = self.latent_sizes[m]
            xavier_normal_blocks_(
                self.posterior_embedding[m].weight, [d, d], self._init_condition_size + self.embedding_sizes[m]
            )
        for m in self.fixed_modalities:
            d = self.latent_sizes[m]
            xavier_normal_blocks_(self.fixed_posterior(m).weight, [d, d], self.embedding_sizes[m])
        h = self.hidden_size
        # the reference's GRU ("MTRNN") is made of Linear layers, so it gets Xavier too (reference_code.rst §3)
        xavier_normal_blocks_(self.core.weight_ih, [h, h, h], self.core.input_size)
        xavier_normal_blocks_(self.core.weight_hh, [h, h, h], h)
        for bias in (self.prior.bias, self.posterior_condition.bias):
            bias.zero_()
        for m in self.fixed_modalities:
            self.fixed_posterior(m).bias.zero_()
        self.core.bias_ih.zero_()
        self.core.bias_hh.zero_()

    # ----------------------------------------------------------------------------------------------------------
    # pieces that do not depend on the recurrence (batched over all frames by the rollout)
    # ----------------------------------------------------------------------------------------------------------
    def _squash(self, pre: torch.Tensor, d: int) -> tuple[torch.Tensor, torch.Tensor]:
        """[pre_loc, pre_scale] → (tanh(pre_loc), clamp(softplus(pre_scale), σ_min, σ_max))."""
        loc = torch.tanh(pre[..., :d])
        scale = F.softplus(pre[..., d:]).clamp(self.scale_min, self.scale_max)
        return loc, scale

    def embedding_term(self, embeddings: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The observation part of the state-conditioned posteriors, in the fused [locs | scales] layout."""
        parts = [self.posterior_embedding[m](embeddings[m]) for m in self.state_modalities]
        locs = [p[..., : p.shape[-1] // 2] for p in parts]
        scales = [p[..., p.shape[-1] // 2 :] for p in parts]
        return torch.cat(locs + scales, dim=-1)

    def fixed_posterior_params(self, modality: str, embedding: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """q(z_m | e_m) of a fixed-prior modality: μ, σ from its encoding alone (the command's; reference_code.rst
        §3.2, ``Separated_ZP_ZQ``)."""
        return self._squash(self.fixed_posterior(modality)(embedding), self.latent_sizes[modality])

    def condition_extra(self, prev_action: torch.Tensor) -> torch.Tensor:
        """The non-recurrent part of the condition: enc(a_{t-1}) (and the agent voice's encoding, if enabled)."""
        a = self.action_encoder(prev_action)
        if self.agent_voice_encoder is None:
            return a
        silence = torch.full((*prev_action.shape[:-1], VOICE_LENGTH), SILENCE, dtype=torch.long, device=a.device)
        return torch.cat([a, self.agent_voice_encoder(silence)], dim=-1)

    def prior_params(self, belief: torch.Tensor, extra: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """p(z_m | h_{t-1}, enc(a_{t-1})) for every modality; a fixed-prior modality's is N(0, I)."""
        loc, scale = self._squash(self.prior(torch.cat([belief, extra], dim=-1)), self.state_latent)
        out = dict(zip(self.state_modalities, zip(self._split(loc), self._split(scale), strict=True), strict=True))
        for m in self.fixed_modalities:
            zeros = belief.new_zeros(*belief.shape[:-1], self.latent_sizes[m])
            out[m] = (zeros, torch.ones_like(zeros))
        return out

    def _split(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return torch.split(x, self._state_sizes, dim=-1)

    def _noise(
        self, noise: Mapping[str, torch.Tensor] | None, like: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """ε for the learned-prior modalities (fused) and for each fixed-prior one, drawn in :attr:`core_order` from
        the global generator where not given."""
        batch = like.shape[:-1]
        noise = dict(noise or {})
        parts = {}
        for m in self.core_order:
            eps = noise.get(m)
            if eps is None:
                eps = torch.randn(*batch, self.latent_sizes[m], dtype=like.dtype, device=like.device)
            else:
                check_features(f"noise[{m!r}]", eps, (self.latent_sizes[m],), batch_shape=batch)
            parts[m] = eps
        state = torch.cat([parts[m] for m in self.state_modalities], dim=-1)
        return state, {m: parts[m] for m in self.fixed_modalities}

    def _fixed_latents(
        self, embeddings: Mapping[str, torch.Tensor], eps: Mapping[str, torch.Tensor]
    ) -> dict[str, tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        """(μ, σ, z) of each fixed-prior modality: its posterior and its reparameterised sample."""
        out = {}
        for m in self.fixed_modalities:
            loc, scale = self.fixed_posterior_params(m, embeddings[m])
            out[m] = (loc, scale, loc + scale * eps[m])
        return out

    def _check_embeddings(self, embeddings: Mapping[str, torch.Tensor], batch: tuple[int, ...]) -> None:
        for m in self.modalities:
            if m not in embeddings:
                raise KeyError(f"VRNN: the embedding of {m!r} is missing")
            check_features(f"embedding[{m!r}]", embeddings[m], (self.embedding_sizes[m],), batch_shape=batch)

    def _outputs(
        self,
        belief: torch.Tensor,
        hidden: torch.Tensor,
        post_loc: torch.Tensor,
        post_scale: torch.Tensor,
        latent: torch.Tensor,
        fixed: Mapping[str, tuple[torch.Tensor, torch.Tensor, torch.Tensor]],
        extra: torch.Tensor | None,
    ) -> dict[NestedKey, torch.Tensor]:
        out: dict[NestedKey, torch.Tensor] = {keys.BELIEF: belief, keys.HIDDEN: hidden}
        split = zip(self._split(post_loc), self._split(post_scale), self._split(latent), strict=True)
        for m, (loc, scale, z) in [*zip(self.state_modalities, split, strict=True), *fixed.items()]:
            out[keys.posterior(m, "loc")] = loc
            out[keys.posterior(m, "scale")] = scale
            out[keys.latent(m)] = z
        if extra is not None:
            for m, (p_loc, p_scale) in self.prior_params(belief, extra).items():
                q_loc, q_scale = out[keys.posterior(m, "loc")], out[keys.posterior(m, "scale")]
                out[keys.prior(m, "loc")] = p_loc
                out[keys.prior(m, "scale")] = p_scale
                out[keys.kl(m)] = (
                    standard_normal_kl(q_loc, q_scale) if m in fixed else gaussian_kl(q_loc, q_scale, p_loc, p_scale)
                )
        return out

    def core_input(self, latent: torch.Tensor, fixed_z: Sequence[torch.Tensor]) -> torch.Tensor:
        """The GRU core's input: the learned-prior latents (fused), then each fixed-prior latent."""
        return torch.cat([latent, *fixed_z], dim=-1) if fixed_z else latent

    # ----------------------------------------------------------------------------------------------------------
    # the two forms
    # ----------------------------------------------------------------------------------------------------------
    def step(
        self,
        belief: torch.Tensor,
        prev_action: torch.Tensor,
        embeddings: Mapping[str, torch.Tensor],
        *,
        is_init: torch.Tensor | None = None,
        noise: Mapping[str, torch.Tensor] | None = None,
        with_prior: bool = False,
    ) -> dict[NestedKey, torch.Tensor]:
        """One frame (the acting cell): posterior, sample, h_t = GRU(h_{t-1}, z_t).

        Args:
            belief: h_{t-1}, ``[*batch, hidden]``.
            prev_action: a_{t-1}, ``[*batch, action]``.
            embeddings: e_{t,m} for every modality, ``[*batch, e_m]``.
            is_init: bool ``[*batch]`` or ``[*batch, 1]``; where set, h_{t-1} and a_{t-1} are taken as zero.
            noise: optional ε per modality, ``[*batch, d_m]`` (standard normal draws otherwise).
            with_prior: also return the priors and the KLs.

        Returns:
            A dict keyed like :mod:`torchrl_cdd.keys`, with ``[*batch, ...]`` tensors.
        """
        check_features(keys.BELIEF, belief, (self.hidden_size,), kind="float")
        batch = tuple(belief.shape[:-1])
        check_features(keys.PREV_ACTION, prev_action, (self.action_size,), kind="float", batch_shape=batch)
        self._check_embeddings(embeddings, batch)
        if is_init is not None:
            keep = ~is_init.reshape(*batch, 1).bool()
            belief = belief * keep
            prev_action = prev_action * keep
        extra = self.condition_extra(prev_action)
        pre = self.posterior_condition(torch.cat([belief, extra], dim=-1)) + self.embedding_term(embeddings)
        post_loc, post_scale = self._squash(pre, self.state_latent)
        eps, eps_fixed = self._noise(noise, belief)
        fixed = self._fixed_latents(embeddings, eps_fixed)
        latent = post_loc + post_scale * eps
        core_in = self.core_input(latent, [z for _, _, z in fixed.values()])
        hidden = gru_cell(self.core, core_in.reshape(-1, core_in.shape[-1]), belief.reshape(-1, self.hidden_size))
        hidden = hidden.reshape(*batch, self.hidden_size)
        return self._outputs(belief, hidden, post_loc, post_scale, latent, fixed, extra if with_prior else None)

    def rollout(
        self,
        prev_action: torch.Tensor,
        embeddings: Mapping[str, torch.Tensor],
        *,
        is_init: torch.Tensor | None = None,
        noise: Mapping[str, torch.Tensor] | None = None,
        initial_belief: torch.Tensor | None = None,
        restart_frames: Collection[int] | None = None,
    ) -> dict[NestedKey, torch.Tensor]:
        """``[B, T]`` frames (training): the cell applied along time, with priors and KLs.

        Args:
            prev_action: a_{t-1} of each frame, ``[B, T, action]``.
            embeddings: e_{t,m} of each frame, ``[B, T, e_m]``.
            is_init: bool ``[B, T]`` or ``[B, T, 1]``: frames where the belief and the previous action restart
                from zero.
            noise: optional ε per modality, ``[B, T, d_m]``.
            initial_belief: h_{-1}, ``[B, hidden]`` (zeros by default).
            restart_frames: the frames at which ``is_init`` can be set, where the caller knows them (the world
                model: frame 0, each row one episode); otherwise they are read from ``is_init`` (one read back to
                the host) where reads are free (:func:`~torchrl_cdd.tensor_ops.shortcut_reads_allowed`), else every
                frame restarts where ``is_init`` says (a multiply by 1 elsewhere: the same values, though the
                gradients' sums can part in the last bits).

        Returns:
            A dict keyed like :mod:`torchrl_cdd.keys`, with ``[B, T, ...]`` tensors, including ``"belief"``
            (h_{t-1} as used, i.e. after the resets), ``"hidden"`` (h_t), the priors and the KLs, plus
            ``"action_embedding"`` (enc(a_{t-1}) of each frame, after the resets).
        """
        check_features(keys.PREV_ACTION, prev_action, (self.action_size,), kind="float")
        if prev_action.dim() != 3:
            raise ValueError(
                f"VRNN.rollout: expected prev_action [B, T, {self.action_size}], got {tuple(prev_action.shape)}"
            )
        n, t_len = prev_action.shape[:2]
        self._check_embeddings(embeddings, (n, t_len))
        keep, resets = self._restarts(is_init, n, t_len, prev_action.dtype, restart_frames)
        if keep is not None:
            prev_action = prev_action * keep
        belief = prev_action.new_zeros(n, self.hidden_size) if initial_belief is None else initial_belief
        check_features("initial_belief", belief, (self.hidden_size,), batch_shape=(n,))

        # everything that does not depend on h, batched over all frames
        extra = self.condition_extra(prev_action)
        h_size = self.hidden_size
        w = self.posterior_condition.weight
        w_belief_t = w[:, :h_size].t()
        drive = F.linear(extra, w[:, h_size:], self.posterior_condition.bias) + self.embedding_term(embeddings)
        eps, eps_fixed = self._noise(noise, prev_action.new_empty(n, t_len, 1))
        fixed = self._fixed_latents(embeddings, eps_fixed)
        fixed_z = [z for _, _, z in fixed.values()]
        frames = self._unroll(belief, w_belief_t, drive, eps, fixed_z, keep, resets)
        out = self._outputs(*frames, fixed, extra)
        out["action_embedding"] = extra[..., : self.action_encoder.out_features]
        return out

    @staticmethod
    def _restarts(
        is_init: torch.Tensor | None,
        n: int,
        t_len: int,
        dtype: torch.dtype,
        restart_frames: Collection[int] | None = None,
    ) -> tuple[torch.Tensor | None, set[int]]:
        """Where the belief and the previous action restart from zero: ``keep``, 0 at those frames and 1 elsewhere
        (``[B, T, 1]``, ``None`` without ``is_init``), and the frames that multiply by it (see :meth:`rollout`)."""
        if is_init is None:
            return None, set()
        keep = (~is_init.reshape(n, t_len, 1).bool()).to(dtype)
        if restart_frames is not None:
            return keep, {t for t in restart_frames if 0 <= t < t_len}
        # frames where some row restarts (one read here instead of a multiply at every frame); where values cannot
        # be read (torch.vmap) or a read waits for the device, every frame multiplies: by 1 where no row restarts
        if shortcut_reads_allowed(keep):
            resets = set((keep == 0).any(0).flatten().nonzero().flatten().tolist())
        else:
            resets = set(range(t_len))
        return keep, resets

    def _unroll(
        self,
        belief: torch.Tensor,
        w_belief_t: torch.Tensor,
        drive: torch.Tensor,
        eps: torch.Tensor,
        fixed_z: Sequence[torch.Tensor],
        keep: torch.Tensor | None,
        resets: set[int],
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """The recurrence along time (paper Algorithm 1; reference_code.rst §3.2): per frame the state posteriors
        μ = tanh(drive_t + h_{t-1} W_h) and σ = clamp(softplus(·), σ_min, σ_max), z_t = μ + σ·ε_t and
        h_t = GRU(h_{t-1}, [z_t, z_{t,c}]) (``fixed_z``: the fixed-prior latents, the command's), h_{t-1} zeroed
        first where ``keep`` is 0.

        Returns:
            ``[B, T, ...]`` stacks of the beliefs h_{t-1} as used, the hidden states h_t, the posteriors' μ and σ,
            and the samples z_t.
        """
        d = self.state_latent
        # the frames are taken apart once: unbind's backward is one stack, where indexing [:, t] at every frame
        # would give back a zero-filled [B, T, ...] gradient per frame and per input (quadratic in T)
        fixed_frames = self.core_input(fixed_z[0], fixed_z[1:]).unbind(1) if fixed_z else None
        drives, noises = drive.unbind(1), eps.unbind(1)
        beliefs, hiddens, locs, scales, latents = [], [], [], [], []
        for t in range(len(drives)):
            if t in resets:
                belief = belief * keep[:, t]
            pre = torch.addmm(drives[t], belief, w_belief_t)
            loc = torch.tanh(pre[:, :d])
            scale = F.softplus(pre[:, d:]).clamp(self.scale_min, self.scale_max)
            z = loc + scale * noises[t]
            beliefs.append(belief)
            belief = gru_cell(self.core, z if fixed_frames is None else torch.cat([z, fixed_frames[t]], -1), belief)
            hiddens.append(belief)
            locs.append(loc)
            scales.append(scale)
            latents.append(z)
        return (
            torch.stack(beliefs, 1),
            torch.stack(hiddens, 1),
            torch.stack(locs, 1),
            torch.stack(scales, 1),
            torch.stack(latents, 1),
        )
