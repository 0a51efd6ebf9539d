"""The paper's developmental learning loop on a TorchRL Collector and Trainer, with resumable checkpoints.

One epoch (pseudocode Algorithm 1; fact sheet §0, §4):

1. the :class:`~torchrl.collectors.Collector` yields one whole training episode (at most 30 steps), padded, with
   ``("collector", "mask")``;
2. TorchRL's :class:`~torchrl.trainers.ReplayBufferTrainer` stores it in the episode replay (the last 256);
3. it samples 32 distinct episodes (all of them while fewer are stored);
4. :class:`~torchrl_cdd.trainers.CDDOptimizationStepper` does the update (free energy; critics and the soft target
   update; the actor and α every 2nd update);
5. hooks: the episode statistics, the generalisation test every 50 epochs and sweeps, TensorBoard and CSV logs,
   checkpoints, the progress bar.

What TorchRL's Trainer does not express, and this module adds around it: the schedule counts epochs (the Trainer
counts frames, and episodes have different lengths), so :class:`~torchrl_cdd.trainers.hooks.ProgressHook` counts
epochs and stops the Trainer; and an exact resume needs the training environment's random state *before* the
collector's automatic reset into the next episode, which the Trainer's checkpointing does not capture, so
:class:`CDDTrainingRun` writes its own checkpoints (atomically) with every random state.
"""

from __future__ import annotations

import math
import random
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import ParallelEnv
from torchrl.trainers import Trainer

from torchrl_cdd import keys
from torchrl_cdd.baselines import (
    HIDDEN_SIZE as SAC_GRU_HIDDEN_SIZE,
)
from torchrl_cdd.baselines import (
    SACGRUOptimizationStepper,
    make_sac_gru_agent,
    make_sac_gru_losses,
    make_sac_gru_optimizers,
)
from torchrl_cdd.fidelity import check_fidelity
from torchrl_cdd.language import Vocabulary, exception_map
from torchrl_cdd.language import vocabulary as make_vocabulary
from torchrl_cdd.trainers.builders import (
    make_agent,
    make_collector,
    make_env,
    make_env_factory,
    make_losses,
    make_optimizers,
    restrict_verbs,
)
from torchrl_cdd.trainers.checkpoint import (
    CheckpointError,
    capture_rng_state,
    load_checkpoint,
    restore_rng_state,
)
from torchrl_cdd.trainers.evaluation import Evaluator
from torchrl_cdd.trainers.hooks import (
    CheckpointHook,
    EpisodeStatistics,
    EvaluationHook,
    LossLogger,
    ProgressHook,
    RunState,
)
from torchrl_cdd.trainers.replay import EpisodeReplayTrainer, drop_acting_extras, make_replay_buffer
from torchrl_cdd.trainers.results import ResultsWriter
from torchrl_cdd.trainers.run_folder import RunFolderLock, prepare_fresh_start, record_launch
from torchrl_cdd.trainers.stepper import CDDOptimizationStepper
from torchrl_cdd.trainers.strip import behaviour_strip
from torchrl_cdd.trainers.tensorboard import ResumableTensorboardLogger

__all__ = ["CDDTrainingRun", "seed_everything", "ARCHITECTURES"]

#: The agents a run can train: the paper's model (``"cdd"``) and its SAC-GRU baseline (``"sac_gru"``, no world model
#: and no curiosity; paper Supplementary "Experiment 1", :mod:`torchrl_cdd.baselines`).
ARCHITECTURES: tuple[str, ...] = ("cdd", "sac_gru")
#: The recurrent state size of each architecture when ``hidden_size`` is not given.
DEFAULT_HIDDEN_SIZE: dict[str, int] = {"cdd": 256, "sac_gru": SAC_GRU_HIDDEN_SIZE}


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch (CPU and CUDA)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _positive_int(name: str, value: Any, *, allow_zero: bool = False) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < (0 if allow_zero else 1):
        raise ValueError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} int, got {value!r}")
    return value


def _drop_sac_gru_acting_extras(batch: TensorDictBase) -> TensorDictBase:
    """The SAC-GRU baseline's acting extras (its GRU input and state, recomputed by every update) out of the replay."""
    return drop_acting_extras(batch).exclude(keys.RECURRENT_INPUT)


class CDDTrainingRun:
    """Everything of one training run, built from explicit keyword arguments (defaults: the paper's run).

    Args:
        run_dir: where ``episodes.csv``, ``scalars.csv``, TensorBoard events (``tb/``) and ``checkpoints/`` go.

    Keyword Args:
        epochs: training epochs (episodes + updates); the paper: 60,000.
        seed: seeds every random source (the same seed gives the same numbers on CPU).
        architecture: ``"cdd"`` (the paper's model, default) or ``"sac_gru"`` (its SAC-GRU baseline:
            :mod:`torchrl_cdd.baselines`, TorchRL's stock ``SACLoss`` with a recurrent actor and critics, no world
            model, no curiosity; it needs ``curiosity="none"`` and ``agent_voice=False``, and has no use for
            ``dkl_max`` and ``action_prior_coef``, which it ignores).
        vocabulary, exceptions, max_steps, num_envs, clip_actions, reference_control_feedback: the environment
            (:func:`~torchrl_cdd.trainers.make_env`).
        verbs: keep only these verbs of the vocabulary (names or indices;
            :func:`~torchrl_cdd.trainers.builders.restrict_verbs`),
            e.g. ``["watch", "be near", "push forward"]`` for the baseline's three-verb run; ``None``: all of them.
        hidden_size: the recurrent state size; ``None``: the architecture's (256 for ``"cdd"``, 384 for
            ``"sac_gru"``).
        agent_voice: the agent (:func:`~torchrl_cdd.trainers.make_agent`).
        fidelity: ``"reference"`` (default; every preset of the paper's experiments) follows the authors' code in
            everything that changes what the agent learns; ``"improved"`` has this package's corrections
            (:mod:`torchrl_cdd.fidelity`, :doc:`/differences`).
        curiosity, dkl_max, gamma, tau, actor_delay, target_entropy_per_dim, alpha_init, action_prior_coef: the
            losses (:func:`~torchrl_cdd.trainers.make_losses`; for ``"sac_gru"``
            :func:`~torchrl_cdd.baselines.make_sac_gru_losses` takes gamma, tau, target_entropy_per_dim and
            alpha_init, whose ``None`` there means the baseline's 1).
        updates_per_epoch: gradient updates per collected batch (the paper: 1).
        replay_capacity, batch_size: episode replay (256, 32).
        lr, weight_decay: Adam (3e-4, 1e-5) for every optimiser.
        logger: ``"tensorboard"`` or ``None``.
        scalar_every, strip_every, progress_bar: logging.
        test_every, rolling_window, sweep_every, sweep_max_goals: evaluation.
        checkpoint_every, keep_every: checkpoints.
        resume: ``"auto"`` (resume from ``run_dir/checkpoints/last.pt`` when it exists), ``"never"``, or a path.
        overwrite: when the run starts from scratch in a folder that holds results, move them aside into
            ``run_dir/previous/<time>/`` (:func:`~torchrl_cdd.trainers.run_folder.prepare_fresh_start`); without it
            such a start is refused. The folder is locked for the run's lifetime (one launch per folder).
        hparams: a flat mapping logged as the run's hyperparameters.
        device: ``"cpu"`` (default) or a CUDA device.
    """

    def __init__(
        self,
        run_dir: str | Path,
        *,
        epochs: int = 60_000,
        seed: int = 0,
        architecture: str = "cdd",
        vocabulary: int | str | Vocabulary = 3,
        verbs: Sequence[int | str] | None = None,
        exceptions: str | None = "none",
        max_steps: int = 30,
        num_envs: int = 1,
        clip_actions: bool = False,
        reference_control_feedback: bool | None = None,
        hidden_size: int | None = None,
        agent_voice: bool = False,
        curiosity: str = "all",
        dkl_max: float = 1.0,
        gamma: float = 0.9,
        tau: float = 0.1,
        actor_delay: int = 2,
        target_entropy_per_dim: float = -1.5,
        alpha_init: float | None = None,
        action_prior_coef: float = 0.05,
        fidelity: str = "reference",
        updates_per_epoch: int = 1,
        replay_capacity: int = 256,
        batch_size: int = 32,
        lr: float = 3e-4,
        weight_decay: float = 1e-5,
        logger: str | None = "tensorboard",
        scalar_every: int = 10,
        strip_every: int = 2000,
        progress_bar: bool = True,
        test_every: int = 50,
        rolling_window: int = 500,
        sweep_every: int = 5000,
        sweep_max_goals: int | None = None,
        checkpoint_every: int = 1000,
        keep_every: int = 10_000,
        resume: str | Path = "auto",
        overwrite: bool = False,
        hparams: Mapping[str, Any] | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        self.epochs = _positive_int("epochs", epochs)
        _positive_int("seed", seed, allow_zero=True)
        for name, value in (
            ("scalar_every", scalar_every),
            ("strip_every", strip_every),
            ("test_every", test_every),
            ("sweep_every", sweep_every),
            ("checkpoint_every", checkpoint_every),
            ("keep_every", keep_every),
        ):
            _positive_int(name, value, allow_zero=True)
        _positive_int("updates_per_epoch", updates_per_epoch)
        _positive_int("replay_capacity", replay_capacity)
        _positive_int("batch_size", batch_size)
        if batch_size > replay_capacity:
            raise ValueError(
                f"batch_size={batch_size} exceeds replay_capacity={replay_capacity}: a batch samples distinct episodes"
            )
        if keep_every and checkpoint_every and keep_every % checkpoint_every:
            raise ValueError(
                f"keep_every={keep_every} must be a multiple of checkpoint_every={checkpoint_every} (the kept "
                "checkpoints are copies of the periodic ones)"
            )
        if logger not in ("tensorboard", None, "none"):
            raise ValueError(f"logger must be 'tensorboard' or None, got {logger!r}")
        if architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {', '.join(ARCHITECTURES)}, got {architecture!r}")
        if hidden_size is None:
            hidden_size = DEFAULT_HIDDEN_SIZE[architecture]
        _positive_int("hidden_size", hidden_size)
        if architecture == "sac_gru":
            if curiosity != "none":
                raise ValueError(
                    f"architecture 'sac_gru' has no world model and no curiosity: pass curiosity='none' "
                    f"(got {curiosity!r})"
                )
            if agent_voice:
                raise ValueError("architecture 'sac_gru' has no agent voice: pass agent_voice=False")
        self.architecture = architecture
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._lock = RunFolderLock(self.run_dir)
        self._lock.acquire()  # one launch per folder; released by close(), or here if building fails
        try:
            self.device = torch.device(device)
            self.vocabulary = vocabulary if isinstance(vocabulary, Vocabulary) else make_vocabulary(vocabulary)
            if verbs is not None:
                self.vocabulary = restrict_verbs(self.vocabulary, list(verbs))
            self.exceptions = exception_map(exceptions)
            self.max_steps = max_steps
            self.seed = seed
            self.fingerprint = {
                "seed": seed,
                "vocabulary": self.vocabulary.name,
                "exceptions": self.exceptions.name,
                "max_steps": max_steps,
                "num_envs": num_envs,
                "hidden_size": hidden_size,
                "agent_voice": agent_voice,
                "curiosity": curiosity,
                "replay_capacity": replay_capacity,
                "batch_size": batch_size,
                "architecture": architecture,
                "fidelity": check_fidelity(fidelity),
                # what a resume cannot change: the restored state (optimisers, α, the statistics' windows) would
                # keep the old value without a word, so a changed value is refused, naming the setting
                "verbs": None if verbs is None else sorted(str(v) for v in verbs),
                "clip_actions": clip_actions,
                "reference_control_feedback": reference_control_feedback,
                "dkl_max": dkl_max,
                "gamma": gamma,
                "tau": tau,
                "actor_delay": actor_delay,
                "target_entropy_per_dim": target_entropy_per_dim,
                "alpha_init": alpha_init,
                "action_prior_coef": action_prior_coef,
                "updates_per_epoch": updates_per_epoch,
                "lr": lr,
                "weight_decay": weight_decay,
                "rolling_window": rolling_window,
            }
            checkpoint = self._find_checkpoint(resume)
            if checkpoint is None:
                prepare_fresh_start(self.run_dir, overwrite=overwrite)

            seed_everything(seed)
            env_kwargs = dict(
                vocabulary=self.vocabulary,
                exceptions=self.exceptions,
                max_steps=max_steps,
                clip_actions=clip_actions,
                reference_control_feedback=reference_control_feedback,
                fidelity=fidelity,
            )
            if architecture == "cdd":
                self.agent = make_agent(
                    hidden_size=hidden_size, agent_voice=agent_voice, fidelity=fidelity, device=self.device
                )
                self.losses = make_losses(
                    self.agent,
                    curiosity=curiosity,
                    dkl_max=dkl_max,
                    gamma=gamma,
                    tau=tau,
                    target_entropy_per_dim=target_entropy_per_dim,
                    alpha_init=alpha_init,
                    action_prior_coef=action_prior_coef,
                    fidelity=fidelity,
                )
                self.optimizers = make_optimizers(self.losses, lr=lr, weight_decay=weight_decay)
                self.stepper = CDDOptimizationStepper(
                    self.losses, self.optimizers, actor_delay=actor_delay, fidelity=fidelity
                )
            else:
                self.agent = make_sac_gru_agent(hidden_size=hidden_size, fidelity=fidelity, device=self.device)
                self.losses = make_sac_gru_losses(
                    self.agent,
                    gamma=gamma,
                    tau=tau,
                    target_entropy_per_dim=target_entropy_per_dim,
                    fidelity=fidelity,
                    **({} if alpha_init is None else {"alpha_init": alpha_init}),
                )
                self.optimizers = make_sac_gru_optimizers(self.agent, self.losses, lr=lr, weight_decay=weight_decay)
                self.stepper = SACGRUOptimizationStepper(
                    self.agent,
                    self.losses,
                    self.optimizers,
                    actor_delay=actor_delay,
                    first_update_epoch=2 if fidelity == "reference" else 1,
                )
            self.replay = make_replay_buffer(
                capacity=replay_capacity, max_steps=max_steps, batch_size=batch_size, seed=seed + 1
            )

            # The training environment is built here (not in the collector) so that a resumed run can rewind its
            # random state to the last reset before the collector's first reset replays it.
            if num_envs == 1:
                self.train_env = make_env(split="train", seed=seed, device=self.device, **env_kwargs)
                if checkpoint is not None:
                    self.train_env.set_rng_state(checkpoint["state"]["train_env"], rewind_to_last_reset=True)
                env_arg: Any = self.train_env
            else:
                # Several workers: each has its own goal/placement generator, seeded apart by ParallelEnv.set_seed
                # on a fresh start, restored from the checkpoint (rewound to the reset that began the next epoch)
                # on a resume. The collector's first reset then draws what the uninterrupted run drew.
                self.train_env = ParallelEnv(
                    num_envs, make_env_factory(split="train", seed=seed, device=self.device, **env_kwargs)
                )
                if checkpoint is None:
                    self.train_env.set_seed(seed)
                else:
                    self._restore_worker_rng(checkpoint["state"])
                env_arg = self.train_env
            self.collector = make_collector(
                env_arg, self.agent.policy, num_envs=num_envs, max_steps=max_steps, device=self.device
            )

            self.evaluator = Evaluator(
                lambda split: make_env(
                    split=split, seed=seed + (1000 if split == "train" else 2000), device=self.device, **env_kwargs
                ),
                self.agent.policy,
                vocabulary=self.vocabulary,
                is_exception=self.exceptions.is_exception,
                max_steps=max_steps,
            )
            self.logger = (
                ResumableTensorboardLogger(
                    exp_name="tb",
                    log_dir=str(self.run_dir),
                    purge_step=None if checkpoint is None else int(checkpoint["state"]["epoch"]) + 1,
                )
                if logger == "tensorboard"
                else None
            )
            self.results = ResultsWriter(self.run_dir)
            self.state = RunState(epochs=self.epochs)

            self.trainer = Trainer(
                collector=self.collector,
                total_frames=(self.epochs + 1) * max_steps * num_envs,
                frame_skip=1,
                optim_steps_per_batch=updates_per_epoch,
                loss_module=self.losses.sac,
                optimization_stepper=self.stepper,
                logger=None,
                progress_bar=False,
                save_trainer_interval=math.inf,
                log_interval=math.inf,
                # the Trainer would keep every epoch's losses in memory for ever (about 1 GB over 120,000 epochs);
                # LossLogger writes them to TensorBoard and scalars.csv instead
                auto_log_optim_steps=False,
            )
            self.replay_hook = EpisodeReplayTrainer(
                self.replay, batch_size=batch_size, store_after_update=self.fingerprint["fidelity"] == "reference"
            )
            rb_hook = self.replay_hook
            self.trainer.register_op(
                "batch_process", drop_acting_extras if architecture == "cdd" else _drop_sac_gru_acting_extras
            )
            self.trainer.register_op("batch_process", rb_hook.extend)
            self.trainer.register_op("process_optim_batch", rb_hook.sample)
            self.statistics = EpisodeStatistics(
                self.state, self.results, vocabulary=self.vocabulary, exceptions=self.exceptions, window=rolling_window
            )
            self.statistics.register(self.trainer)
            self.loss_logger = LossLogger(
                self.state, self.results, self.statistics, self.logger, every=scalar_every or self.epochs
            )
            self.loss_logger.register(self.trainer)
            self.evaluation = EvaluationHook(
                self.state,
                self.evaluator,
                self.statistics,
                test_every=test_every,
                sweep_every=sweep_every,
                sweep_max_goals=sweep_max_goals,
                strip_every=strip_every if self.logger is not None else 0,
                strip_writer=self._write_strip,
            )
            self.evaluation.register(self.trainer)
            self.checkpoints = CheckpointHook(
                self.state,
                self.run_dir / "checkpoints",
                self.gather_state,
                self.fingerprint,
                every=checkpoint_every,
                keep_every=keep_every,
            )
            self.checkpoints.register(self.trainer)
            after_epoch = [
                lambda: self.evaluation.run(self.state.epoch),
                self.loss_logger.after_epoch,
                self.checkpoints.after_epoch,
            ]
            if num_envs > 1:
                # Every epoch starts each worker on a fresh episode: the episodes still in flight when the batch of
                # num_envs whole episodes is complete are dropped (never stored), so nothing but the workers'
                # random states carries over from one epoch to the next, and a resume continues exactly.
                self.trainer.register_op("post_steps", self.collector.reset)
            self.progress = ProgressHook(
                self.state,
                self.trainer,
                self.statistics,
                after_epoch,
                on_interrupted=self.checkpoints.save,
                progress_bar=progress_bar,
            )
            self.progress.register(self.trainer)

            if checkpoint is not None:
                self._restore(checkpoint)
            elif self.logger is not None and hparams:
                self.logger.log_hparams(dict(hparams))
        except BaseException:
            self._lock.release()
            raise

    # ------------------------------------------------------------------------------------------ checkpoints
    def _find_checkpoint(self, resume: str | Path) -> dict[str, Any] | None:
        if resume in ("never", None, False):
            return None
        path = self.run_dir / "checkpoints" / "last.pt" if resume == "auto" else Path(resume)
        if resume == "auto" and not path.exists():
            return None
        # checkpoints written before the baseline existed carry no "architecture": they are the paper's model
        others = {k: v for k, v in self.fingerprint.items() if k != "architecture"}
        payload = load_checkpoint(path, fingerprint=others)
        saved = payload["fingerprint"].get("architecture", "cdd")
        if saved != self.architecture:
            raise CheckpointError(
                f"checkpoint {str(path)!r} was written by a run with other settings: architecture: checkpoint has "
                f"{saved!r}, this run has {self.architecture!r}"
            )
        return payload

    def _model_state(self) -> dict[str, Any]:
        if self.architecture == "cdd":
            return {"world_model": self.agent.world_model.state_dict()}
        return {
            "actor_encoder": self.agent.actor_encoder.state_dict(),
            "critic_encoder": self.agent.critic_encoder.state_dict(),
        }

    def _load_model_state(self, state: Mapping[str, Any]) -> None:
        if self.architecture == "cdd":
            self.agent.world_model.load_state_dict(state["world_model"])
            self.agent.world_model.eval()
        else:
            for name in ("actor_encoder", "critic_encoder"):
                encoder = getattr(self.agent, name)
                encoder.load_state_dict(state[name])
                encoder.eval()

    def gather_state(self) -> dict[str, Any]:
        """Everything needed to continue the run exactly: models, optimisers, replay, every RNG, counters."""
        replay = self.replay_hook.state_dict()
        state = {
            **self._model_state(),
            "sac": self.losses.sac.state_dict(),
            "stepper": self.stepper.state_dict(),
            "replay": replay["replay_buffer"],
            "replay_pending": replay["pending"],
            "rng": capture_rng_state(),
            "statistics": self.statistics.state_dict(),
            "loss_logger": self.loss_logger.state_dict(),
            "evaluation": self.evaluation.state_dict(),
            # the Trainer's frame count (its stop criterion); its optimisation counter is private and used by
            # nothing of the run's (the stepper keeps the update count), so it restarts at 0 on a resume
            "trainer": {"collected_frames": self.trainer.collected_frames},
            "epoch": self.state.epoch,
            # the float results depend on it (about 1e-5 relative from epoch 2 on CPU): recorded, checked on resume
            "threads": torch.get_num_threads(),
        }
        if isinstance(self.train_env, ParallelEnv):
            state["train_envs"] = list(self.train_env.rng_state())  # one per worker, in worker order
        else:
            state["train_env"] = self.train_env.rng_state()
        return state

    def _restore_worker_rng(self, state: Mapping[str, Any]) -> None:
        saved = state.get("train_envs")
        if not isinstance(saved, list) or len(saved) != self.train_env.num_workers:
            raise CheckpointError(
                f"checkpoint holds no random state for each of the {self.train_env.num_workers} training "
                "environments (it was written by an older version, which could not resume several envs exactly)"
            )
        for index, worker_state in enumerate(saved):
            self.train_env[index].set_rng_state(worker_state, rewind_to_last_reset=True)

    def _restore(self, checkpoint: Mapping[str, Any]) -> None:
        s = checkpoint["state"]
        try:
            self._load_model_state(s)
            self.losses.sac.load_state_dict(s["sac"])
            self.stepper.load_state_dict(s["stepper"])
            self.replay_hook.load_state_dict({"replay_buffer": s["replay"], "pending": s.get("replay_pending")})
            self.statistics.load_state_dict(s["statistics"])
            self.loss_logger.load_state_dict(s["loss_logger"])
            self.evaluation.load_state_dict(s["evaluation"])
        except (KeyError, RuntimeError, ValueError) as err:
            raise CheckpointError(f"checkpoint does not match this run's models or buffers: {err}") from err
        saved_threads = s.get("threads")
        if saved_threads is not None and saved_threads != torch.get_num_threads():
            warnings.warn(
                f"resuming a run written with {saved_threads} torch threads on {torch.get_num_threads()}: the run "
                "goes on correctly, but its numbers will not equal an uninterrupted run's (set threads= to match)",
                stacklevel=2,
            )
        self.trainer.collected_frames = s["trainer"]["collected_frames"]
        self.state.epoch = int(s["epoch"])
        self.results.truncate(self.state.epoch)
        restore_rng_state(s["rng"])

    # ------------------------------------------------------------------------------------------ logging
    def _write_strip(self, epoch: int) -> None:
        env = self.evaluator.envs["train"]
        image = behaviour_strip(env, self.agent.policy, max_steps=self.max_steps)
        self.logger.experiment.add_image("behaviour/strip", image, global_step=epoch, dataformats="HWC")

    # ------------------------------------------------------------------------------------------ running
    def train(self) -> dict[str, float]:
        """Run the remaining epochs; returns the final rolling success rates.

        Each call that has epochs left appends a row to ``launches.csv`` (time, host, pid, the epoch it starts
        from, the target, the torch thread count), the run folder's history of launches.
        """
        if not self.complete:
            record_launch(self.run_dir, start_epoch=self.state.epoch, epochs=self.epochs)
        if self.evaluation.pending is not None:
            # a stop interrupted this epoch's evaluation (rolled back): evaluate it, then log and checkpoint it
            self.progress.run_after_epoch()
        if self.state.epoch == 0 and self.evaluation.test_every:
            self.statistics.add([self.evaluator.generalisation_test(0)])  # the reference also tests at epoch 0
        if self.state.epoch < self.epochs:
            try:
                self.trainer.train()
            finally:
                self.close()
        else:
            self.close()
        return self.statistics.summary()

    @property
    def complete(self) -> bool:
        """Whether the run has all its epochs, each evaluated (nothing is left for :meth:`train` to do)."""
        return self.state.epoch >= self.epochs and self.evaluation.pending is None

    def close(self) -> None:
        """Shut the collector and the evaluation envs down, flush the logger and release the run folder."""
        try:
            self.collector.shutdown()
            self.evaluator.close()
            if self.logger is not None:
                self.logger.experiment.flush()
        finally:
            self._lock.release()
