"""Factories that assemble the paper's agent from the package's components (TorchRL sota-implementations style).

Each factory takes explicit keyword arguments whose defaults are the paper's (or the reference's) values; only
``examples/train_cdd.py`` reads a config and passes its values here.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from functools import partial

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs import EnvBase, ParallelEnv
from torchrl.objectives import SoftUpdate
from torchrl.objectives.utils import ValueEstimators
from torchrl.trainers import OptimizationStepper, Trainer

from torchrl_cdd import keys
from torchrl_cdd.envs.cdd_env import CDDEnv
from torchrl_cdd.fidelity import Fidelity, FidelityFlags, fidelity_flags
from torchrl_cdd.language import ExceptionMap, Split, Vocabulary
from torchrl_cdd.losses import CDDLosses, CuriositySACLoss, FreeEnergyLoss, KLCuriosity
from torchrl_cdd.modules import CDDAgent, CDDWorldModel, WorldModelSizes, make_acting_policy, make_actor, make_critic
from torchrl_cdd.modules.modalities import PAPER_MODALITIES, Modality
from torchrl_cdd.optimization import make_adam

__all__ = [
    "make_env",
    "make_env_factory",
    "make_agent",
    "make_losses",
    "make_collector",
    "make_optimizers",
    "make_trainer",
]


# ============================================================================================== environments
def make_env(
    *,
    vocabulary: int | str | Vocabulary = 3,
    split: Split = "train",
    exceptions: str | ExceptionMap | None = None,
    max_steps: int = 30,
    seed: int | None = None,
    clip_actions: bool = False,
    reference_control_feedback: bool | None = None,
    fidelity: Fidelity | FidelityFlags = "reference",
    device: torch.device | str = "cpu",
    modalities: Sequence[Modality] = PAPER_MODALITIES,
) -> CDDEnv:
    """One :class:`~torchrl_cdd.envs.CDDEnv` (reference_code.rst §1-§2 defaults) emitting the observations of the
    modality table ``modalities`` (the paper's five by default; docs/architecture.rst, "Adding a modality").

    ``fidelity`` (a mode or :class:`~torchrl_cdd.fidelity.FidelityFlags`) picks the arena's robot and camera
    (:class:`~torchrl_cdd.envs.arena.Arena`), and, when ``reference_control_feedback`` is ``None``, the control
    condition's feedback (the flag ``silent_control_feedback``): silence for a performed goal as the reference
    (reference_code.rst quirk #6), or its name.
    """
    fidelity = fidelity_flags(fidelity)
    if reference_control_feedback is None:
        reference_control_feedback = fidelity.silent_control_feedback
    return CDDEnv(
        vocabulary=vocabulary,
        split=split,
        exceptions=exceptions,
        max_steps=max_steps,
        seed=seed,
        clip_actions=clip_actions,
        reference_control_feedback=reference_control_feedback,
        arena_kwargs={"fidelity": fidelity},
        device=device,
        modalities=modalities,
    )


def make_env_factory(**env_kwargs) -> Callable[[], CDDEnv]:
    """A picklable constructor for worker processes (each opens its own PyBullet client)."""
    return partial(make_env, **env_kwargs)


# ============================================================================================== agent
def make_agent(
    *,
    hidden_size: int = 256,
    agent_voice: bool = False,
    num_critics: int = 2,
    fidelity: Fidelity | FidelityFlags = "reference",
    device: torch.device | str = "cpu",
    modalities: Sequence[Modality] = PAPER_MODALITIES,
) -> CDDAgent:
    """The paper's agent (Tables S2-S7; reference_code.rst §3) with every size at its default, over the modality
    table ``modalities`` (the paper's five by default).

    Each of the ``num_critics`` critics is built on its own, so each starts from its own Xavier-normal draw, as in
    the reference (reference_code.rst §3.5). (Handing TorchRL's ``SACLoss`` one critic with ``num_qvalue_nets=2`` would
    instead re-sample the copy uniformly between each tensor's min and max, 1.3-2.35× wider.) ``fidelity`` goes to
    the world model, the actor and the critics.
    """
    fidelity = fidelity_flags(fidelity)
    world_model = CDDWorldModel(
        WorldModelSizes(hidden_size=hidden_size), modalities=modalities, agent_voice=agent_voice, fidelity=fidelity
    )
    actor = make_actor(hidden_size=hidden_size, fidelity=fidelity)
    critics = tuple(
        make_critic(hidden_size=hidden_size, agent_voice=agent_voice, fidelity=fidelity) for _ in range(num_critics)
    )
    policy = make_acting_policy(world_model, actor)
    return CDDAgent(world_model, actor, critics, policy).to(device)


# ============================================================================================== losses
def make_losses(
    agent: CDDAgent,
    *,
    curiosity: str = "all",
    dkl_max: float = 1.0,
    gamma: float = 0.9,
    tau: float = 0.1,
    target_entropy_per_dim: float = -1.5,
    action_prior_coef: float = 0.05,
    alpha_init: float | None = None,
    td_lambda: float | None = None,
    fidelity: Fidelity | FidelityFlags = "reference",
) -> CDDLosses:
    """Free energy (paper Eq. 1), KL curiosity (Eq. 3, Table S9) and SAC with the Q target of Eq. 4.

    β, υ, the likelihoods and η (``curiosity`` names the condition, Table S9) are those of the world model's
    modality table (:attr:`~torchrl_cdd.modules.CDDWorldModel.modality_table`).

    ``target_entropy_per_dim`` is the reference's per-dimension target (its log-prob is a mean over the four action
    dimensions, quirk #2); the summed log-prob used here targets ``4 * target_entropy_per_dim``.

    ``alpha_init=None`` starts α at 1 / action_size (0.25): the reference starts at 1 on a *mean* log-prob, so
    α·Σ_d log π here equals its α·mean_d log π at the start, and since Adam's steps on log α do not depend on the
    gradient's scale, at every later step too: the reference's entropy dynamics with a correct (summed) density.

    ``fidelity="reference"`` (default) reproduces the reference's losses (:doc:`/differences`): the accuracy,
    complexity and critic losses averaged over padded steps too (the flag ``padding_dilution``, reference_code.rst
    quirk #8), and the critic target multiplied by (1 − done), so it stops at the 30-step limit as well as at a win
    (``done_at_time_limit``, reference_code.rst §4.4). ``"improved"`` averages over valid steps only and
    bootstraps through the time limit (``truncated``).

    ``td_lambda=None`` (the paper's) gives the critics TD(0) targets (paper Eq. 4); a λ in (0, 1] gives them TorchRL's
    TD(λ) return of the same soft values along each episode (``ValueEstimators.TDLambda``).
    """
    fidelity = fidelity_flags(fidelity)
    _check_sac_settings(tau=tau, gamma=gamma, td_lambda=td_lambda)
    table = agent.world_model.modality_table
    free_energy = FreeEnergyLoss.from_modalities(
        agent.world_model, table, reference_padding_dilution=fidelity.padding_dilution
    )
    # the curiosity writes r^int only: CuriositySACLoss.q_target sums it with the reward, once (Eq. 4)
    kl_curiosity = KLCuriosity.from_modalities(table, curiosity, dkl_max=dkl_max, total_reward_key=None)
    action_size = agent.world_model.action_size
    sac = CuriositySACLoss(
        agent.actor,
        list(agent.critics),
        num_qvalue_nets=len(agent.critics),
        action_prior_coef=action_prior_coef,
        target_entropy=action_size * target_entropy_per_dim,
        reference_padding_dilution=fidelity.padding_dilution,
        alpha_init=1.0 / action_size if alpha_init is None else alpha_init,
    )
    if fidelity.done_at_time_limit:
        sac.set_keys(terminated=keys.DONE)
    if td_lambda is None:
        sac.make_value_estimator(gamma=gamma)
    else:
        sac.make_value_estimator(ValueEstimators.TDLambda, gamma=gamma, lmbda=td_lambda)
    return CDDLosses(free_energy, kl_curiosity, sac, SoftUpdate(sac, tau=tau))


def _check_sac_settings(*, tau: float, gamma: float, td_lambda: float | None) -> None:
    """A :class:`ValueError` naming ``tau``, ``gamma`` or ``td_lambda`` outside its range."""
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"tau must be in (0, 1], got {tau}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    if td_lambda is not None and not 0.0 < td_lambda <= 1.0:
        raise ValueError(f"td_lambda must be None (TD(0)) or in (0, 1], got {td_lambda}")


# ============================================================================================== optimisers
def make_optimizers(
    losses: CDDLosses, *, lr: float = 3e-4, weight_decay: float = 1e-5, alpha_lr: float | None = None
) -> dict[str, torch.optim.Optimizer]:
    """Adam with lr 3e-4 and weight decay 1e-5 for each of world model, critics, actor and α (reference_code.rst §4.7;
    :func:`~torchrl_cdd.optimization.make_adam`); ``alpha_lr`` gives α its own learning rate (``None``: ``lr``)."""
    sac = losses.sac

    def adam(params, rate: float = lr) -> torch.optim.Adam:
        return make_adam(params, lr=rate, weight_decay=weight_decay)

    return {
        "world_model": adam(losses.free_energy.world_model.parameters()),
        "critic": adam(sac.qvalue_network_params.values(True, True)),
        "actor": adam(sac.actor_network_params.values(True, True)),
        "alpha": adam([sac.log_alpha], lr if alpha_lr is None else alpha_lr),
    }


# ============================================================================================== collection
def make_collector(
    env_factory: Callable[[], EnvBase],
    policy: nn.Module,
    *,
    num_envs: int = 1,
    max_steps: int = 30,
    device: torch.device | str = "cpu",
    compile_policy: bool = False,
    postproc: Callable[[TensorDictBase], TensorDictBase] | None = None,
) -> Collector:
    """A :class:`~torchrl.collectors.Collector` that yields ``num_envs`` whole episodes per batch, padded, with
    ``("collector", "mask")`` (``trajs_per_batch``, ``traj_format="padded"``), and the policy's primers registered
    on the environment (``auto_register_policy_transforms=True``).

    ``compile_policy=True`` has the collector ``torch.compile`` the acting step (after one eager call). Inductor
    then draws its random numbers with torch's own generator (``fallback_random``), so a seed gives the same
    actions as the eager policy, to float rounding. ``postproc`` is the collector's own: applied to each batch
    before it is yielded (a training run's drops what every update recomputes:
    :meth:`~torchrl_cdd.trainers.recipes.Recipe.batch_process`).

    With one environment the collector steps one frame per iteration (``frames_per_batch=1``), so it hands over an
    episode the step it ends, and the next episode is acted from its first step by the policy of that moment (as
    the reference plays each epoch's episode after the previous update, reference_code.rst §4.9). With
    ``frames_per_batch=max_steps``, an episode that ended early (a win) would leave the collector already acting
    the next one for the rest of the batch, with the weights before the update, in a partial trajectory that no
    checkpoint holds. With several environments (their episodes end apart) each iteration steps each of them
    ``max_steps`` times; the run restarts them between epochs (:func:`~torchrl_cdd.trainers.assembly.build_epoch`).
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
    if not isinstance(compile_policy, bool):
        raise ValueError(f"compile_policy must be True or False, got {compile_policy!r}")
    if isinstance(env_factory, EnvBase) and num_envs > 1:
        if tuple(env_factory.batch_size) != (num_envs,):
            raise ValueError(
                f"num_envs={num_envs} but the environment given has batch size {tuple(env_factory.batch_size)}"
            )
        create_env = env_factory  # an already batched environment (e.g. a ParallelEnv whose workers were restored)
    else:
        create_env = env_factory if num_envs == 1 else partial(ParallelEnv, num_envs, env_factory)
    # TorchRL unwraps the env's own transforms into the collector's step counter (max_frames_per_traj) and warns
    # about it on every run; the unwrapping is what is wanted here, so the warning is silenced
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Nested TransformedEnvs are automatically unwrapped")
        return Collector(
            create_env,
            policy,
            frames_per_batch=1 if num_envs == 1 else max_steps * num_envs,
            total_frames=-1,
            trajs_per_batch=num_envs,
            traj_format="padded",
            max_frames_per_traj=max_steps,
            auto_register_policy_transforms=True,
            device=device,
            compile_policy={"options": {"fallback_random": True}} if compile_policy else None,
            postproc=postproc,
        )


def make_trainer(
    collector: Collector,
    loss_module: nn.Module,
    stepper: OptimizationStepper,
    *,
    epochs: int,
    frames_per_epoch: int,
    updates_per_epoch: int = 1,
) -> Trainer:
    """TorchRL's :class:`~torchrl.trainers.Trainer` for ``epochs`` epochs of ``frames_per_epoch`` frames, each with
    ``updates_per_epoch`` updates by ``stepper``; no logging of its own (the run's hooks log, and the Trainer's
    ``auto_log_optim_steps`` would keep every epoch's losses in memory for ever) and no checkpoints of its own."""
    return Trainer(
        collector=collector,
        total_frames=(epochs + 1) * frames_per_epoch,
        frame_skip=1,
        optim_steps_per_batch=updates_per_epoch,
        loss_module=loss_module,
        optimization_stepper=stepper,
        logger=None,
        progress_bar=False,
        save_trainer_interval=math.inf,
        log_interval=math.inf,
        auto_log_optim_steps=False,
    )
