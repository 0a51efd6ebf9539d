"""Train the curiosity-driven developmental agent of Tinker, Doya & Tani on the truck-crane arena.

The defaults are the paper's run: all curiosity, the full vocabulary, 60,000 epochs (one episode and one update per
epoch). Presets select the paper's experiments::

    python examples/train_cdd.py                          # Experiment 1, all curiosity (the paper's default)
    python examples/train_cdd.py preset=exp1_no_curiosity seed=3
    python examples/train_cdd.py preset=exp2_set1         # Experiment 2, smallest vocabulary
    python examples/train_cdd.py preset=exp3_exceptions   # Experiment 3 (and preset=exp3_control)
    python examples/train_cdd.py preset=baseline_sac_gru  # the SAC-GRU baseline (and preset=baseline_sac_gru_three)
    python examples/train_cdd.py preset=smoke             # a one-minute end-to-end run

Several seeds of one condition (Hydra multirun), in parallel processes, one per core (hydra-joblib-launcher)::

    python examples/train_cdd.py -m preset=exp1_all_curiosity seed=0,1,2,3,4,5,6,7,8,9 hydra/launcher=parallel threads=1

Runs land in ``outputs/<experiment>/seed<seed>/`` (multiruns: ``multirun/<experiment>/seed<seed>/``) with TensorBoard
events in ``tb/``, ``episodes.csv``, ``scalars.csv`` and ``checkpoints/``. Running the same command again resumes
every run from its ``checkpoints/last.pt``. See ``docs/reproducing.rst`` for every experiment of the paper.
"""

from __future__ import annotations

import math
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, ListConfig, OmegaConf

from torchrl_cdd.fidelity import FIDELITY_MODES
from torchrl_cdd.language import VERBS, LanguageError, verb_index
from torchrl_cdd.optimization import NonFiniteError
from torchrl_cdd.trainers import CDDTrainingRun
from torchrl_cdd.trainers.checkpoint import CheckpointError
from torchrl_cdd.trainers.run_folder import RunFolderError


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the key."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _pos_int(v: Any) -> bool:
    return _is_int(v) and v > 0


def _nonneg_int(v: Any) -> bool:
    return _is_int(v) and v >= 0


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _pos_float(v: Any) -> bool:
    return _finite(v) and v > 0


def _nonneg_float(v: Any) -> bool:
    return _finite(v) and v >= 0


def _boolean(v: Any) -> bool:
    return isinstance(v, bool)


def _verb(v: Any) -> int | None:
    """The index of a verb given by name or index (:func:`torchrl_cdd.language.verb_index`), else None."""
    try:
        return verb_index(v)
    except LanguageError:
        return None


def _verbs(v: Any) -> bool:
    if v is None:
        return True
    if not isinstance(v, (list, ListConfig)) or len(v) == 0:
        return False
    indices = [_verb(x) for x in v]
    return None not in indices and len(set(indices)) == len(indices)


#: Every validated key: (predicate, what a valid value is).
RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "epochs": (_pos_int, "a positive integer"),
    "seed": (_nonneg_int, "a non-negative integer"),
    "device": (lambda v: isinstance(v, str) and (v == "cpu" or v.startswith("cuda")), "'cpu' or 'cuda[:N]'"),
    "fidelity": (lambda v: v in FIDELITY_MODES, " or ".join(FIDELITY_MODES)),
    "threads": (lambda v: v is None or _pos_int(v), "null (torch's default) or a positive integer"),
    "env.vocabulary": (lambda v: v in (1, 2, 3, "set1", "set2", "set3"), "1, 2 or 3"),
    "env.verbs": (_verbs, "null or a non-empty list of distinct verbs (" + ", ".join(VERBS) + ")"),
    "env.exceptions": (
        lambda v: v in ("none", "exceptions", "pseudo_exceptions"),
        "none, exceptions or pseudo_exceptions",
    ),
    "env.max_steps": (_pos_int, "a positive integer"),
    "env.num_envs": (_pos_int, "a positive integer"),
    "env.clip_actions": (_boolean, "true or false"),
    "env.reference_control_feedback": (lambda v: v is None or _boolean(v), "null, true or false"),
    "agent.architecture": (lambda v: v in ("cdd", "sac_gru"), "cdd or sac_gru"),
    "agent.hidden_size": (lambda v: v is None or _pos_int(v), "null (the architecture's) or a positive integer"),
    "agent.agent_voice": (_boolean, "true or false"),
    "loss.curiosity": (lambda v: v in ("none", "sensory_motor", "all"), "none, sensory_motor or all"),
    "loss.dkl_max": (_pos_float, "a positive finite number"),
    "loss.gamma": (lambda v: _nonneg_float(v) and v <= 1, "a number in [0, 1]"),
    "loss.tau": (lambda v: _pos_float(v) and v <= 1, "a number in (0, 1]"),
    "loss.actor_delay": (_pos_int, "a positive integer"),
    "loss.target_entropy_per_dim": (_finite, "a finite number"),
    "loss.alpha_init": (lambda v: v is None or _pos_float(v), "null or a positive finite number"),
    "loss.action_prior_coef": (_nonneg_float, "a non-negative finite number"),
    "collector.updates_per_epoch": (_pos_int, "a positive integer"),
    "replay.capacity": (_pos_int, "a positive integer"),
    "replay.batch_size": (_pos_int, "a positive integer"),
    "optim.lr": (_pos_float, "a positive finite number"),
    "optim.weight_decay": (_nonneg_float, "a non-negative finite number"),
    "logger.backend": (lambda v: v in ("tensorboard", "none"), "tensorboard or none"),
    "logger.scalar_every": (_nonneg_int, "a non-negative integer"),
    "logger.strip_every": (_nonneg_int, "a non-negative integer"),
    "logger.progress_bar": (_boolean, "true or false"),
    "eval.test_every": (_nonneg_int, "a non-negative integer"),
    "eval.rolling_window": (_pos_int, "a positive integer"),
    "eval.sweep_every": (_nonneg_int, "a non-negative integer"),
    "eval.sweep_max_goals": (lambda v: v is None or _pos_int(v), "null or a positive integer"),
    "checkpoint.every": (_nonneg_int, "a non-negative integer"),
    "checkpoint.keep_every": (_nonneg_int, "a non-negative integer"),
    "checkpoint.overwrite": (_boolean, "true or false"),
    "checkpoint.resume": (
        lambda v: isinstance(v, str) and (v in ("auto", "never") or v.endswith(".pt")),
        "auto, never or a path to a .pt file",
    ),
}


def validate(cfg: DictConfig) -> None:
    """Reject a bad value with a message that names its key."""
    for key, (ok, expected) in RULES.items():
        value = OmegaConf.select(cfg, key, throw_on_missing=True)
        if not ok(value):
            raise ConfigError(f"config value {key}={value!r} is invalid: expected {expected}")
    if cfg.agent.architecture == "sac_gru":
        if cfg.loss.curiosity != "none":
            raise ConfigError(
                f"config value loss.curiosity={cfg.loss.curiosity!r} is invalid: agent.architecture=sac_gru has no "
                "world model and no curiosity; use loss.curiosity=none (preset=baseline_sac_gru sets it)"
            )
        if cfg.agent.agent_voice:
            raise ConfigError(
                "config value agent.agent_voice=True is invalid: agent.architecture=sac_gru has no agent voice"
            )
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"config value device={cfg.device!r} is invalid: CUDA is not available on this machine")


def make_run(cfg: DictConfig, run_dir: str | Path) -> CDDTrainingRun:
    validate(cfg)
    return CDDTrainingRun(
        run_dir,
        epochs=cfg.epochs,
        seed=cfg.seed,
        device=cfg.device,
        architecture=cfg.agent.architecture,
        vocabulary=cfg.env.vocabulary,
        verbs=None if cfg.env.verbs is None else [VERBS[_verb(v)] for v in cfg.env.verbs],
        exceptions=cfg.env.exceptions,
        max_steps=cfg.env.max_steps,
        num_envs=cfg.env.num_envs,
        clip_actions=cfg.env.clip_actions,
        reference_control_feedback=cfg.env.reference_control_feedback,
        hidden_size=cfg.agent.hidden_size,
        agent_voice=cfg.agent.agent_voice,
        curiosity=cfg.loss.curiosity,
        dkl_max=cfg.loss.dkl_max,
        gamma=cfg.loss.gamma,
        tau=cfg.loss.tau,
        actor_delay=cfg.loss.actor_delay,
        target_entropy_per_dim=cfg.loss.target_entropy_per_dim,
        alpha_init=cfg.loss.alpha_init,
        action_prior_coef=cfg.loss.action_prior_coef,
        fidelity=cfg.fidelity,
        updates_per_epoch=cfg.collector.updates_per_epoch,
        replay_capacity=cfg.replay.capacity,
        batch_size=cfg.replay.batch_size,
        lr=cfg.optim.lr,
        weight_decay=cfg.optim.weight_decay,
        logger=None if cfg.logger.backend == "none" else cfg.logger.backend,
        scalar_every=cfg.logger.scalar_every,
        strip_every=cfg.logger.strip_every,
        progress_bar=cfg.logger.progress_bar,
        test_every=cfg.eval.test_every,
        rolling_window=cfg.eval.rolling_window,
        sweep_every=cfg.eval.sweep_every,
        sweep_max_goals=cfg.eval.sweep_max_goals,
        checkpoint_every=cfg.checkpoint.every,
        keep_every=cfg.checkpoint.keep_every,
        resume=cfg.checkpoint.resume,
        overwrite=cfg.checkpoint.overwrite,
        hparams={k: str(v) for k, v in _flatten(OmegaConf.to_container(cfg, resolve=True)).items()},
    )


def _flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@hydra.main(version_base="1.3", config_path="config", config_name="config")
def main(cfg: DictConfig) -> None:
    run_dir = Path(hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
    if _pos_int(cfg.get("threads")):
        torch.set_num_threads(cfg.threads)
    try:
        run = make_run(cfg, run_dir)
    except (ConfigError, CheckpointError, LanguageError, RunFolderError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    if run.complete:
        print(f"run folder: {run_dir} is already complete ({run.state.epoch} of {run.epochs} epochs); nothing to do")
        run.close()
        return
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    print(f"run folder: {run_dir}  (tensorboard --logdir {run_dir / 'tb'})")
    if run.state.epoch > 0:
        print(f"resuming from epoch {run.state.epoch} of {run.epochs}")
    try:
        rates = run.train()
    except NonFiniteError as err:
        print(f"error: {err}; the last checkpoint is the last good state", file=sys.stderr)
        sys.exit(3)
    print("rolling success rates: " + ", ".join(f"{k}={v:.3f}" for k, v in sorted(rates.items())))
    if run.state.stop_signal is not None:
        name = signal.Signals(run.state.stop_signal).name
        print(
            f"interrupted by {name} after epoch {run.state.epoch} of {run.epochs}; the checkpoint is written: run "
            f"the same command to resume (exit code {128 + run.state.stop_signal})",
            file=sys.stderr,
        )
        sys.exit(128 + run.state.stop_signal)


if __name__ == "__main__":
    torch.set_float32_matmul_precision("high")
    main()
