"""Train the curiosity-driven developmental agent of Tinker, Doya & Tani on the truck-crane arena.

The training command of an installed package (``python -m torchrl_cdd.train``, or the ``cdd-train`` console
script; ``examples/train_cdd.py`` calls the same :func:`main`), with its Hydra configs inside the package
(``torchrl_cdd/configs``). The defaults are the paper's run: all curiosity, the full vocabulary, 60,000 epochs
(one episode and one update per epoch). Presets select the paper's experiments::

    python -m torchrl_cdd.train                          # Experiment 1, all curiosity (the paper's default)
    python -m torchrl_cdd.train preset=exp1_no_curiosity seed=3
    python -m torchrl_cdd.train preset=exp2_set1         # Experiment 2, smallest vocabulary
    python -m torchrl_cdd.train preset=exp3_exceptions   # Experiment 3 (and preset=exp3_control)
    python -m torchrl_cdd.train preset=baseline_sac_gru  # the SAC-GRU baseline (and preset=baseline_sac_gru_three)
    python -m torchrl_cdd.train preset=fast              # the paper's agent trained faster (docs: Developing faster)
    python -m torchrl_cdd.train preset=smoke             # a short end-to-end run

Several seeds of one condition (Hydra multirun), in parallel processes, one per core (hydra-joblib-launcher)::

    python -m torchrl_cdd.train -m preset=exp1_all_curiosity seed=0,1,2,3,4,5,6,7,8,9 hydra/launcher=parallel threads=1

Runs land in ``outputs/<experiment>/seed<seed>/`` (multiruns: ``multirun/<experiment>/seed<seed>/``) with TensorBoard
events in ``tb/``, ``episodes.csv``, ``scalars.csv`` and ``checkpoints/``. Running the same command again resumes
every run from its ``checkpoints/last.pt``. See ``docs/reproducing.rst`` for every experiment of the paper.
"""

from __future__ import annotations

import os

# TorchRL prints INFO lines (in colour) unless told otherwise; keep a run's console to its own lines. Set
# RL_LOGGING_LEVEL=INFO to see them again. Read by torchrl when it is first imported, so this comes first.
os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import dataclasses  # noqa: E402
import logging  # noqa: E402
import re  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

try:
    import hydra  # noqa: E402
except ImportError as err:  # pragma: no cover - depends on the installation
    raise SystemExit(
        "error: training needs Hydra, which is in the package's 'train' extra: pip install 'torchrl-cdd[train]'"
    ) from err
import torch  # noqa: E402
from hydra.core.config_store import ConfigStore  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from torchrl_cdd.devices import parse_device  # noqa: E402
from torchrl_cdd.language import LanguageError  # noqa: E402
from torchrl_cdd.optimization import NonFiniteError  # noqa: E402
from torchrl_cdd.trainers import CDDTrainingRun  # noqa: E402
from torchrl_cdd.trainers.checkpoint import CheckpointError  # noqa: E402
from torchrl_cdd.trainers.config import ConfigError, TrainConfig  # noqa: E402
from torchrl_cdd.trainers.progress import STOP_SIGNALS  # noqa: E402
from torchrl_cdd.trainers.run_folder import RunFolderError  # noqa: E402

# The typed schema under every preset: a misspelt key or a wrong type fails when Hydra composes the config.
ConfigStore.instance().store(name="schema", node=TrainConfig)

__all__ = ["ConfigError", "validate", "main"]


def validate(cfg: DictConfig) -> TrainConfig:
    """The composed Hydra config as a validated :class:`~torchrl_cdd.trainers.config.TrainConfig`; a bad value
    raises :class:`ConfigError` naming its key."""
    config = TrainConfig.from_mapping(OmegaConf.to_container(cfg, resolve=True))
    try:
        parse_device(config.device, setting="config value device")
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return config


#: The run's own lines (the folder, a resume, the final rates, an error) also go to the run folder's
#: ``train_cdd.log`` through this logger, whose only handler is that file (``configs/config.yaml``).
RUN_LOG = logging.getLogger("torchrl_cdd.run")


def _say(message: str, *, error: bool = False) -> None:
    print(message, file=sys.stderr if error else sys.stdout, flush=True)
    (RUN_LOG.error if error else RUN_LOG.info)(message)


@hydra.main(version_base="1.3", config_path="configs", config_name="config")
def main(cfg: DictConfig) -> None:
    """The training run of the composed config (Hydra's command line: ``key=value`` overrides, ``-m`` for
    multiruns)."""
    run_dir = Path(hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
    try:
        config = validate(cfg)
        if config.threads is not None:
            torch.set_num_threads(config.threads)
        run = CDDTrainingRun(run_dir, config, hparams=config.hparams())
    except (ConfigError, CheckpointError, LanguageError, RunFolderError, ValueError) as err:
        _say(f"error: {err}", error=True)
        sys.exit(2)
    if run.complete:
        try:
            if not (run_dir / "weights.pt").exists():  # a launch killed between its last checkpoint and its weights
                run.save_weights()
        finally:
            run.close()
        _say(f"run folder: {run_dir} is already complete ({run.counter.epoch} of {run.epochs} epochs); nothing to do")
        return
    # the run's record of its settings, with every fidelity flag as resolved (null in the group: the mode's)
    record = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    record.fidelity_flags = config.flags().as_dict()
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(record))
    _say(f"run folder: {run_dir}  (tensorboard --logdir {run_dir / 'tb'})")
    if run.counter.epoch > 0:
        _say(f"resuming from epoch {run.counter.epoch} of {run.epochs}")
    try:
        rates = run.train()
    except NonFiniteError as err:
        _say(f"error: {err}; the last checkpoint is the last good state", error=True)
        sys.exit(3)
    except (CheckpointError, RunFolderError) as err:  # a full disk or a folder that became read-only
        _say(f"error: {err}", error=True)
        sys.exit(2)
    _say("rolling success rates: " + ", ".join(f"{k}={v:.3f}" for k, v in sorted(rates.items())))
    if run.stop.signal is not None:
        name = signal.Signals(run.stop.signal).name
        _say(
            f"interrupted by {name} after epoch {run.counter.epoch} of {run.epochs}; the checkpoint is written: run "
            f"the same command to resume (exit code {128 + run.stop.signal})",
            error=True,
        )
        sys.exit(128 + run.stop.signal)


CONFIG_DIR = Path(__file__).resolve().parent / "configs"


def _group_keys(group: str) -> list[str]:
    """The keys of a config group (``optim`` -> ``lr``, ``alpha_lr``, ...)."""
    value = getattr(TrainConfig(), group, None)
    return [f.name for f in dataclasses.fields(value)] if dataclasses.is_dataclass(value) else []


def describe_override_error(err: BaseException) -> str:
    """One line for a Hydra composition error: the key or value it is about, and what is valid."""
    chain, x = [], err
    while x is not None and len(chain) < 8:
        chain.append(x)
        x = x.__cause__ or x.__context__
    first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    missing = re.search(r"Could not find '(.+)/([^/']+)'", first)
    if missing:  # a config group's option (preset=..., hydra/launcher=...): Hydra lists the available ones
        group, name = missing.groups()
        listed = re.search(r"Available options in '[^']+':\n((?:\t[^\n]*\n?)*)", str(err))
        options = [o.strip() for o in listed.group(1).splitlines() if o.strip()] if listed else []
        if not options:  # no listing: the package's own options of the group
            options = sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))
        return f"unknown {group} {name!r}; the options of {group} are: {', '.join(options) or '(none)'}"
    for cause in chain[1:]:
        text = str(cause)
        key = re.search(r"full_key: (\S+)", text)
        unknown = re.search(r"Key '([^']+)' not in '([^']+)'", text)
        if unknown and key:
            full = key.group(1)
            group = full.split(".")[0] if "." in full else ""
            valid = _group_keys(group) if group else [f.name for f in dataclasses.fields(TrainConfig)]
            where = f"the keys of {group} are" if group else "the top-level keys are"
            return f"unknown config key {full}; {where}: {', '.join(valid)}"
        convert = re.search(r"Value '([^']*)' of type '\w+' could not be converted to (\w+)", text)
        if convert and key:
            return f"config value {key.group(1)}={convert.group(1)!r} is invalid: expected {convert.group(2).lower()}"
        not_list = re.search(r"Invalid value assigned: \w+ is not a ListConfig", text)
        given = re.search(r"override [^=\s]+=(.*)$", first)
        if not_list and key and given:
            return f"config value {key.group(1)}={given.group(1)!r} is invalid: expected a list"
    return first


def check_overrides(overrides: list[str]) -> str | None:
    """Compose and validate the config from ``overrides`` as the run will; a one-line description of what is
    wrong, or ``None``. Multiruns and Hydra's own flags (``-m``, ``--cfg``, ...) are left to Hydra (and each run's
    own validation)."""
    if any(arg.startswith("-") for arg in overrides):
        return None
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
            cfg = compose("config", overrides=overrides)
    except (HydraException, OmegaConfBaseException) as err:
        return describe_override_error(err)
    try:  # every value's own check, before Hydra makes the run folder (a refused launch leaves none behind)
        validate(cfg)
    except (ConfigError, LanguageError, ValueError) as err:
        return str(err)
    return None


def run() -> None:
    """The console script's and ``python -m``'s entry point. A command line Hydra cannot compose stops with one
    line naming the key or value and exit code 2, as any other bad setting does. A stop signal while the run is
    built or after its last epoch ends the process at once, as the signal's default action does (nothing is lost:
    the checkpoint on disk is the run's state, and the next launch removes any file half-written); from the first
    epoch's evaluation on, the run's own handlers ask for a checkpoint first
    (:class:`~torchrl_cdd.trainers.progress.Progress`)."""
    for signum in STOP_SIGNALS:
        if signal.getsignal(signum) is not signal.SIG_IGN:  # SIGHUP under nohup stays ignored
            signal.signal(signum, signal.SIG_DFL)
    problem = check_overrides(sys.argv[1:])
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        sys.exit(2)
    torch.set_float32_matmul_precision("high")
    main()


if __name__ == "__main__":
    run()
