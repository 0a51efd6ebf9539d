"""The training run's typed configuration: one dataclass per Hydra group, with every range check in one place.

:class:`TrainConfig` mirrors ``torchrl_cdd/configs`` (the groups ``env``, ``agent``, ``loss``, ``collector``,
``replay``, ``optim``, ``logger``, ``eval``, ``checkpoint`` and the top-level keys); :mod:`torchrl_cdd.train`
registers it as Hydra's structured config, so a misspelt key or a wrong type fails at composition, and
:meth:`TrainConfig.validate` rejects a bad value with a message that names its key::

    config value optim.lr=-1 is invalid: expected a positive finite number

The defaults are the paper's run (all curiosity, the full vocabulary, 60,000 epochs; paper Supplementary Tables
S1-S9 and :doc:`/differences`). In Python, :meth:`TrainConfig.replace` takes the same values by their short names
(``epochs=4, batch_size=2, checkpoint_every=0``; :meth:`TrainConfig.short_names` lists them), which is what
:class:`~torchrl_cdd.trainers.CDDTrainingRun` accepts as keywords.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from torchrl_cdd.devices import device_name_is_valid
from torchrl_cdd.fidelity import FIDELITY_FLAG_NAMES, FIDELITY_MODES, FidelityFlags, fidelity_flags
from torchrl_cdd.keys import COMMAND, FEEDBACK
from torchrl_cdd.language import (
    VERBS,
    ExceptionMap,
    LanguageError,
    Task,
    Vocabulary,
    exception_map,
    restrict_verbs,
    verb_index,
)
from torchrl_cdd.language import vocabulary as make_vocabulary
from torchrl_cdd.modules.modalities import MODALITY_TABLES, ModalityTable, modality_table, table_digest

__all__ = [
    "ConfigError",
    "EnvConfig",
    "AgentConfig",
    "LossConfig",
    "CollectorConfig",
    "ReplayConfig",
    "OptimConfig",
    "LoggerConfig",
    "EvalConfig",
    "CheckpointConfig",
    "FidelityFlagsConfig",
    "TrainConfig",
    "ARCHITECTURES",
    "RESUME_FIXED",
]

#: The agents a run can train: the paper's model and its SAC-GRU baseline (paper Supplementary "Experiment 1").
ARCHITECTURES: tuple[str, ...] = ("cdd", "sac_gru")


#: The settings a resume cannot change (the restored optimisers, α and statistics' windows would keep the old
#: value without a word): a checkpoint that differs in any of them is refused, naming them
#: (:meth:`TrainConfig.fingerprint`). The epochs and the logging, evaluation and checkpoint intervals can change.
RESUME_FIXED: tuple[str, ...] = (
    *("seed", "env.max_steps", "env.num_envs", "agent.agent_voice", "loss.curiosity", "replay.batch_size"),
    *("agent.architecture", "fidelity", "env.clip_actions", "loss.dkl_max"),
    *("loss.gamma", "loss.tau", "loss.actor_delay", "loss.target_entropy_per_dim", "loss.alpha_init"),
    *("loss.action_prior_coef", "collector.updates_per_epoch", "optim.lr", "optim.weight_decay"),
    *("eval.rolling_window", "replay.hindsight", "optim.alpha_lr", "loss.sac_updates", "loss.td_lambda"),
    "agent.modalities",
)


_T = TypeVar("_T")


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the key."""


# ------------------------------------------------------------------------------------------------ value checks
def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _finite(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _verbs(v: object) -> bool:
    if v is None:
        return True
    if not isinstance(v, (list, tuple)) or len(v) == 0:
        return False
    try:
        indices = [verb_index(x) for x in v]
    except LanguageError:
        return False
    return len(set(indices)) == len(indices)


POSITIVE_INT = (lambda v: _is_int(v) and v > 0, "a positive integer")
NON_NEGATIVE_INT = (lambda v: _is_int(v) and v >= 0, "a non-negative integer")
POSITIVE_FLOAT = (lambda v: _finite(v) and v > 0, "a positive finite number")
NON_NEGATIVE_FLOAT = (lambda v: _finite(v) and v >= 0, "a non-negative finite number")
BOOLEAN = (lambda v: isinstance(v, bool), "true or false")


def _one_of(*choices: object) -> tuple[Callable[[Any], bool], str]:
    return (lambda v: v in choices, " or ".join(str(c) for c in choices))


def _optional(check: tuple[Callable[[Any], bool], str], null_means: str) -> tuple[Callable[[Any], bool], str]:
    ok, expected = check
    return (lambda v: v is None or ok(v), f"null ({null_means}) or {expected}")


def _value(default: _T, check: tuple[Callable[[Any], bool], str], short: str | None = None) -> _T:
    """A config field: its default, its check (predicate, what a valid value is) and its short name in Python."""
    kwargs: dict[str, Any] = {"default_factory": lambda: list(default)} if isinstance(default, list) else {}
    if not kwargs:
        kwargs["default"] = default
    return field(metadata={"check": check, "short": short}, **kwargs)


# ----------------------------------------------------------------------------------------------------- groups
@dataclass
class EnvConfig:
    """The arena and its task (:func:`~torchrl_cdd.trainers.make_env`; paper "Methods", Table S1)."""

    # Any: a Vocabulary | int | str; OmegaConf's structured configs take no class in a union of primitives
    vocabulary: Any = _value(
        3,
        (lambda v: isinstance(v, Vocabulary) or v in (1, 2, 3, "set1", "set2", "set3"), "1, 2 or 3 (or a Vocabulary)"),
    )
    verbs: list[str | int] | None = _value(
        None, (_verbs, "null or a non-empty list of distinct verbs (" + ", ".join(VERBS) + ")")
    )
    # Any: an ExceptionMap | str | None (OmegaConf takes no class in a union of primitives)
    exceptions: Any = _value(
        "none",
        (
            lambda v: v is None or isinstance(v, ExceptionMap) or v in ("none", "exceptions", "pseudo_exceptions"),
            "none, exceptions or pseudo_exceptions",
        ),
    )
    max_steps: int = _value(30, POSITIVE_INT)
    num_envs: int = _value(1, POSITIVE_INT)
    clip_actions: bool = _value(False, BOOLEAN)


@dataclass
class AgentConfig:
    """Which agent, and its recurrent state size (paper Fig. 2; Supplementary "Experiment 1" for the baseline)."""

    architecture: str = _value("cdd", _one_of(*ARCHITECTURES))
    hidden_size: int | None = _value(None, _optional(POSITIVE_INT, "the architecture's"))
    agent_voice: bool = _value(False, BOOLEAN)
    #: the modality table (:mod:`~torchrl_cdd.modules.modalities`): "paper", or a name registered with
    #: ``register_modalities`` by the script that builds the run
    modalities: str = _value(
        "paper",
        (lambda v: isinstance(v, str) and v in MODALITY_TABLES, "paper or a name given to register_modalities"),
    )


@dataclass
class LossConfig:
    """Free energy, curiosity and SAC (paper Eq. 1-4, Table S9)."""

    curiosity: str = _value("all", _one_of("none", "sensory_motor", "all"))
    dkl_max: float = _value(1.0, POSITIVE_FLOAT)
    gamma: float = _value(0.9, (lambda v: _finite(v) and 0 <= v <= 1, "a number in [0, 1]"))
    tau: float = _value(0.1, (lambda v: _finite(v) and 0 < v <= 1, "a number in (0, 1]"))
    actor_delay: int = _value(2, POSITIVE_INT)
    target_entropy_per_dim: float = _value(-1.5, (_finite, "a finite number"))
    alpha_init: float | None = _value(None, _optional(POSITIVE_FLOAT, "1 / action size"))
    action_prior_coef: float = _value(0.05, NON_NEGATIVE_FLOAT)
    #: SAC steps per update on the one batch's world-model latents (1: the paper's)
    sac_updates: int = _value(1, POSITIVE_INT)
    #: the critics' target: null, the paper's TD(0), or TorchRL's TD(λ) with this λ
    td_lambda: float | None = _value(
        None, (lambda v: v is None or (_finite(v) and 0 < v <= 1), "null (TD(0)) or a number in (0, 1]")
    )


@dataclass
class CollectorConfig:
    updates_per_epoch: int = _value(1, POSITIVE_INT)
    #: ``torch.compile`` the acting policy (TorchRL's ``Collector(compile_policy=...)``), after 10-40 s of
    #: compilation; the same actions within float rounding. On the project's CPU it took 7 % off collection and
    #: nothing off an epoch (docs: Training, Speed)
    compile_policy: bool = _value(False, BOOLEAN)
    #: act with :class:`~torchrl_cdd.modules.LeanActingStep` where one environment trains (the same actions as the
    #: full policy, in a third of its time); false: the full TensorDict policy
    lean_policy: bool = _value(True, BOOLEAN)


@dataclass
class ReplayConfig:
    """The episode replay (paper Supplementary: the last 256 episodes, batches of 32)."""

    capacity: int = _value(256, POSITIVE_INT, short="replay_capacity")
    batch_size: int = _value(32, POSITIVE_INT)
    #: the chance that a sampled episode which completed a learned goal other than its command is replayed as if
    #: commanded that goal (:class:`~torchrl_cdd.trainers.hindsight.FeedbackHindsight`); 0, the paper's, never
    hindsight: float = _value(0.0, (lambda v: _finite(v) and 0 <= v <= 1, "a number in [0, 1]"))


@dataclass
class OptimConfig:
    lr: float = _value(3e-4, POSITIVE_FLOAT)
    #: the entropy temperature's own learning rate (null: ``lr``, the paper's)
    alpha_lr: float | None = _value(None, _optional(POSITIVE_FLOAT, "optim.lr"))
    weight_decay: float = _value(1e-5, NON_NEGATIVE_FLOAT)
    #: the world model's forward pass in ``"fp32"`` (default) or under bf16 autocast (``"bf16"``; its backward
    #: follows; weights, optimisers and the SAC stay fp32)
    precision: str = _value("fp32", _one_of("fp32", "bf16"))


@dataclass
class LoggerConfig:
    backend: str | None = _value(
        "tensorboard", (lambda v: v in ("tensorboard", "csv", "none", None), "tensorboard, csv or none"), short="logger"
    )
    scalar_every: int = _value(10, NON_NEGATIVE_INT)
    strip_every: int = _value(2000, NON_NEGATIVE_INT)
    progress_bar: bool = _value(True, BOOLEAN)


@dataclass
class EvalConfig:
    test_every: int = _value(50, NON_NEGATIVE_INT)
    rolling_window: int = _value(500, POSITIVE_INT)
    sweep_every: int = _value(5000, NON_NEGATIVE_INT)
    #: the unlearned curve: a deterministic sweep of every unlearned goal every this many epochs and at the last
    #: (0: never); where a full sweep is due it covers it
    unlearned_every: int = _value(1000, NON_NEGATIVE_INT)
    sweep_max_goals: int | None = _value(None, _optional(POSITIVE_INT, "all"))


@dataclass
class CheckpointConfig:
    every: int = _value(1000, NON_NEGATIVE_INT, short="checkpoint_every")
    keep_every: int = _value(10_000, NON_NEGATIVE_INT)
    # Any: a str | os.PathLike (OmegaConf takes no os.PathLike in a union of primitives)
    resume: Any = _value(
        "auto",
        (
            lambda v: (
                isinstance(v, os.PathLike) or (isinstance(v, str) and (v in ("auto", "never") or v.endswith(".pt")))
            ),
            "auto, never or a path to a .pt file",
        ),
    )
    overwrite: bool = _value(False, BOOLEAN)
    #: resume a checkpoint written by other code (another package source or torch, torchrl, tensordict version;
    #: :mod:`torchrl_cdd.provenance`): false refuses it, naming what differs
    allow_other_code: bool = _value(False, BOOLEAN)


#: One key per :class:`~torchrl_cdd.fidelity.FidelityFlags` flag: null (the default) keeps the value of the run's
#: ``fidelity`` mode, true or false sets that flag alone (``fidelity=reference fidelity_flags.done_at_time_limit=false``)
FidelityFlagsConfig = dataclasses.make_dataclass(
    "FidelityFlagsConfig",
    [(name, Any, _value(None, _optional(BOOLEAN, "the fidelity mode's"))) for name in FIDELITY_FLAG_NAMES],
    namespace={"__doc__": "Single fidelity flags over the mode's (:mod:`torchrl_cdd.fidelity`, :doc:`/differences`)."},
)
FidelityFlagsConfig.__module__ = __name__

GROUPS: dict[str, type] = {
    "env": EnvConfig,
    "agent": AgentConfig,
    "loss": LossConfig,
    "collector": CollectorConfig,
    "replay": ReplayConfig,
    "optim": OptimConfig,
    "logger": LoggerConfig,
    "eval": EvalConfig,
    "checkpoint": CheckpointConfig,
    "fidelity_flags": FidelityFlagsConfig,
}


def _refuse_unknown(unknown: set[str], known: set[str], *, prefix: str) -> None:
    """A :class:`ConfigError` naming the keys of ``unknown`` (each with ``prefix``), and the closest known key of
    each where one is close."""
    if not unknown:
        return
    names = []
    for key in sorted(unknown):
        close = difflib.get_close_matches(key, sorted(known), n=1)
        names.append(f"{prefix}{key}" + (f" (did you mean {prefix}{close[0]}?)" if close else ""))
    raise ConfigError(f"unknown config key(s) {', '.join(names)}")


@dataclass
class TrainConfig:
    """One training run: the top-level keys and one :mod:`dataclasses` instance per group."""

    epochs: int = _value(60_000, POSITIVE_INT)
    seed: int = _value(0, NON_NEGATIVE_INT)
    fidelity: str = _value("reference", _one_of(*FIDELITY_MODES))
    device: str = _value("cpu", (device_name_is_valid, "'cpu' or 'cuda[:N]'"))
    threads: int | None = _value(1, _optional(POSITIVE_INT, "torch's default"))
    experiment: str = _value("paper", (lambda v: isinstance(v, str) and bool(v), "a non-empty name"))
    preset_name: str = _value("paper", (lambda v: isinstance(v, str) and bool(v), "a non-empty name"))
    env: EnvConfig = field(default_factory=EnvConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    fidelity_flags: FidelityFlagsConfig = field(default_factory=FidelityFlagsConfig)  # type: ignore[valid-type]

    # ------------------------------------------------------------------------------------------ building
    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> TrainConfig:
        """A validated config from nested plain values (a resolved Hydra config's ``OmegaConf.to_container``); a
        missing key keeps its default. A key outside the schema is refused by name (``+epoch=3`` for ``epochs``:
        Hydra's ``+`` adds a key its schema does not hold), except Hydra's own ``hydra`` section."""
        fields = {f.name for f in dataclasses.fields(cls)}
        _refuse_unknown(set(values) - fields - {"hydra"}, fields, prefix="")
        top = {f.name: values[f.name] for f in dataclasses.fields(cls) if f.name not in GROUPS and f.name in values}
        groups = {}
        for name, group in GROUPS.items():
            given = dict(values.get(name) or {})
            known = {f.name for f in dataclasses.fields(group)}
            _refuse_unknown(set(given) - known, known, prefix=f"{name}.")
            groups[name] = group(**given)
        config = cls(**top, **groups)
        config.validate()
        return config

    @classmethod
    def short_names(cls) -> dict[str, tuple[str, ...]]:
        """Each value's short name (as :meth:`replace` takes it) and its path, e.g. ``checkpoint_every`` ->
        ``("checkpoint", "every")``."""
        out: dict[str, tuple[str, ...]] = {}
        for f in dataclasses.fields(cls):
            if f.name in GROUPS:
                for g in dataclasses.fields(GROUPS[f.name]):
                    out[g.metadata.get("short") or g.name] = (f.name, g.name)
            else:
                out[f.name] = (f.name,)
        return out

    def replace(self, **values: object) -> TrainConfig:
        """A validated copy with ``values`` given by their short names (:meth:`short_names`)."""
        names = self.short_names()
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise TypeError(f"unknown setting(s) {', '.join(unknown)}; the settings are {', '.join(sorted(names))}")
        config = dataclasses.replace(self, **{g: dataclasses.replace(getattr(self, g)) for g in GROUPS})
        for name, value in values.items():
            path = names[name]
            owner = config if len(path) == 1 else getattr(config, path[0])
            setattr(owner, path[-1], value)
        config.validate()
        return config

    def to_dict(self) -> dict[str, Any]:
        """Nested plain values (what ``config.yaml`` shows)."""
        return dataclasses.asdict(self)

    def flat(self) -> dict[str, Any]:
        """``{"optim.lr": 3e-4, ...}``: every value by its dotted key (hyperparameters, fingerprints)."""
        return {".".join(path): self.get(path) for path in self.short_names().values()}

    def hparams(self) -> dict[str, Any]:
        """The run's hyperparameters: :meth:`flat`, with the fidelity flags in one entry, ``fidelity_flags``: the
        mode's name, and after it each flag set otherwise than the mode sets it (``"reference;
        done_at_time_limit=false"``), so that TensorBoard's HParams tab has one column for them, not fifteen."""
        flat = {k: v for k, v in self.flat().items() if not k.startswith("fidelity_flags.")}
        mode = fidelity_flags(self.fidelity).as_dict()
        changed = [f"{k}={str(v).lower()}" for k, v in self.flags().as_dict().items() if v != mode[k]]
        return {
            **flat,
            "fidelity_flags": "; ".join([self.fidelity, ", ".join(changed)] if changed else [self.fidelity]),
        }

    def get(self, path: tuple[str, ...]) -> object:
        return getattr(self if len(path) == 1 else getattr(self, path[0]), path[-1])

    def task(self) -> Task:
        """The vocabulary (restricted to ``env.verbs``, if given) and the exception map of ``env``."""
        vocabulary = self.env.vocabulary
        if not isinstance(vocabulary, Vocabulary):
            vocabulary = make_vocabulary(vocabulary)
        if self.env.verbs is not None:
            vocabulary = restrict_verbs(vocabulary, list(self.env.verbs))
        return Task(vocabulary, exception_map(self.env.exceptions))

    def env_kwargs(self) -> dict[str, Any]:
        """:func:`~torchrl_cdd.trainers.make_env`'s keywords (every one but ``split``, ``seed`` and ``device``)."""
        task, env = self.task(), self.env
        return dict(
            vocabulary=task.vocabulary,
            exceptions=task.exceptions,
            max_steps=env.max_steps,
            clip_actions=env.clip_actions,
            fidelity=self.flags(),
            modalities=self.modality_table(),
        )

    def modality_table(self) -> ModalityTable:
        """The run's modality table (``agent.modalities``)."""
        return modality_table(self.agent.modalities)

    def flag_overrides(self) -> dict[str, bool]:
        """The ``fidelity_flags`` keys set to true or false (the flags that differ from the mode's choice)."""
        given = dataclasses.asdict(self.fidelity_flags)
        return {name: value for name, value in given.items() if value is not None}

    def flags(self) -> FidelityFlags:
        """The run's :class:`~torchrl_cdd.fidelity.FidelityFlags`: the ``fidelity`` mode's, with the
        ``fidelity_flags`` keys that are set."""
        return fidelity_flags(self.fidelity, **self.flag_overrides())

    @staticmethod
    def fingerprint_names() -> dict[str, str]:
        """The config key of each :meth:`fingerprint` entry, for messages (``{"lr": "optim.lr", ...}``)."""
        names = {key.split(".")[-1]: key for key in RESUME_FIXED}
        names.update(
            vocabulary="env.vocabulary",
            exceptions="env.exceptions",
            hidden_size="agent.hidden_size",
            verbs="env.verbs",
            replay_capacity="replay.capacity",
            fidelity_flags="fidelity_flags",
            modality_digest="agent.modalities (the registered table's contents)",
        )
        return names

    def fingerprint(self, *, hidden_size: int) -> dict[str, Any]:
        """What a checkpoint records and a resume must match: :data:`RESUME_FIXED` by their last names, the
        task by name, the replay capacity and the recurrent state size."""
        task = self.task()
        out = {key.split(".")[-1]: self.get(tuple(key.split("."))) for key in RESUME_FIXED}
        out.update(
            vocabulary=task.vocabulary.name,
            exceptions=task.exceptions.name,
            hidden_size=hidden_size,
            verbs=None if self.env.verbs is None else sorted(str(v) for v in self.env.verbs),
            replay_capacity=self.replay.capacity,
            fidelity_flags=self.flag_overrides(),
            modality_digest=table_digest(self.modality_table()),
        )
        return out

    # ------------------------------------------------------------------------------------------ checking
    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid key; then the checks that span keys."""
        for path in self.short_names().values():
            owner = self if len(path) == 1 else getattr(self, path[0])
            ok, expected = next(f for f in dataclasses.fields(owner) if f.name == path[-1]).metadata["check"]
            value = self.get(path)
            if not ok(value):
                raise ConfigError(f"config value {'.'.join(path)}={value!r} is invalid: expected {expected}")
        if self.replay.batch_size > self.replay.capacity:
            raise ConfigError(
                f"config value replay.batch_size={self.replay.batch_size} is invalid: batch_size="
                f"{self.replay.batch_size} exceeds replay_capacity={self.replay.capacity} (a batch samples distinct "
                "episodes)"
            )
        voices = {m.name for m in self.modality_table() if m.kind == "voice"}
        if not {COMMAND, FEEDBACK} <= voices:
            raise ConfigError(
                f"config value agent.modalities={self.agent.modalities!r} is invalid: a training run's table holds the "
                "command and the feedback voice (the episodes' goals are read from the command, the hindsight and the "
                "rules' feedback from the feedback)"
            )
        if self.agent.architecture != "cdd" and self.agent.modalities != "paper":
            raise ConfigError(
                f"config value agent.modalities={self.agent.modalities!r} is invalid: the {self.agent.architecture} "
                "baseline is built on the paper's modalities (agent.modalities=paper)"
            )
        every, keep = self.checkpoint.every, self.checkpoint.keep_every
        if keep and every and keep % every:
            raise ConfigError(
                f"config value checkpoint.keep_every={keep} is invalid: keep_every={keep} must be a multiple of "
                f"checkpoint_every={every} (the kept checkpoints are copies of the periodic ones)"
            )
        if self.replay.hindsight > 0 and exception_map(self.env.exceptions).goals:
            raise ConfigError(
                f"config value replay.hindsight={self.replay.hindsight!r} is invalid: hindsight relabelling needs "
                f"env.exceptions=none (got {self.env.exceptions!r}; with exceptions the feedback voice depends on the "
                "command)"
            )
        if self.agent.architecture == "sac_gru":
            if self.loss.curiosity != "none":
                raise ConfigError(
                    f"config value loss.curiosity={self.loss.curiosity!r} is invalid: architecture 'sac_gru' has no "
                    "world model and no curiosity: pass curiosity='none' (loss.curiosity=none; preset=baseline_sac_gru "
                    "sets it)"
                )
            if self.agent.agent_voice:
                raise ConfigError(
                    "config value agent.agent_voice=True is invalid: architecture 'sac_gru' has no agent voice"
                )
