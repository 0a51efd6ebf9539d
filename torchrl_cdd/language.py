"""The robot's language: words, token ids, goals, vocabulary scales, splits and exception maps.

Everything here is plain Python (no torch): the environment, the models and the analyses all read it.

* Tokens follow the paper's Table S8 ("English words and indexes"): 0 is silence, 1-6 the verbs,
  7-12 the colours (adjectives) and 13-17 the shapes (nouns).
* A :class:`Goal` is a (verb, colour, shape) triple of *indices* (verb 0-5, colour 0-5, shape 0-4). Its
  :attr:`Goal.tokens` are the three token ids the command and feedback voices carry.
* A :class:`Vocabulary` is the set of allowed verbs, colours and shapes plus the goals trained on. The three
  scales of the paper's Experiment 2 (Table 2, "Words for training in three ways") are
  :func:`vocabulary_set_1`, :func:`vocabulary_set_2` and :func:`vocabulary_set_3` (the default, full vocabulary).
* An :class:`ExceptionMap` rewrites the real goal behind a command (paper Experiment 3).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

__all__ = [
    "restrict_verbs",
    "verb_index",
    "VERBS",
    "COLOURS",
    "SHAPES",
    "WORDS",
    "NUM_TOKENS",
    "SILENCE",
    "SILENCE_TOKENS",
    "VOICE_LENGTH",
    "VERB_TOKEN_OFFSET",
    "COLOUR_TOKEN_OFFSET",
    "SHAPE_TOKEN_OFFSET",
    "COLOUR_RGBA",
    "Goal",
    "LanguageError",
    "Vocabulary",
    "ExceptionMap",
    "all_goals",
    "vocabulary_set_1",
    "vocabulary_set_2",
    "vocabulary_set_3",
    "vocabulary",
    "paper_exceptions",
    "pseudo_exceptions",
    "no_exceptions",
    "exception_map",
    "tokens_to_text",
    "Split",
    "Task",
]

VERBS: tuple[str, ...] = (
    "watch",
    "be near",
    "touch the top",
    "push forward",
    "push left",
    "push right",
)
COLOURS: tuple[str, ...] = ("red", "green", "blue", "cyan", "magenta", "yellow")
SHAPES: tuple[str, ...] = ("pillar", "pole", "dumbbell", "cone", "hourglass")

SILENCE = 0
VERB_TOKEN_OFFSET = 1
COLOUR_TOKEN_OFFSET = VERB_TOKEN_OFFSET + len(VERBS)  # 7
SHAPE_TOKEN_OFFSET = COLOUR_TOKEN_OFFSET + len(COLOURS)  # 13
NUM_TOKENS = SHAPE_TOKEN_OFFSET + len(SHAPES)  # 18
VOICE_LENGTH = 3
SILENCE_TOKENS: tuple[int, int, int] = (SILENCE, SILENCE, SILENCE)

#: Token id -> word (paper Table S8). Index 0 is the silence token.
WORDS: tuple[str, ...] = ("<silence>",) + VERBS + COLOURS + SHAPES

#: Object colours as RGBA (reference ``color_map``).
COLOUR_RGBA: tuple[tuple[float, float, float, float], ...] = (
    (1.0, 0.0, 0.0, 1.0),
    (0.0, 1.0, 0.0, 1.0),
    (0.0, 0.0, 1.0, 1.0),
    (0.0, 1.0, 1.0, 1.0),
    (1.0, 0.0, 1.0, 1.0),
    (1.0, 1.0, 0.0, 1.0),
)

Split = Literal["train", "test", "all"]


class LanguageError(ValueError):
    """Raised for an unknown word, a wrong word order or an out-of-range index or token."""


def verb_index(verb: int | str) -> int:
    """The index of a verb given by name (any case, spaces or underscores: ``"push forward"``,
    ``"PUSH_FORWARD"``) or by index; anything else raises a :class:`LanguageError` that lists the verbs."""
    if isinstance(verb, bool):
        raise LanguageError(f"unknown verb {verb!r}")
    if isinstance(verb, (int, np.integer)):
        if not 0 <= int(verb) < len(VERBS):
            raise LanguageError(f"verb index {verb} is out of range; use 0..{len(VERBS) - 1} ({', '.join(VERBS)})")
        return int(verb)
    if isinstance(verb, str):
        name = " ".join(verb.strip().lower().replace("_", " ").split())
        if name in VERBS:
            return VERBS.index(name)
    raise LanguageError(f"unknown verb {verb!r}; use one of {', '.join(VERBS)} (or their indices)")


@dataclass(frozen=True, order=True)
class Goal:
    """A command or feedback phrase: (verb, colour, shape) as indices into :data:`VERBS`, :data:`COLOURS`, :data:`SHAPES`.

    Examples:
        >>> g = Goal.parse("push left red cone")
        >>> g
        Goal(verb=4, colour=0, shape=3)
        >>> g.tokens
        (5, 7, 16)
        >>> Goal.from_tokens((5, 7, 16)).text
        'push left red cone'
    """

    verb: int
    colour: int
    shape: int

    def __post_init__(self) -> None:
        for name, value, n in (
            ("verb", self.verb, len(VERBS)),
            ("colour", self.colour, len(COLOURS)),
            ("shape", self.shape, len(SHAPES)),
        ):
            if isinstance(value, bool) or not isinstance(value, int):
                raise LanguageError(f"Goal.{name} must be an int index, got {value!r}")
            if not 0 <= value < n:
                raise LanguageError(f"Goal.{name}={value} is out of range [0, {n})")

    @property
    def tokens(self) -> tuple[int, int, int]:
        """The three token ids (paper Table S8)."""
        return (
            VERB_TOKEN_OFFSET + self.verb,
            COLOUR_TOKEN_OFFSET + self.colour,
            SHAPE_TOKEN_OFFSET + self.shape,
        )

    @property
    def text(self) -> str:
        """The phrase as words, e.g. ``"touch the top yellow pillar"``."""
        return f"{VERBS[self.verb]} {COLOURS[self.colour]} {SHAPES[self.shape]}"

    @property
    def object(self) -> tuple[int, int]:
        """The (colour, shape) pair that names the object."""
        return (self.colour, self.shape)

    def __str__(self) -> str:
        return self.text

    @classmethod
    def from_tokens(cls, tokens: Sequence[int]) -> Goal:
        """Build a goal from three token ids. Silence is not a goal: use :func:`tokens_to_text` for feedback."""
        toks = [int(t) for t in tokens]
        if len(toks) != VOICE_LENGTH:
            raise LanguageError(f"a goal has {VOICE_LENGTH} tokens, got {len(toks)}: {toks}")
        v, c, s = toks
        if not VERB_TOKEN_OFFSET <= v < COLOUR_TOKEN_OFFSET:
            raise LanguageError(f"token {v} in position 0 is not a verb (verbs are 1-6)")
        if not COLOUR_TOKEN_OFFSET <= c < SHAPE_TOKEN_OFFSET:
            raise LanguageError(f"token {c} in position 1 is not a colour (colours are 7-12)")
        if not SHAPE_TOKEN_OFFSET <= s < NUM_TOKENS:
            raise LanguageError(f"token {s} in position 2 is not a shape (shapes are 13-17)")
        return cls(v - VERB_TOKEN_OFFSET, c - COLOUR_TOKEN_OFFSET, s - SHAPE_TOKEN_OFFSET)

    @classmethod
    def parse(cls, text: str) -> Goal:
        """Parse ``"<verb> <colour> <shape>"``; case and extra spaces are ignored.

        Raises:
            LanguageError: for an unknown word, a missing word, or words in the wrong order.
        """
        words = re.sub(r"\s+", " ", text.strip().lower())
        verb = next((i for i, v in enumerate(VERBS) if words == v or words.startswith(v + " ")), None)
        if verb is None:
            _explain_parse_failure(text, words)
        rest = words[len(VERBS[verb]) :].split()
        if len(rest) != 2:
            raise LanguageError(
                f"{text!r}: expected '<verb> <colour> <shape>', found {len(rest)} word(s) after the verb"
            )
        colour_word, shape_word = rest
        if colour_word not in COLOURS:
            if colour_word in SHAPES and shape_word in COLOURS:
                raise LanguageError(f"{text!r}: wrong word order, the colour comes before the shape")
            raise LanguageError(f"{text!r}: unknown colour {colour_word!r}; colours are {', '.join(COLOURS)}")
        if shape_word not in SHAPES:
            raise LanguageError(f"{text!r}: unknown shape {shape_word!r}; shapes are {', '.join(SHAPES)}")
        return cls(verb, COLOURS.index(colour_word), SHAPES.index(shape_word))


def _explain_parse_failure(text: str, words: str) -> None:
    tokens = words.split()
    known = set(COLOURS) | set(SHAPES) | {w for v in VERBS for w in v.split()}
    unknown = [w for w in tokens if w not in known]
    if unknown:
        raise LanguageError(f"{text!r}: unknown word {unknown[0]!r}")
    if tokens and (tokens[0] in COLOURS or tokens[0] in SHAPES):
        raise LanguageError(f"{text!r}: wrong word order, a command starts with a verb ({', '.join(VERBS)})")
    raise LanguageError(f"{text!r}: does not start with a verb; verbs are {', '.join(VERBS)}")


def tokens_to_text(tokens: Sequence[int]) -> str:
    """Words for any three-token voice, including silence (``"<silence>"``)."""
    toks = [int(t) for t in tokens]
    if toks == list(SILENCE_TOKENS):
        return WORDS[SILENCE]
    for t in toks:
        if not 0 <= t < NUM_TOKENS:
            raise LanguageError(f"token {t} is out of range [0, {NUM_TOKENS})")
    return " ".join(WORDS[t] for t in toks)


def all_goals(
    verbs: Iterable[int] = range(len(VERBS)),
    colours: Iterable[int] = range(len(COLOURS)),
    shapes: Iterable[int] = range(len(SHAPES)),
) -> tuple[Goal, ...]:
    """Every (verb, colour, shape) combination of the given indices, in lexicographic order."""
    cs, ss = tuple(colours), tuple(shapes)
    return tuple(Goal(v, c, s) for v in verbs for c in cs for s in ss)


@dataclass(frozen=True)
class Vocabulary:
    """Allowed words and the training goals; the test goals are every other allowed combination.

    Args:
        name: a short label used in logs and configs.
        verbs, colours, shapes: allowed indices.
        train: the goals trained on; each must use only allowed words.

    Examples:
        >>> v = vocabulary_set_3()
        >>> len(v.goals("train")), len(v.goals("test")), len(v.goals("all"))
        (60, 120, 180)
    """

    name: str
    verbs: tuple[int, ...]
    colours: tuple[int, ...]
    shapes: tuple[int, ...]
    train: frozenset[Goal]
    _test: tuple[Goal, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for label, idx, n in (
            ("verbs", self.verbs, len(VERBS)),
            ("colours", self.colours, len(COLOURS)),
            ("shapes", self.shapes, len(SHAPES)),
        ):
            if not idx:
                raise LanguageError(f"Vocabulary {self.name!r}: no {label} allowed")
            if len(set(idx)) != len(idx) or any(not 0 <= i < n for i in idx):
                raise LanguageError(f"Vocabulary {self.name!r}: bad {label} indices {idx}")
        for g in self.train:
            if g.verb not in self.verbs or g.colour not in self.colours or g.shape not in self.shapes:
                raise LanguageError(f"Vocabulary {self.name!r}: training goal {g.text!r} uses a word not allowed")
        test = tuple(g for g in all_goals(self.verbs, self.colours, self.shapes) if g not in self.train)
        object.__setattr__(self, "_test", test)

    def goals(self, split: Split = "train", verb: int | None = None) -> tuple[Goal, ...]:
        """The goals of a split ("train", "test" or "all"), optionally for one verb, in sorted order."""
        if split == "train":
            out = tuple(sorted(self.train))
        elif split == "test":
            out = self._test
        elif split == "all":
            out = all_goals(self.verbs, self.colours, self.shapes)
        else:
            raise LanguageError(f"split must be 'train', 'test' or 'all', got {split!r}")
        if verb is not None:
            out = tuple(g for g in out if g.verb == verb)
        return out

    def split_of(self, goal: Goal) -> Literal["train", "test"]:
        """Which split a goal belongs to."""
        if goal in self.train:
            return "train"
        if goal.verb in self.verbs and goal.colour in self.colours and goal.shape in self.shapes:
            return "test"
        raise LanguageError(f"goal {goal.text!r} uses a word outside vocabulary {self.name!r}")

    @classmethod
    def custom(
        cls,
        train: Iterable[Goal | str],
        *,
        name: str = "custom",
        verbs: Iterable[int] | None = None,
        colours: Iterable[int] | None = None,
        shapes: Iterable[int] | None = None,
    ) -> Vocabulary:
        """A user-defined vocabulary. Goals may be :class:`Goal` objects or text; the allowed words default to
        those the training goals use."""
        goals = frozenset(g if isinstance(g, Goal) else Goal.parse(g) for g in train)
        if not goals:
            raise LanguageError("a custom vocabulary needs at least one training goal")
        return cls(
            name=name,
            verbs=tuple(sorted(verbs if verbs is not None else {g.verb for g in goals})),
            colours=tuple(sorted(colours if colours is not None else {g.colour for g in goals})),
            shapes=tuple(sorted(shapes if shapes is not None else {g.shape for g in goals})),
            train=goals,
        )


def _from_table(
    name: str, verbs: Sequence[int], colours: Sequence[int], shapes: Sequence[int], table: Mapping[int, str]
) -> Vocabulary:
    train = []
    for verb, pairs in table.items():
        for pair in pairs.split(","):
            colour, shape = pair.split()
            train.append(Goal(verb, COLOURS.index(colour), SHAPES.index(shape)))
    return Vocabulary(name, tuple(verbs), tuple(colours), tuple(shapes), frozenset(train))


def vocabulary_set_1() -> Vocabulary:
    """Set 1, the smallest scale: 4 verbs x 4 colours x 3 shapes = 48 goals, 16 trained (reference_code.rst §2.3)."""
    return _from_table(
        "set1",
        verbs=(0, 3, 4, 5),
        colours=(0, 1, 2, 3),
        shapes=(0, 1, 2),
        table={
            0: "blue pillar,cyan pillar,red pole,green dumbbell",
            3: "red pillar,green pole,cyan pole,blue dumbbell",
            4: "green pillar,blue pole,red dumbbell,cyan dumbbell",
            5: "green pillar,blue pillar,cyan pole,red dumbbell",
        },
    )


def vocabulary_set_2() -> Vocabulary:
    """Set 2: 5 verbs x 5 colours x 3 shapes = 75 goals, 25 trained (reference_code.rst §2.3)."""
    return _from_table(
        "set2",
        verbs=(0, 1, 3, 4, 5),
        colours=(0, 1, 2, 3, 4),
        shapes=(0, 1, 2),
        table={
            0: "cyan pillar,red pole,magenta pole,red dumbbell,green dumbbell",
            1: "red pillar,magenta pillar,green pole,green dumbbell,blue dumbbell",
            3: "red pillar,green pillar,green pole,blue pole,cyan dumbbell",
            4: "blue pillar,blue pole,cyan pole,cyan dumbbell,magenta dumbbell",
            5: "blue pillar,cyan pole,magenta pole,red dumbbell,magenta dumbbell",
        },
    )


#: Offset sets A_t of the cyclic rule, per verb index (reference_code.rst §2.3, ``get_matrix_pattern``).
CYCLIC_EXCLUDED_OFFSETS: tuple[tuple[int, ...], ...] = (
    (0, 1, 2, 3),
    (1, 2, 3, 4),
    (2, 3, 4, 5),
    (3, 4, 5, 6),
    (-2, -1, 0, 1),
    (-1, 0, 1, 2),
)


def vocabulary_set_3() -> Vocabulary:
    """Set 3, the full vocabulary: 180 goals, 60 trained by the cyclic rule (reference_code.rst §2.3).

    For verb t the pair (shape s, colour c) is held out for testing when c = s + a (mod 6) for some a in A_t.
    """
    n_c = len(COLOURS)
    train = frozenset(
        Goal(v, c, s)
        for v, offsets in enumerate(CYCLIC_EXCLUDED_OFFSETS)
        for s in range(len(SHAPES))
        for c in range(n_c)
        if all((c - s - a) % n_c != 0 for a in offsets)
    )
    return Vocabulary("set3", tuple(range(len(VERBS))), tuple(range(n_c)), tuple(range(len(SHAPES))), train)


_SCALES = {1: vocabulary_set_1, 2: vocabulary_set_2, 3: vocabulary_set_3}


def vocabulary(scale: int | str = 3) -> Vocabulary:
    """The vocabulary of a scale: 1, 2, 3 (or "set1", "set2", "set3")."""
    key = scale
    if isinstance(scale, str):
        key = {"set1": 1, "set2": 2, "set3": 3}.get(scale.lower(), scale)
    if key not in _SCALES:
        raise LanguageError(f"unknown vocabulary scale {scale!r}; use 1, 2 or 3 ('set1', 'set2', 'set3')")
    return _SCALES[key]()


def restrict_verbs(vocabulary: Vocabulary, verbs: Sequence[int | str]) -> Vocabulary:
    """``vocabulary`` restricted to ``verbs``: the same colours and shapes, its training goals of those verbs only,
    and every other combination of the kept verbs as test goals (so each kept verb keeps its train/test split).

    This gives the reference's ``three_tasks`` condition of the SAC-GRU baseline: watch, be near and push forward
    on Set 3 (30 training and 60 test goals; reference_code.rst §6, paper Supplementary "Experiment 1").

    Args:
        vocabulary: the vocabulary to restrict (e.g. ``vocabulary(3)``).
        verbs: verb indices or names (``"push forward"`` or ``"push_forward"``, any case); order does not matter.

    Raises:
        LanguageError: no verb, an unknown or repeated verb, or a verb the vocabulary does not have.
    """
    if isinstance(verbs, (str, int)) or not isinstance(verbs, Sequence):
        raise LanguageError(f"verbs must be a list of verb names or indices, got {verbs!r}")
    if not verbs:
        raise LanguageError("verbs is empty; name at least one verb")
    indices = [verb_index(v) for v in verbs]
    if len(set(indices)) != len(indices):
        raise LanguageError(f"verbs {list(verbs)!r} repeat a verb")
    absent = [VERBS[i] for i in indices if i not in vocabulary.verbs]
    if absent:
        raise LanguageError(
            f"vocabulary {vocabulary.name!r} has no verb {', '.join(absent)}; its verbs are "
            f"{', '.join(VERBS[i] for i in vocabulary.verbs)}"
        )
    kept = tuple(sorted(indices))
    name = f"{vocabulary.name}:" + "+".join(VERBS[i].replace(" ", "_") for i in kept)
    return Vocabulary(
        name,
        kept,
        vocabulary.colours,
        vocabulary.shapes,
        frozenset(g for g in vocabulary.train if g.verb in kept),
    )


@dataclass(frozen=True)
class ExceptionMap:
    """Commanded goal -> real goal (paper Experiment 3; reference_code.rst §2.4).

    For a goal in the map the command voice still carries the commanded words, but the scene, the reward and the
    win use the real goal. Performing the real goal is reported in the feedback with the commanded words, and
    doing what the commanded words literally say is reported as silence.

    ``control=True`` marks the pseudo-exception control: every listed goal maps to itself, so nothing about the
    task changes, but the goals are still tracked separately (``wins_exception``).
    """

    name: str
    mapping: Mapping[Goal, Goal]
    control: bool = False

    def __post_init__(self) -> None:
        if self.control and any(k != v for k, v in self.mapping.items()):
            raise LanguageError("a control exception map must map every goal to itself")

    def real_goal(self, commanded: Goal) -> Goal:
        return self.mapping.get(commanded, commanded)

    def is_exception(self, commanded: Goal) -> bool:
        return commanded in self.mapping

    @property
    def goals(self) -> tuple[Goal, ...]:
        return tuple(sorted(self.mapping))


_WATCH_MAGENTA_PILLAR = Goal(0, 4, 0)
_BE_NEAR_GREEN_POLE = Goal(1, 1, 1)


def no_exceptions() -> ExceptionMap:
    return ExceptionMap("none", {})


def paper_exceptions() -> ExceptionMap:
    """The paper's swap: "watch magenta pillar" <-> "be near green pole" (both training goals of Set 3)."""
    return ExceptionMap(
        "exceptions",
        {_WATCH_MAGENTA_PILLAR: _BE_NEAR_GREEN_POLE, _BE_NEAR_GREEN_POLE: _WATCH_MAGENTA_PILLAR},
    )


def pseudo_exceptions() -> ExceptionMap:
    """The control: the same two goals map to themselves (reference ``--exceptions 2``)."""
    return ExceptionMap(
        "pseudo_exceptions",
        {_WATCH_MAGENTA_PILLAR: _WATCH_MAGENTA_PILLAR, _BE_NEAR_GREEN_POLE: _BE_NEAR_GREEN_POLE},
        control=True,
    )


def exception_map(kind: str | ExceptionMap | None) -> ExceptionMap:
    """``None``/"none", "exceptions" or "pseudo_exceptions" (or an :class:`ExceptionMap`, returned as is)."""
    if isinstance(kind, ExceptionMap):
        return kind
    table = {
        None: no_exceptions,
        "none": no_exceptions,
        "exceptions": paper_exceptions,
        "pseudo_exceptions": pseudo_exceptions,
        "control": pseudo_exceptions,
    }
    if kind not in table:
        raise LanguageError(f"unknown exceptions setting {kind!r}; use 'none', 'exceptions' or 'pseudo_exceptions'")
    return table[kind]()


class Task(NamedTuple):
    """What a run's robot is commanded: the vocabulary (learned and unlearned goals; paper Table S1) and the
    exception map (paper Experiment 3; :data:`no_exceptions` when there is none)."""

    vocabulary: Vocabulary
    exceptions: ExceptionMap
