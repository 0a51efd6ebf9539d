"""What an episode asks of the robot: the commanded goal, the real goal, the two objects and where they stand.

Sampling follows the reference's ``make_objects_and_task`` and ``generate_positions`` (reference_code.rst §1.6):

* the verb uniformly over the verbs that have goals in the split, then the goal uniformly over that verb's goals
  in the split;
* the distractor, a different (colour, shape), uniformly over the same verb's goal objects in the same split (it
  may share the goal's colour or its shape);
* the first object at distance d1 ~ U(4, 8) and angle theta ~ U(0, 2 pi), the second at d2 ~ U(4, 8) and angle
  theta + pi, then the two positions shuffled. The robot starts at the origin facing +x.

Every draw comes from the ``numpy.random.Generator`` passed in, in a fixed order (verb, goal, distractor, d1,
theta, d2, shuffle), so a seeded generator gives the same episodes.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from torchrl_cdd.language import ExceptionMap, Goal, LanguageError, Split, Vocabulary

__all__ = [
    "EpisodeTask",
    "sample_goal",
    "sample_distractor",
    "sample_positions",
    "make_task",
    "sample_task",
]

_SPLITS = ("train", "test", "all")


@dataclass(frozen=True)
class EpisodeTask:
    """One episode's task.

    Attributes:
        commanded: the goal the command voice carries.
        real_goal: the goal reward and win use (differs from ``commanded`` only for an exception).
        is_exception: ``commanded`` is in the exception map (also true in the pseudo-exception control).
        split: the split of ``commanded`` ("train" or "test").
        objects: ``(colour, shape)`` of the real goal's object, then of the distractor (the arena's order; the
            rules let a later object's feedback overwrite an earlier one's, as in the reference).
        positions: ``(x, y)`` of each object, in the same order.
    """

    commanded: Goal
    real_goal: Goal
    is_exception: bool
    split: Literal["train", "test"]
    objects: tuple[tuple[int, int], ...]
    positions: tuple[tuple[float, float], ...]


def _check_split(split: str) -> None:
    if split not in _SPLITS:
        raise ValueError(f"split must be one of {_SPLITS}, got {split!r}")


@functools.lru_cache(maxsize=64)
def _goals_by_verb(vocabulary: Vocabulary, split: Split) -> tuple[tuple[Goal, ...], ...]:
    """The split's goals grouped by verb, verbs without goals left out (cached: vocabularies are frozen)."""
    groups = (vocabulary.goals(split, verb=v) for v in vocabulary.verbs)
    return tuple(g for g in groups if g)


def sample_goal(rng: np.random.Generator, vocabulary: Vocabulary, split: Split = "train") -> Goal:
    """A goal of ``split``: its verb uniform over the split's verbs, then uniform over that verb's goals."""
    _check_split(split)
    by_verb = _goals_by_verb(vocabulary, split)
    if not by_verb:
        raise ValueError(f"vocabulary {vocabulary.name!r} has no goals in split {split!r}")
    goals = by_verb[int(rng.integers(len(by_verb)))]
    return goals[int(rng.integers(len(goals)))]


def sample_distractor(
    rng: np.random.Generator,
    vocabulary: Vocabulary,
    split: Split,
    commanded: Goal,
    exclude: tuple[tuple[int, int], ...] = (),
) -> tuple[int, int]:
    """The distractor object: uniform over the objects of ``commanded``'s verb in ``split``, other than
    ``commanded``'s object and those in ``exclude`` (reference_code.rst §1.6).

    If the split has no such object for that verb (possible in small custom vocabularies), it falls back to a
    uniform draw over every other allowed (colour, shape) pair; if there is none at all it raises ``ValueError``.
    """
    banned = {commanded.object, *exclude}
    pool = [g.object for g in vocabulary.goals(split, verb=commanded.verb) if g.object not in banned]
    pool = list(dict.fromkeys(pool))  # unique, in sorted-goal order
    if not pool:
        pool = [(c, s) for c in vocabulary.colours for s in vocabulary.shapes if (c, s) not in banned]
    if not pool:
        raise ValueError(f"vocabulary {vocabulary.name!r} allows no object other than {sorted(banned)}")
    return pool[int(rng.integers(len(pool)))]


def sample_positions(
    rng: np.random.Generator, *, min_distance: float = 4.0, max_distance: float = 8.0
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Two object positions on opposite sides of the origin, at distances U(min, max), shuffled (§1.6)."""
    if not 0 < min_distance <= max_distance:
        raise ValueError(f"need 0 < min_distance <= max_distance, got {min_distance}, {max_distance}")
    d1 = float(rng.uniform(min_distance, max_distance))
    theta = float(rng.uniform(0.0, 2.0 * math.pi))
    d2 = float(rng.uniform(min_distance, max_distance))
    first = (d1 * math.cos(theta), d1 * math.sin(theta))
    second = (d2 * math.cos(theta + math.pi), d2 * math.sin(theta + math.pi))
    return (second, first) if rng.random() < 0.5 else (first, second)


def make_task(
    rng: np.random.Generator,
    vocabulary: Vocabulary,
    commanded: Goal,
    exceptions: ExceptionMap,
    *,
    distractor_split: Split | None = None,
    min_distance: float = 4.0,
    max_distance: float = 8.0,
) -> EpisodeTask:
    """The task for a given commanded goal.

    The distractor comes from ``distractor_split``, by default the commanded goal's own split ("train" or
    "test"), as the reference's generalisation test draws test distractors for test goals. For an exception the
    goal object is the *real* goal's object (reference ``Arena.begin``); the distractor is drawn from the
    commanded verb's objects and never equals the real goal's object either.
    """
    split = vocabulary.split_of(commanded)  # raises LanguageError for words outside the vocabulary
    real = exceptions.real_goal(commanded)
    pool_split = split if distractor_split is None else distractor_split
    distractor = sample_distractor(rng, vocabulary, pool_split, commanded, exclude=(real.object,))
    positions = sample_positions(rng, min_distance=min_distance, max_distance=max_distance)
    return EpisodeTask(
        commanded=commanded,
        real_goal=real,
        is_exception=exceptions.is_exception(commanded),
        split=split,
        objects=(real.object, distractor),
        positions=positions,
    )


def sample_task(
    rng: np.random.Generator,
    vocabulary: Vocabulary,
    split: Split,
    exceptions: ExceptionMap,
    *,
    goal: Goal | None = None,
    min_distance: float = 4.0,
    max_distance: float = 8.0,
) -> EpisodeTask:
    """Sample an episode's task from ``split`` ("train", "test" or "all"), or build it for a given ``goal``.

    With ``split="all"`` the distractor comes from all of the verb's objects; otherwise from the commanded goal's
    own split (for a sampled goal, that is ``split``).
    """
    _check_split(split)
    if goal is None:
        goal = sample_goal(rng, vocabulary, split)
    elif not isinstance(goal, Goal):
        raise LanguageError(f"goal must be a Goal, got {type(goal).__name__}")
    return make_task(
        rng,
        vocabulary,
        goal,
        exceptions,
        distractor_split="all" if split == "all" else None,
        min_distance=min_distance,
        max_distance=max_distance,
    )
