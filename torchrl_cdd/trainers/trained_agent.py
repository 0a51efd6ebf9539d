"""Load a trained agent from a training run's checkpoint: for the analyses that run the model (PCA data, planning) and
for watching it (``python -m torchrl_cdd.play``).

A checkpoint of :class:`~torchrl_cdd.trainers.CDDTrainingRun` (``run_dir/checkpoints/last.pt`` or
``epoch_<N>.pt``, see :mod:`torchrl_cdd.trainers.checkpoint`), and the compact ``run_dir/weights.pt`` a complete run
writes (:mod:`~torchrl_cdd.trainers.weights`, the shipped robot's form: :mod:`torchrl_cdd.pretrained`), hold:

* ``fingerprint``: the run's settings; :func:`load_agent` reads ``hidden_size``, ``agent_voice`` and the fidelity
  (``fidelity`` and the ``fidelity_flags`` set over it) to rebuild the agent with
  :func:`~torchrl_cdd.trainers.make_agent`, and ``vocabulary``, ``exceptions``, ``max_steps``, the fidelity and
  ``clip_actions`` to rebuild its environment with :func:`~torchrl_cdd.trainers.make_env` (so an ``improved`` run
  plays with its own tanh distribution, camera and depth);
* ``state["world_model"]``: the world model's ``state_dict`` (encoders, VRNN, decoders);
* ``state["sac"]``: the SAC loss's ``state_dict``; the actor's weights are its ``actor_network_params.*`` entries
  (TorchRL's :class:`~torchrl.objectives.SACLoss` keeps the actor's parameters under that name).

Only what acting needs is restored (no critics, optimisers or replay buffer). Every mismatch raises
:class:`~torchrl_cdd.trainers.CheckpointError` with a message that names the problem: a missing, truncated or
foreign file, a checkpoint of another architecture (the SAC-GRU baseline has no world model), a
fingerprint without the agent's settings, or weights whose names or shapes do not fit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from torchrl_cdd.devices import parse_device
from torchrl_cdd.envs.cdd_env import CDDEnv
from torchrl_cdd.fidelity import FidelityFlags, fidelity_flags
from torchrl_cdd.language import ExceptionMap, LanguageError, Split, Task, Vocabulary, exception_map, vocabulary
from torchrl_cdd.modules import CDDAgent, CDDWorldModel
from torchrl_cdd.modules.modalities import ModalityTable, modality_table, table_digest
from torchrl_cdd.trainers.builders import make_agent, make_env
from torchrl_cdd.trainers.checkpoint import FORMAT, CheckpointError, load_checkpoint
from torchrl_cdd.trainers.evaluation import Evaluator, split_env_seed
from torchrl_cdd.trainers.weights import WEIGHTS_FORMAT

__all__ = ["LoadedAgent", "load_agent", "resolve_checkpoint", "actor_state_dict", "ACTOR_PREFIX"]

#: Where the SAC loss's state_dict keeps the actor's parameters (TorchRL ``SACLoss.actor_network_params``).
ACTOR_PREFIX = "actor_network_params."


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint or weights file, or a run directory: its ``checkpoints/last.pt``, or its ``weights.pt`` where
    the training checkpoints were removed."""
    p = Path(path)
    if p.is_dir():
        for candidate in (p / "checkpoints" / "last.pt", p / "weights.pt"):
            if candidate.is_file():
                return candidate
        raise CheckpointError(f"{str(p)!r} is a directory without checkpoints/last.pt or weights.pt")
    return p


def actor_state_dict(sac_state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The actor's ``state_dict`` out of the SAC loss's (its ``actor_network_params.*`` entries, prefix removed)."""
    out = {k[len(ACTOR_PREFIX) :]: v for k, v in sac_state.items() if k.startswith(ACTOR_PREFIX)}
    if not out:
        raise CheckpointError(f"the SAC state holds no actor parameters (no key starts with {ACTOR_PREFIX!r})")
    return out


def _load_weights(module: nn.Module, state: object, what: str, path: Path) -> None:
    if not isinstance(state, Mapping):
        raise CheckpointError(f"checkpoint {str(path)!r}: the {what} state is a {type(state).__name__}, not a dict")
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as err:  # missing / unexpected keys, or shape mismatches
        raise CheckpointError(
            f"checkpoint {str(path)!r}: the {what} weights do not fit the agent rebuilt from its fingerprint: {err}"
        ) from err


@dataclass
class LoadedAgent:
    """A trained agent and the settings of the run it came from.

    Attributes:
        agent: world model, actor, critic template (untrained: critics are not restored) and the acting policy,
            in eval mode.
        epoch: the training epoch the checkpoint was written at.
        fingerprint: the run's settings (see :class:`~torchrl_cdd.trainers.CDDTrainingRun`).
        vocabulary, exceptions, max_steps: the run's task.
        path: the checkpoint file.
        fidelity: the run's fidelity flags (its agent and arena are rebuilt with them).
    """

    agent: CDDAgent
    epoch: int
    fingerprint: dict[str, Any]
    vocabulary: Vocabulary
    exceptions: ExceptionMap
    max_steps: int
    path: Path
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    fidelity: FidelityFlags = field(default_factory=fidelity_flags)

    @property
    def world_model(self) -> CDDWorldModel:
        return self.agent.world_model

    @property
    def actor(self) -> nn.Module:
        return self.agent.actor

    @property
    def policy(self) -> nn.Module:
        return self.agent.policy

    def make_env(self, *, split: Split = "all", seed: int | None = None, max_steps: int | None = None) -> CDDEnv:
        """A :class:`~torchrl_cdd.envs.CDDEnv` with the run's vocabulary, exceptions, fidelity and action settings.

        ``split="all"`` (default) draws a sampled goal, and a reset goal's distractor, from every goal of the
        vocabulary (train and test), so the distractor is any other object of the goal's verb.
        """
        return make_env(
            vocabulary=self.vocabulary,
            split=split,
            exceptions=self.exceptions,
            max_steps=self.max_steps if max_steps is None else max_steps,
            seed=seed,
            clip_actions=bool(self.fingerprint.get("clip_actions", False)),
            fidelity=self.fidelity,
            device=self.device,
            modalities=self.world_model.modality_table,
        )

    @property
    def seed(self) -> int:
        """The seed of the run the weights came from (its fingerprint's; 0 where it records none)."""
        return int(self.fingerprint.get("seed", 0))

    def evaluator(self, *, seed: int | None = None) -> Evaluator:
        """The run's own evaluation (:func:`~torchrl_cdd.trainers.assembly.make_evaluator`'s environments and
        seeds, for ``seed``, by default the run's): its ``sweep(self.epoch, ...)`` plays the goals the run swept at
        the checkpoint's epoch, in the same arenas, and gives the same outcomes on the same machine."""
        seed = self.seed if seed is None else seed
        return Evaluator(
            lambda split: self.make_env(split=split, seed=split_env_seed(seed, split)),
            self.policy,
            vocabulary=self.vocabulary,
            is_exception=self.exceptions.is_exception,
            max_steps=self.max_steps,
            seed=seed,
        )


def load_agent(
    path: str | Path,
    *,
    device: torch.device | str = "cpu",
    vocabulary_override: Vocabulary | None = None,
) -> LoadedAgent:
    """Rebuild the agent of a training run and load its trained weights (world model and actor).

    Args:
        path: a training checkpoint, a compact weights file (:mod:`~torchrl_cdd.trainers.weights`, e.g. the
            shipped robot's, :mod:`torchrl_cdd.pretrained`), or a run directory (:func:`resolve_checkpoint`).
        device: where the agent lives.
        vocabulary_override: the run's vocabulary, needed only for a custom vocabulary (the fingerprint holds the
            vocabulary's name, which rebuilds the paper's sets 1-3).

    Raises:
        torchrl_cdd.trainers.CheckpointError: the file is missing, corrupt or not a torchrl-cdd checkpoint; its fingerprint lacks the
            agent's settings; or its weights do not fit the rebuilt agent.
        ValueError: ``device`` is not 'cpu', 'cuda' or 'cuda:N', or names a CUDA device this machine lacks.
    """
    device = parse_device(device)
    ckpt = resolve_checkpoint(path)
    payload = load_checkpoint(ckpt, formats=(FORMAT, WEIGHTS_FORMAT))
    fingerprint = dict(payload["fingerprint"])
    state = payload["state"]
    if not isinstance(state, Mapping):
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: its state is a {type(state).__name__}, not a dict")
    hidden_size, agent_voice = _agent_settings(fingerprint, state, ckpt)
    task = _task(fingerprint, ckpt, vocabulary_override)
    fidelity = _fidelity(fingerprint, ckpt)
    agent = make_agent(
        hidden_size=hidden_size,
        agent_voice=agent_voice,
        fidelity=fidelity,
        device="cpu",
        modalities=_modalities(fingerprint, ckpt),
    )
    _load_weights(agent.world_model, state["world_model"], "world model", ckpt)
    _load_weights(agent.actor, actor_state_dict(state["sac"]), "actor", ckpt)
    agent.to(device)
    agent.world_model.eval()
    agent.policy.eval()
    return LoadedAgent(
        agent=agent,
        epoch=int(payload["epoch"]),
        fingerprint=fingerprint,
        vocabulary=task.vocabulary,
        exceptions=task.exceptions,
        max_steps=int(fingerprint.get("max_steps", 30)),
        path=ckpt,
        device=device,
        fidelity=fidelity,
    )


def _agent_settings(fingerprint: Mapping[str, Any], state: Mapping[str, Any], ckpt: Path) -> tuple[int, bool]:
    """The agent's ``hidden_size`` and ``agent_voice`` from the fingerprint, once the checkpoint is known to be of
    the paper's agent and to hold its world model's and SAC loss's states."""
    architecture = fingerprint.get("architecture", "cdd")
    if architecture != "cdd":
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r} is of a {architecture!r} agent; loading it needs the paper's agent ('cdd'), "
            "whose world model has command latents and decoders"
        )
    missing = [k for k in ("hidden_size", "agent_voice") if k not in fingerprint]
    if missing:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: the fingerprint lacks {missing}, needed to rebuild the agent")
    for k in ("world_model", "sac"):
        if k not in state:
            raise CheckpointError(f"checkpoint {str(ckpt)!r} holds no {k!r} state")
    hidden_size = fingerprint["hidden_size"]
    if isinstance(hidden_size, bool) or not isinstance(hidden_size, int) or hidden_size < 1:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: bad hidden_size {hidden_size!r} in the fingerprint")
    return hidden_size, bool(fingerprint["agent_voice"])


def _modalities(fingerprint: Mapping[str, Any], ckpt: Path) -> ModalityTable:
    """The run's modality table, by the name its fingerprint records (``"paper"`` where it records none)."""
    name = fingerprint.get("modalities", "paper")
    try:
        table = modality_table(name)
    except KeyError as err:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: {err.args[0]}") from None
    recorded = fingerprint.get("modality_digest")
    if recorded is not None and recorded != table_digest(table):
        raise CheckpointError(
            f"checkpoint {str(ckpt)!r}: the modality table registered as {name!r} is not the one the run trained on "
            f"(its digest {table_digest(table)}, the run's {recorded}); register the run's table under that name"
        )
    return table


def _task(fingerprint: Mapping[str, Any], ckpt: Path, vocabulary_override: Vocabulary | None) -> Task:
    """The run's :class:`~torchrl_cdd.language.Task`: its vocabulary (its name in the fingerprint, or the override)
    and exception map."""
    if vocabulary_override is not None:
        vocab = vocabulary_override
    else:
        try:
            vocab = vocabulary(fingerprint.get("vocabulary", 3))
        except LanguageError as err:
            raise CheckpointError(
                f"checkpoint {str(ckpt)!r}: vocabulary {fingerprint.get('vocabulary')!r} is not one of the paper's "
                "sets; pass the run's Vocabulary as vocabulary_override"
            ) from err
    try:
        return Task(vocab, exception_map(fingerprint.get("exceptions", "none")))
    except LanguageError as err:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: {err}") from err


def _fidelity(fingerprint: Mapping[str, Any], ckpt: Path) -> FidelityFlags:
    """The run's fidelity flags: its mode (``reference`` in checkpoints from before the improved mode) with the
    single flags it set (``fidelity_flags``; older checkpoints recorded the control feedback as
    ``reference_control_feedback``)."""
    overrides = dict(fingerprint.get("fidelity_flags") or {})
    legacy_feedback = fingerprint.get("reference_control_feedback")
    if legacy_feedback is not None:
        overrides.setdefault("silent_control_feedback", bool(legacy_feedback))
    try:
        return fidelity_flags(fingerprint.get("fidelity", "reference"), **overrides)
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {str(ckpt)!r}: the fingerprint's fidelity is invalid: {err}") from err
