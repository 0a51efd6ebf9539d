"""The modality table: each of the agent's modalities declared once (paper Tables S2-S7 and S9, Eq. 1 and Eq. 3).

A :class:`Modality` holds everything the package needs to know about one modality:

* **the observation**: its key, its kind (``"sense"``, float32 features, or ``"voice"``, int64 token ids), its
  shape, its bounds, and how the episode engine reads it (``read``);
* **the world model's part**: the encoder e_m and its size, the latent z_m and its size, whether its prior is
  learned, p(z_m | h_{t-1}, a_{t-1}), or fixed at N(0, I) with a posterior that sees the encoding alone (the
  command's), and the decoder;
* **the free energy's weights** (Eq. 1): the complexity weight β_m, the accuracy weight υ_m and the likelihood;
* **the curiosity's weight** η_m in each of the paper's conditions (Table S9); its KL, the curiosity's input, is
  ``("next", "kl", name)`` (:attr:`Modality.curiosity_key`).

:data:`PAPER_MODALITIES` is the paper's five: vision, touch, proprioception, the command voice and the feedback
voice, in the order the reference builds and concatenates them (reference_code.rst §3). The environment's specs
(:class:`~torchrl_cdd.envs.CDDEnv`), the gymnasium spaces, the world model (encoders, VRNN, decoders), both acting
policies, the free energy, the curiosity (η and the KL keys) and the update's input check all iterate a table. What
still names a modality is about that modality: a training run reads each episode's goal from the command voice and
relabels the feedback voice (hindsight), so its table holds both (``TrainConfig`` checks); the SAC-GRU baseline and
the analyses are built on the paper's table. Sizes may name a field of :class:`~torchrl_cdd.modules.sizes.WorldModelSizes` (``"touch_embedding"``), so
that the sizes stay one dataclass, or be given as numbers.

Adding a modality (``docs/architecture.rst``, "Adding a modality"): declare one and pass the extended table as
``modalities=`` to :func:`~torchrl_cdd.trainers.make_env` and :func:`~torchrl_cdd.trainers.make_agent`;
:func:`~torchrl_cdd.trainers.make_losses` reads it from the agent's world model::

    >>> def read_heading(source):
    ...     return [source.arena.proprioception()[0]]
    >>> heading = Modality(
    ...     "heading", kind="sense", shape=(1,), embedding=2, latent=2, read=read_heading,
    ...     make_encoder=vector_encoder, make_decoder=vector_decoder, likelihood="mse",
    ...     beta=0.1, upsilon=0.3, eta={"none": 0.0, "sensory_motor": 1.0, "all": 1.0}, bounds=None)
    >>> [m.name for m in PAPER_MODALITIES + (heading,)][-1]
    'heading'
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike
from torch import nn

from torchrl_cdd import keys
from torchrl_cdd.language import VOICE_LENGTH
from torchrl_cdd.modules.decoders import (
    ProprioceptionDecoder,
    TouchDecoder,
    VectorDecoder,
    VisionDecoder,
    VoiceDecoder,
)
from torchrl_cdd.modules.encoders import (
    DROPOUT,
    ProprioceptionEncoder,
    TouchEncoder,
    VectorEncoder,
    VisionEncoder,
    VoiceEncoder,
)
from torchrl_cdd.modules.sizes import WorldModelSizes

__all__ = [
    "Modality",
    "ModalityTable",
    "ObservationSource",
    "Likelihood",
    "CURIOSITY_CONDITIONS",
    "PAPER_MODALITIES",
    "check_modalities",
    "table_digest",
    "Weights",
    "modality_names",
    "eta_presets",
    "condition_eta",
    "make_observation_encoders",
    "make_observation_decoders",
    "MODALITY_TABLES",
    "register_modalities",
    "modality_table",
    "vector_encoder",
    "vector_decoder",
    "voice_encoder",
    "voice_decoder",
]

Likelihood = Literal["bernoulli", "mse", "categorical"]
#: The paper's curiosity conditions (Table S9), each of which a modality gives its η in.
CURIOSITY_CONDITIONS: tuple[str, ...] = ("none", "sensory_motor", "all")


class Sensors(Protocol):
    """The arena's sensors the paper's modalities read (:class:`~torchrl_cdd.envs.arena.Arena`; a modality of
    one's own may read any of the arena's methods, e.g. ``robot_pose``)."""

    def vision(self) -> np.ndarray: ...

    def touch(self) -> np.ndarray: ...

    def proprioception(self) -> np.ndarray: ...


class ObservationSource(Protocol):
    """What :attr:`Modality.read` reads o_t from: the episode engine, :class:`~torchrl_cdd.envs.core.CDDCore`."""

    @property
    def arena(self) -> Sensors: ...

    @property
    def commanded_tokens(self) -> Sequence[int]: ...

    @property
    def feedback(self) -> Sequence[int]: ...


#: ``make_encoder(modality, sizes, dropout)``: the modality's encoder, ``[*batch, *shape] -> [*batch, e_m]``.
EncoderFactory = Callable[["Modality", WorldModelSizes, float], nn.Module]
#: ``make_decoder(modality, sizes, in_features, dropout)``: ``[*batch, in_features] -> [*batch, *shape]`` (a voice:
#: logits ``[*batch, 3, 18]``).
DecoderFactory = Callable[["Modality", WorldModelSizes, int, float], nn.Module]
#: A size: a number (a shape for :attr:`Modality.shape`) or the name of the field of
#: :class:`~torchrl_cdd.modules.sizes.WorldModelSizes` that holds it.
Size = int | str | tuple[int, ...]


def _resolve(value: Size, sizes: WorldModelSizes) -> int | tuple[int, ...]:
    return getattr(sizes, value) if isinstance(value, str) else value


@dataclass(frozen=True)
class Modality:
    """One modality of the agent (the module docstring lists what each field is for).

    Attributes:
        name: its key in every tensordict: the observation ``name`` and ``("next", name)``, ``("embedding", name)``,
            ``("posterior", name, ...)``, ``("kl", name)``, ``("prediction", name)`` (docs/keys.rst).
        kind: ``"sense"`` (float32 features) or ``"voice"`` (int64 token ids, ``(3,)``).
        shape: the observation's shape (a voice's is ``(3,)``), or the :class:`WorldModelSizes` field that holds it.
        embedding: e_m, the encoder's output size (or its field).
        latent: d_m, the latent's size (or its field).
        read: o_t from the episode engine (:class:`ObservationSource`); an array of ``shape``.
        make_encoder, make_decoder: the networks (:data:`EncoderFactory`, :data:`DecoderFactory`).
        likelihood: the accuracy's NLL (Eq. 1): ``"bernoulli"``, ``"mse"`` or ``"categorical"`` (a voice).
        beta: the complexity weight β_m (Eq. 1).
        upsilon: the accuracy weight υ_m (Eq. 1).
        eta: η_m in each curiosity condition of :data:`CURIOSITY_CONDITIONS` (Eq. 3, Table S9).
        prior: ``"learned"``, p(z_m | h_{t-1}, enc(a_{t-1})) with q(z_m | h_{t-1}, enc(a_{t-1}), e_m), or
            ``"standard_normal"``: p = N(0, I) and q(z_m | e_m) (the command's, a "PB-like" vector).
        bounds: a sense's (low, high) in the env's spec and the gymnasium space; ``None``: unbounded.
    """

    name: str
    kind: Literal["sense", "voice"]
    shape: Size
    embedding: Size
    latent: Size
    read: Callable[[ObservationSource], ArrayLike]
    make_encoder: EncoderFactory
    make_decoder: DecoderFactory
    likelihood: Likelihood
    beta: float
    upsilon: float
    eta: Mapping[str, float]
    prior: Literal["learned", "standard_normal"] = "learned"
    bounds: tuple[float, float] | None = (0.0, 1.0)

    def __post_init__(self) -> None:
        owner = f"Modality {self.name!r}"
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"Modality: name must be an identifier (a key and an attribute), got {self.name!r}")
        if self.name in keys.RESERVED_NAMES:
            raise ValueError(f"Modality: {self.name!r} is a reserved key (keys.RESERVED_NAMES); choose another name")
        if self.kind not in ("sense", "voice"):
            raise ValueError(f"{owner}: kind must be 'sense' or 'voice', got {self.kind!r}")
        if self.kind == "voice" and self.shape != (VOICE_LENGTH,):
            raise ValueError(
                f"{owner}: a voice is {VOICE_LENGTH} token ids, shape ({VOICE_LENGTH},); got {self.shape!r}"
            )
        if self.prior not in ("learned", "standard_normal"):
            raise ValueError(f"{owner}: prior must be 'learned' or 'standard_normal', got {self.prior!r}")
        if self.likelihood not in ("bernoulli", "mse", "categorical"):
            raise ValueError(f"{owner}: unknown likelihood {self.likelihood!r}")
        if (self.likelihood == "categorical") != (self.kind == "voice"):
            raise ValueError(f"{owner}: a voice, and only a voice, has the categorical likelihood")
        for what, value in (("beta", self.beta), ("upsilon", self.upsilon)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < math.inf:
                raise ValueError(f"{owner}: {what} must be a finite number >= 0, got {value!r}")
        missing = [c for c in CURIOSITY_CONDITIONS if c not in self.eta]
        if missing:
            raise ValueError(f"{owner}: eta has no weight for the curiosity condition(s) {missing}")
        for condition, weight in self.eta.items():
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not 0.0 <= weight < math.inf:
                raise ValueError(f"{owner}: eta[{condition!r}] must be a finite number >= 0, got {weight!r}")
        if self.bounds is not None and not (len(self.bounds) == 2 and self.bounds[0] < self.bounds[1]):
            raise ValueError(f"{owner}: bounds must be (low, high) with low < high, or None; got {self.bounds!r}")
        object.__setattr__(self, "eta", Weights(self.eta))  # read-only: a change would bypass the digest

    # ------------------------------------------------------------------------------------------------ sizes
    def observation_shape(self, sizes: WorldModelSizes = WorldModelSizes()) -> tuple[int, ...]:
        """The observation's shape with ``sizes``."""
        if self.kind == "voice":
            return (VOICE_LENGTH,)
        shape = _resolve(self.shape, sizes)
        return (shape,) if isinstance(shape, int) else tuple(shape)

    def embedding_size(self, sizes: WorldModelSizes = WorldModelSizes()) -> int:
        """e_m with ``sizes``."""
        return int(_resolve(self.embedding, sizes))

    def latent_size(self, sizes: WorldModelSizes = WorldModelSizes()) -> int:
        """d_m with ``sizes``."""
        return int(_resolve(self.latent, sizes))

    @property
    def dtype_kind(self) -> Literal["float", "int"]:
        """``"float"`` for a sense, ``"int"`` (token ids) for a voice."""
        return "float" if self.kind == "sense" else "int"

    @property
    def curiosity_key(self) -> tuple[str, str, str]:
        """Where the curiosity reads this modality's KL of step t + 1: ``("next", "kl", name)`` (Eq. 3)."""
        return ("next", *keys.kl(self.name))

    def observe(self, source: ObservationSource) -> np.ndarray:
        """o_t as the environment emits it: float32 (a sense) or int64 (a voice)."""
        return np.asarray(self.read(source), dtype=np.float32 if self.kind == "sense" else np.int64)


class Weights(Mapping[str, float]):
    """A read-only mapping of names to weights (a modality's η per condition): hashable and picklable."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[str, float]) -> None:
        self._items = {str(k): float(v) for k, v in items.items()}

    def __getitem__(self, key: str) -> float:
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(tuple(self._items.items()))

    def __repr__(self) -> str:
        return repr(self._items)

    def __getstate__(self) -> dict[str, float]:
        return self._items

    def __setstate__(self, state: dict[str, float]) -> None:
        self._items = dict(state)


#: A modality table: the modalities in the order the world model builds and concatenates them.
ModalityTable = tuple[Modality, ...]


def check_modalities(modalities: Sequence[Modality]) -> ModalityTable:
    """``modalities`` as a table, or a :class:`ValueError` naming what is wrong: not a :class:`Modality`, a name
    used twice, or no modality with a learned prior (the GRU core would see only fixed-prior latents)."""
    table = tuple(modalities)
    for m in table:
        if not isinstance(m, Modality):
            raise ValueError(f"a modality table holds Modality declarations, got {m!r}")
    names = [m.name for m in table]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"a modality table names each modality once; {repeated} appear more than once")
    if not any(m.prior == "learned" for m in table):
        raise ValueError("a modality table needs at least one modality with a learned prior")
    return table


def table_digest(modalities: Sequence[Modality]) -> str:
    """A short digest of what a table declares, in order: each modality's name, kind, shape, sizes (as declared),
    prior, likelihood, weights and bounds; not its functions, whose names a refactoring may change. A checkpoint
    records it, so that a resume or a load on a table that differs under the same name is refused."""
    parts = []
    for m in modalities:
        fields = []
        for f in dataclasses.fields(m):
            value = getattr(m, f.name)
            if not callable(value):
                fields.append(f"{f.name}={dict(value) if isinstance(value, Weights) else value!r}")
        parts.append(";".join(fields))
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:16]


def modality_names(modalities: Iterable[Modality]) -> tuple[str, ...]:
    """The table's names, in its order."""
    return tuple(m.name for m in modalities)


def eta_presets(modalities: Sequence[Modality]) -> dict[str, dict[str, float]]:
    """η per modality for each curiosity condition (Table S9), as :class:`~torchrl_cdd.losses.KLCuriosity` takes
    it: ``{"none": {...}, "sensory_motor": {...}, "all": {...}}``."""
    return {c: {m.name: m.eta[c] for m in modalities} for c in CURIOSITY_CONDITIONS}


def condition_eta(modalities: Sequence[Modality], condition: str) -> dict[str, float]:
    """η per modality in one curiosity condition (Table S9), or a :class:`ValueError` naming the known ones."""
    if condition not in CURIOSITY_CONDITIONS:
        raise ValueError(f"Unknown curiosity condition {condition!r}; expected one of {sorted(CURIOSITY_CONDITIONS)}.")
    return eta_presets(modalities)[condition]


# ================================================================================================== factories
def vector_encoder(modality: Modality, sizes: WorldModelSizes, dropout: float) -> nn.Module:
    """Linear → BatchNorm1d → PReLU on a flat sense (touch's and proprioception's form, Tables S4/S5)."""
    (features,) = modality.observation_shape(sizes)
    return VectorEncoder(in_features=features, out_features=modality.embedding_size(sizes), name=modality.name)


def vector_decoder(modality: Modality, sizes: WorldModelSizes, in_features: int, dropout: float) -> nn.Module:
    """Linear → (tanh + 1) / 2 (touch's and proprioception's form, Tables S4/S5)."""
    (features,) = modality.observation_shape(sizes)
    return VectorDecoder(in_features=in_features, out_features=features)


def _vision_encoder(modality: Modality, sizes: WorldModelSizes, dropout: float) -> nn.Module:
    return VisionEncoder(
        image_shape=modality.observation_shape(sizes), out_features=modality.embedding_size(sizes), dropout=dropout
    )


def _vision_decoder(modality: Modality, sizes: WorldModelSizes, in_features: int, dropout: float) -> nn.Module:
    return VisionDecoder(
        in_features=in_features,
        image_shape=modality.observation_shape(sizes),
        channels=sizes.vision_decoder_channels,
        dropout=dropout,
    )


def _touch_encoder(modality: Modality, sizes: WorldModelSizes, dropout: float) -> nn.Module:
    (features,) = modality.observation_shape(sizes)
    return TouchEncoder(in_features=features, out_features=modality.embedding_size(sizes))


def _touch_decoder(modality: Modality, sizes: WorldModelSizes, in_features: int, dropout: float) -> nn.Module:
    return TouchDecoder(in_features=in_features, out_features=modality.observation_shape(sizes)[0])


def _proprioception_encoder(modality: Modality, sizes: WorldModelSizes, dropout: float) -> nn.Module:
    (features,) = modality.observation_shape(sizes)
    return ProprioceptionEncoder(in_features=features, out_features=modality.embedding_size(sizes))


def _proprioception_decoder(modality: Modality, sizes: WorldModelSizes, in_features: int, dropout: float) -> nn.Module:
    return ProprioceptionDecoder(in_features=in_features, out_features=modality.observation_shape(sizes)[0])


def voice_encoder(modality: Modality, sizes: WorldModelSizes, dropout: float) -> nn.Module:
    """The voices' encoder (Table S7): a GRU over the token ids."""
    return VoiceEncoder(
        embedding_dim=sizes.token_embedding,
        hidden_size=sizes.voice_hidden,
        out_features=modality.embedding_size(sizes),
        dropout=dropout,
        name=modality.name,
    )


def voice_decoder(modality: Modality, sizes: WorldModelSizes, in_features: int, dropout: float) -> nn.Module:
    """The voices' decoder (Table S7): logits over the vocabulary per token."""
    return VoiceDecoder(in_features=in_features, hidden_size=sizes.voice_hidden, dropout=dropout)


# ================================================================================================== the paper's
def _read_vision(source: ObservationSource) -> ArrayLike:
    return source.arena.vision()


def _read_touch(source: ObservationSource) -> ArrayLike:
    return source.arena.touch()


def _read_proprioception(source: ObservationSource) -> ArrayLike:
    return source.arena.proprioception()


def _read_command(source: ObservationSource) -> ArrayLike:
    return source.commanded_tokens


def _read_feedback(source: ObservationSource) -> ArrayLike:
    return source.feedback


#: The paper's five modalities (Tables S2-S7; β, υ: reference_code.rst §4.2; η: Table S9, reference_code.rst §4.3),
#: in the reference's order. Proprioception is not bounded: its joints are normalised by their limits but not
#: clipped (reference_code.rst §1.9).
PAPER_MODALITIES: ModalityTable = (
    Modality(
        keys.VISION,
        kind="sense",
        shape="vision_shape",
        embedding="vision_embedding",
        latent="vision_latent",
        read=_read_vision,
        make_encoder=_vision_encoder,
        make_decoder=_vision_decoder,
        likelihood="bernoulli",
        beta=0.03,
        upsilon=5.0,
        eta={"none": 0.0, "sensory_motor": 0.03, "all": 0.03},
    ),
    Modality(
        keys.TOUCH,
        kind="sense",
        shape="touch_size",
        embedding="touch_embedding",
        latent="touch_latent",
        read=_read_touch,
        make_encoder=_touch_encoder,
        make_decoder=_touch_decoder,
        likelihood="mse",
        beta=0.1,
        upsilon=0.3,
        eta={"none": 0.0, "sensory_motor": 1.0, "all": 1.0},
    ),
    Modality(
        keys.PROPRIOCEPTION,
        kind="sense",
        shape="proprioception_size",
        embedding="proprioception_embedding",
        latent="proprioception_latent",
        read=_read_proprioception,
        make_encoder=_proprioception_encoder,
        make_decoder=_proprioception_decoder,
        likelihood="mse",
        beta=1.0,
        upsilon=0.01,
        eta={"none": 0.0, "sensory_motor": 1.0, "all": 1.0},
        bounds=None,
    ),
    Modality(
        keys.COMMAND,
        kind="voice",
        shape=(VOICE_LENGTH,),
        embedding="voice_embedding",
        latent="command_latent",
        read=_read_command,
        make_encoder=voice_encoder,
        make_decoder=voice_decoder,
        likelihood="categorical",
        beta=0.1,
        upsilon=3.0,
        # its KL is a complexity term of the free energy only: no curiosity in any condition
        eta={"none": 0.0, "sensory_motor": 0.0, "all": 0.0},
        prior="standard_normal",
    ),
    Modality(
        keys.FEEDBACK,
        kind="voice",
        shape=(VOICE_LENGTH,),
        embedding="voice_embedding",
        latent="feedback_latent",
        read=_read_feedback,
        make_encoder=voice_encoder,
        make_decoder=voice_decoder,
        likelihood="categorical",
        beta=0.03,
        upsilon=3.0,
        eta={"none": 0.0, "sensory_motor": 0.0, "all": 0.3},
    ),
)


def make_observation_encoders(
    sizes: WorldModelSizes = WorldModelSizes(),
    *,
    dropout: float = DROPOUT,
    modalities: Sequence[Modality] = PAPER_MODALITIES,
) -> nn.ModuleDict:
    """One encoder per modality of the table (the paper's, Tables S2-S7, by default), keyed by name, built in the
    table's order."""
    table = check_modalities(modalities)
    return nn.ModuleDict({m.name: m.make_encoder(m, sizes, dropout) for m in table})


def make_observation_decoders(
    sizes: WorldModelSizes = WorldModelSizes(),
    *,
    in_features: int,
    dropout: float = DROPOUT,
    modalities: Sequence[Modality] = PAPER_MODALITIES,
) -> nn.ModuleDict:
    """One decoder per modality of the table (the paper's by default), keyed by name, each reading ``in_features``
    (h_t and enc(a_t))."""
    table = check_modalities(modalities)
    return nn.ModuleDict({m.name: m.make_decoder(m, sizes, in_features, dropout) for m in table})


# ================================================================================================== named tables
#: The modality tables a training run can name (``agent.modalities``): the paper's, and those registered.
MODALITY_TABLES: dict[str, ModalityTable] = {"paper": PAPER_MODALITIES}


def register_modalities(name: str, modalities: Sequence[Modality]) -> ModalityTable:
    """Register a table under ``name``, so that a training run can take it (``agent.modalities=<name>``), its
    checkpoints record it, and :func:`~torchrl_cdd.trainers.trained_agent.load_agent` rebuilds the agent from it.
    Register it again before loading the run back (in the script that trains or plays it). Re-registering the same
    table is harmless; another table under a registered name is refused, as is replacing ``"paper"``."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"a modality table's name must be an identifier, got {name!r}")
    table = check_modalities(modalities)
    known = MODALITY_TABLES.get(name)
    if known is not None and table_digest(known) != table_digest(table):
        raise ValueError(f"another modality table is registered as {name!r}; choose another name")
    MODALITY_TABLES[name] = table
    return table


def modality_table(name: str) -> ModalityTable:
    """The table registered as ``name``, or a :class:`KeyError` that names the registered ones."""
    try:
        return MODALITY_TABLES[name]
    except (KeyError, TypeError):
        raise KeyError(
            f"no modality table is registered as {name!r} (registered: {sorted(MODALITY_TABLES)}); register it with "
            "torchrl_cdd.modules.modalities.register_modalities before building or loading the run"
        ) from None
