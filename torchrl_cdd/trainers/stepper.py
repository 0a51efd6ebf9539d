"""One update of the paper's agent as a TorchRL :class:`~torchrl.trainers.OptimizationStepper`.

An update on a batch of sampled episodes (pseudocode Algorithm 1, Parts 2-3; reference_code.rst §4.2-§4.6):

1. **Free energy.** :class:`~torchrl_cdd.losses.FreeEnergyLoss` runs the world model over the episodes (train
   mode), sums ``loss_complexity_*`` and ``loss_accuracy_*``, and the world model's Adam steps. The loss leaves the
   detached per-modality KL and the latents ``hidden`` / ``("next", "hidden")`` in the batch, computed before the
   step, as the reference does.
2. **Curiosity.** :class:`~torchrl_cdd.losses.KLCuriosity` writes ``("next", "intrinsic_reward")``.
3. **SAC.** :class:`~torchrl_cdd.losses.CuriositySACLoss` on the detached latents; the critics and α step every
   update, the critics followed by the soft target update (τ = 0.1); the actor steps every ``actor_delay``-th
   update. With ``fidelity="reference"`` the three terms are computed and stepped one after the other in the
   reference's order (:doc:`/differences`).

TorchRL's SAC losses detach what each term must not train (the critics in the actor loss, the actor in the target,
the log-prob in the α loss), so one backward pass over the selected terms gives every parameter group exactly its
own gradient.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torch.profiler import record_function
from torchrl import timeit

from torchrl_cdd import keys
from torchrl_cdd.fidelity import Fidelity, FidelityFlags, fidelity_flags
from torchrl_cdd.language import NUM_TOKENS
from torchrl_cdd.losses import CDDLosses
from torchrl_cdd.modules.modalities import PAPER_MODALITIES, Modality
from torchrl_cdd.optimization import DelayedActorStepper
from torchrl_cdd.tensor_ops import masked_mean, without_value_checks

__all__ = ["CDDOptimizationStepper", "check_update_inputs", "DelayedActorStepper", "PROFILE_LABELS", "PRECISIONS"]

#: The world model's forward-pass precisions: fp32, or bf16 autocast (``torch.autocast``; the backward follows it,
#: and the weights, the optimisers and the SAC stay fp32).
PRECISIONS: tuple[str, ...] = ("fp32", "bf16")

#: The ``torch.profiler`` labels of an update's parts (``record_function``; they cost nothing while no profiler
#: runs): ``benchmarks/epoch_profile.py`` splits an epoch's time by them.
PROFILE_LABELS: dict[str, str] = {
    part: f"cdd/{part}"
    for part in ("world_model_forward", "world_model_backward", "world_model_optimiser", "curiosity", "sac")
}


#: the episodes of a batch on which :meth:`CDDOptimizationStepper.diagnostics` measures the critics' spread
SPREAD_EPISODES = 4


def _spread_actions(like: torch.Tensor, size: int = 4) -> torch.Tensor:
    """The 2^size actions whose every component is ±0.5, ``[16, 4]``, on ``like``'s device."""
    corners = torch.cartesian_prod(*([torch.tensor([-0.5, 0.5])] * size))
    return corners.to(device=like.device, dtype=like.dtype)


def _sum_losses(td: TensorDictBase) -> torch.Tensor:
    return sum(v for k, v in td.items() if k.startswith("loss_"))


def check_update_inputs(batch: TensorDictBase, modalities: Sequence[Modality] = PAPER_MODALITIES) -> None:
    """Raise a :class:`ValueError` naming the entry if an observation of ``batch`` holds NaN or infinity, or a voice
    a token id outside the vocabulary: every modality of the table at t and t + 1, and the actions, in one read back
    to the host (only a failed check reads each entry, to name it)."""
    senses = [m.name for m in modalities if m.kind == "sense"]
    voices = [m.name for m in modalities if m.kind == "voice"]
    float_keys = [k for m in senses for k in (m, ("next", m))] + [keys.ACTION, keys.PREV_ACTION]
    token_keys = [k for m in voices for k in (m, ("next", m))]
    floats = {k: v for k in float_keys if (v := batch.get(k, None)) is not None}
    tokens = {k: v for k in token_keys if (v := batch.get(k, None)) is not None}
    good = {k: torch.isfinite(v).all() for k, v in floats.items()}
    good.update({k: ((v >= 0) & (v < NUM_TOKENS)).all() for k, v in tokens.items()})
    if not good or bool(torch.stack(list(good.values())).all()):
        return
    problem = {k: f"a token id outside [0, {NUM_TOKENS - 1}]" for k in tokens}
    bad = [f"{k!r} ({problem.get(k, 'NaN or inf')})" for k, v in good.items() if not bool(v)]
    raise ValueError(f"the update's batch holds bad values: {', '.join(bad)}")


class CDDOptimizationStepper(DelayedActorStepper):
    """World model, critics, actor and α updates with their own Adam optimisers (reference_code.rst §4.7).

    Args:
        losses: the loss modules and target updater (:func:`~torchrl_cdd.trainers.make_losses`).
        optimizers: ``{"world_model", "critic", "actor", "alpha"}`` (:func:`~torchrl_cdd.trainers.make_optimizers`).
        actor_delay: the actor steps on every ``actor_delay``-th update (the reference: 2); α steps on every update.
        fidelity: a mode or :class:`~torchrl_cdd.fidelity.FidelityFlags`. With ``sequential_sac`` (``"reference"``,
            the default) the reference's order of steps (reference_code.rst §4.9): critics and their soft update,
            then the actor on the updated critics, then α on a fresh sample of the updated actor; without
            (``"improved"``) the three SAC terms in one forward pass on the same critics, stepped together (one
            backward pass; TorchRL's SAC detaches what each term must not train). ``store_after_update`` puts the
            first update at epoch 2 (:attr:`~torchrl_cdd.fidelity.FidelityFlags.first_update_epoch`).
        precision: ``"fp32"`` (default) or ``"bf16"``: the world model's forward pass under bf16 autocast (an
            option for speed on CPUs with bf16 matrix units, and GPUs; not the paper's arithmetic).
        sac_updates: SAC steps per update on the world model's latents of the one batch (default 1, the paper's).
            Each repeats the critics', α's and, on every ``actor_delay``-th SAC step, the actor's step; the world
            model's pass (two thirds of an update's time) is not repeated.
    """

    required = ("world_model", "critic", "actor", "alpha")

    def __init__(
        self,
        losses: CDDLosses,
        optimizers: Mapping[str, torch.optim.Optimizer],
        *,
        actor_delay: int = 2,
        fidelity: Fidelity | FidelityFlags = "reference",
        precision: str = "fp32",
        sac_updates: int = 1,
    ) -> None:
        fidelity = fidelity_flags(fidelity)
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
        if isinstance(sac_updates, bool) or not isinstance(sac_updates, int) or sac_updates < 1:
            raise ValueError(f"sac_updates must be a positive int, got {sac_updates!r}")
        self.precision = precision
        self.sac_updates = sac_updates
        # the reference's first update is at epoch 2 (epoch 1 has an empty replay), where its actor steps
        super().__init__(optimizers, actor_delay=actor_delay, first_update_epoch=fidelity.first_update_epoch)
        self.losses = losses
        self.fidelity = fidelity
        free_energy = losses.free_energy
        #: the modalities whose observations the update checks: the world model's table (a world model without
        #: one, e.g. a user's, is checked on the paper's)
        self.modalities = getattr(free_energy.world_model, "modality_table", PAPER_MODALITIES)
        # averaged over valid frames only, the weighted terms β_m·KL_m and υ_m·NLL_m are the logged train/kl_<m>
        # and train/nll_<m> times a constant (docs/training.rst, "Dashboards"): a chart of each would be a scaled
        # copy, so they are not logged; the reference's padding dilution divides them by the batch's padded frames
        # too, which differ from batch to batch, so there they are what the optimiser saw and stay
        self._scaled_copies = (
            ()
            if free_energy.reference_padding_dilution
            else tuple(f"loss_{term}_{m}" for m in free_energy.modalities for term in ("complexity", "accuracy"))
        )

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One full update on ``batch`` (usable without a Trainer); returns detached metrics. Its wall time is
        recorded as ``time/update`` (TorchRL's ``timeit``). The batch's values are checked once
        (:func:`check_update_inputs`), so the modules skip their own checks
        (:func:`~torchrl_cdd.tensor_ops.without_value_checks`); :meth:`step` then checks every loss term and
        parameter once."""
        with timeit("update"):
            check_update_inputs(batch, self.modalities)
            with without_value_checks():
                return self._update(batch)

    def _update(self, batch: TensorDictBase) -> TensorDictBase:
        losses, opt = self.losses, self.optimizers
        world_model = losses.free_energy.world_model
        world_model.train()
        try:
            device_type = next(world_model.parameters()).device.type
            with (
                record_function(PROFILE_LABELS["world_model_forward"]),
                torch.autocast(device_type, dtype=torch.bfloat16, enabled=self.precision == "bf16"),
            ):
                fe = losses.free_energy(batch)
            if self.precision == "bf16":  # what the world model left for the curiosity and the SAC, back in fp32
                for key, value in list(batch.items(True, True)):
                    if value.dtype == torch.bfloat16:
                        batch.set(key, value.float())
            with record_function(PROFILE_LABELS["world_model_backward"]):
                opt["world_model"].zero_grad(set_to_none=True)
                _sum_losses(fe).backward()
            with record_function(PROFILE_LABELS["world_model_optimiser"]):
                opt["world_model"].step()
        finally:
            world_model.eval()

        with record_function(PROFILE_LABELS["curiosity"]):
            losses.curiosity(batch)
        actor_step = self.next_update_steps_actor()
        epoch, per_update = self.updates + self.first_update_epoch - 1, self.sac_updates
        with record_function(PROFILE_LABELS["sac"]):
            for k in range(per_update):
                if per_update > 1:  # the actor steps on every actor_delay-th SAC step; with one, on those epochs
                    actor_step = ((epoch - 1) * per_update + k + 1) % self.actor_delay == 0
                if self.fidelity.sequential_sac:
                    sac = self._reference_sac_steps(batch, actor_step)
                else:
                    sac = self._joint_sac_steps(batch, actor_step)

        metrics = self.scalar_metrics(fe, sac).exclude(*self._scaled_copies)
        curiosity, mask = losses.curiosity, batch.get(keys.MASK, None)
        for name in curiosity.terms:  # whichever curiosity it is (losses.Curiosity): its own terms
            metrics.set(f"curiosity_{name}", masked_mean(batch.get(curiosity.term_key(name)).detach(), mask))
        metrics.set("intrinsic_reward", masked_mean(batch.get(curiosity.intrinsic_reward_key).detach(), mask))
        metrics.update(self.diagnostics(batch))
        return metrics

    def diagnostics(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """What the learning sees, logged with the losses (no gradient, no random draw, so no number changes):

        * ``extrinsic_reward``: the batch's reward per valid step (hindsight's relabelled wins included), beside
          ``intrinsic_reward``, the curiosity's;
        * ``batch_wins``: the fraction of the batch's episodes that end in a win (the replay's contents as the
          update sees them);
        * ``q_action_spread``: the critics' spread over actions (:meth:`CuriositySACLoss.q_action_spread`) on the
          batch's first :data:`SPREAD_EPISODES` episodes, over the 16 actions with every component ±0.5.
        """
        mask = batch.get(keys.MASK, None)
        reward = batch.get(("next", keys.REWARD)).detach()
        out = {
            "extrinsic_reward": masked_mean(reward, mask),
            "q_action_spread": self.losses.sac.q_action_spread(batch[:SPREAD_EPISODES], _spread_actions(reward)),
        }
        success = batch.get(("next", keys.SUCCESS), None)
        if success is not None:  # the environment's (a batch made by hand may have none)
            out["batch_wins"] = success.reshape(*success.shape[:2], -1).any(-1).any(-1).float().mean()
        return out

    def _joint_sac_steps(self, batch: TensorDictBase, actor_step: bool) -> TensorDictBase:
        """``improved``: one SAC forward pass; one backward pass over the critic, α and (actor updates) actor terms."""
        losses, opt = self.losses, self.optimizers
        sac = losses.sac(batch)
        names = ("critic", "alpha") + (("actor",) if actor_step else ())
        selected = [sac["loss_qvalue"], sac["loss_alpha"]] + ([sac["loss_actor"]] if actor_step else [])
        for name in names:
            opt[name].zero_grad(set_to_none=True)
        sum(selected).backward()
        for name in names:
            opt[name].step()
        losses.target_updater.step()
        return sac

    def _reference_sac_steps(self, batch: TensorDictBase, actor_step: bool) -> TensorDictBase:
        """``reference``: the reference's order (reference_code.rst §4.9): critics, their soft update, the actor on the
        updated critics (actor updates only), then α on a fresh sample of the updated actor (every update)."""
        losses, opt = self.losses, self.optimizers
        terms = losses.sac.sequential_losses(batch)
        for name, compute, steps in (
            ("critic", terms.qvalue, True),
            ("actor", terms.actor, actor_step),
            ("alpha", terms.alpha, True),
        ):
            loss = compute()
            if steps:
                opt[name].zero_grad(set_to_none=True)
                loss.backward()
                opt[name].step()
            if name == "critic":
                losses.target_updater.step()
        return terms.metrics()
