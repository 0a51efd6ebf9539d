"""Words, tokens, goals, the three vocabulary scales and the exception maps (paper Tables 2 and S8; reference_code.rst §2)."""

from __future__ import annotations

import itertools

import pytest

from torchrl_cdd.language import (
    COLOURS,
    NUM_TOKENS,
    SHAPES,
    SILENCE_TOKENS,
    VERBS,
    WORDS,
    ExceptionMap,
    Goal,
    LanguageError,
    Vocabulary,
    all_goals,
    exception_map,
    paper_exceptions,
    pseudo_exceptions,
    tokens_to_text,
    vocabulary,
    vocabulary_set_1,
    vocabulary_set_2,
    vocabulary_set_3,
)

# reference_code.rst §2.3: Set 3's training objects per verb, enumerated from the cyclic rule.
SET3_TABLE = {
    "watch": "pillar: magenta yellow; pole: red yellow; dumbbell: red green; cone: green blue; hourglass: blue cyan",
    "be near": "pillar: red yellow; pole: red green; dumbbell: green blue; cone: blue cyan; hourglass: cyan magenta",
    "touch the top": (
        "pillar: red green; pole: green blue; dumbbell: blue cyan; cone: cyan magenta; hourglass: magenta yellow"
    ),
    "push forward": (
        "pillar: green blue; pole: blue cyan; dumbbell: cyan magenta; cone: magenta yellow; hourglass: red yellow"
    ),
    "push left": "pillar: blue cyan; pole: cyan magenta; dumbbell: magenta yellow; cone: red yellow; hourglass: red green",
    "push right": "pillar: cyan magenta; pole: magenta yellow; dumbbell: red yellow; cone: red green; hourglass: green blue",
}


def _set3_from_table() -> set[Goal]:
    goals = set()
    for verb, entries in SET3_TABLE.items():
        for entry in entries.split(";"):
            shape, colours = entry.split(":")
            for colour in colours.split():
                goals.add(Goal.parse(f"{verb} {colour} {shape.strip()}"))
    return goals


# ------------------------------------------------------------------------------------------------------ tokens


def test_token_ids_follow_table_s8():
    assert NUM_TOKENS == 18 and len(WORDS) == 18
    assert WORDS[0] == "<silence>"
    assert WORDS[1:7] == ("watch", "be near", "touch the top", "push forward", "push left", "push right")
    assert WORDS[7:13] == ("red", "green", "blue", "cyan", "magenta", "yellow")
    assert WORDS[13:18] == ("pillar", "pole", "dumbbell", "cone", "hourglass")
    assert Goal.parse("watch red pillar").tokens == (1, 7, 13)
    assert Goal.parse("push right yellow hourglass").tokens == (6, 12, 17)
    assert SILENCE_TOKENS == (0, 0, 0) and tokens_to_text((0, 0, 0)) == "<silence>"


def test_every_goal_round_trips_through_text_and_tokens():
    goals = all_goals()
    assert len(goals) == 6 * 6 * 5
    for g in goals:
        assert Goal.parse(g.text) == g
        assert Goal.from_tokens(g.tokens) == g
        assert tokens_to_text(g.tokens) == g.text
    assert len({g.tokens for g in goals}) == len(goals)
    assert Goal.parse("  Touch   the TOP  blue   cone ") == Goal(2, 2, 3)


@pytest.mark.parametrize(
    "text, message",
    [
        ("watch purple pillar", "unknown colour 'purple'"),
        ("watch red cube", "unknown shape 'cube'"),
        ("jump red pillar", "unknown word 'jump'"),
        ("red watch pillar", "wrong word order"),
        ("watch pillar red", "wrong word order"),
        ("watch red", "found 1 word"),
        ("watch red pillar now", "found 3 word"),
        ("", "does not start with a verb"),
    ],
)
def test_parse_errors_name_the_problem(text, message):
    with pytest.raises(LanguageError, match=message):
        Goal.parse(text)


def test_bad_tokens_and_indices_raise():
    with pytest.raises(LanguageError, match="not a verb"):
        Goal.from_tokens((7, 7, 13))
    with pytest.raises(LanguageError, match="not a colour"):
        Goal.from_tokens((1, 13, 13))
    with pytest.raises(LanguageError, match="not a shape"):
        Goal.from_tokens((1, 7, 0))
    with pytest.raises(LanguageError, match="3 tokens"):
        Goal.from_tokens((1, 7))
    with pytest.raises(LanguageError, match="out of range"):
        Goal(6, 0, 0)
    with pytest.raises(LanguageError, match="int index"):
        Goal(0, 1.0, 0)  # type: ignore[arg-type]
    with pytest.raises(LanguageError, match="out of range"):
        tokens_to_text((1, 7, 18))


def test_goal_is_a_language_error_and_a_value_error():
    assert issubclass(LanguageError, ValueError)


# ------------------------------------------------------------------------------------------------------ splits


@pytest.mark.parametrize(
    "scale, n_train, n_total, n_verbs, n_colours, n_shapes",
    [(1, 16, 48, 4, 4, 3), (2, 25, 75, 5, 5, 3), (3, 60, 180, 6, 6, 5)],
)
def test_split_counts(scale, n_train, n_total, n_verbs, n_colours, n_shapes):
    v = vocabulary(scale)
    assert vocabulary(f"set{scale}") == v
    train, test, every = v.goals("train"), v.goals("test"), v.goals("all")
    assert (len(train), len(test), len(every)) == (n_train, n_total - n_train, n_total)
    assert (len(v.verbs), len(v.colours), len(v.shapes)) == (n_verbs, n_colours, n_shapes)
    assert set(train).isdisjoint(test) and set(train) | set(test) == set(every)
    assert all(v.split_of(g) == "train" for g in train) and all(v.split_of(g) == "test" for g in test)
    # Every verb is trained with the same number of objects.
    per_verb = {len(v.goals("train", verb=verb)) for verb in v.verbs}
    assert per_verb == {n_train // n_verbs}


def test_set1_and_set2_words():
    s1, s2 = vocabulary_set_1(), vocabulary_set_2()
    assert [VERBS[i] for i in s1.verbs] == ["watch", "push forward", "push left", "push right"]
    assert [COLOURS[i] for i in s1.colours] == ["red", "green", "blue", "cyan"]
    assert [VERBS[i] for i in s2.verbs] == ["watch", "be near", "push forward", "push left", "push right"]
    assert [COLOURS[i] for i in s2.colours] == ["red", "green", "blue", "cyan", "magenta"]
    assert [SHAPES[i] for i in s1.shapes] == [SHAPES[i] for i in s2.shapes] == ["pillar", "pole", "dumbbell"]
    # Spot checks against reference_code.rst §2.3.
    assert Goal.parse("watch red pole") in s1.train and Goal.parse("watch red pillar") not in s1.train
    assert Goal.parse("be near magenta pillar") in s2.train and Goal.parse("push left magenta dumbbell") in s2.train
    with pytest.raises(LanguageError, match="outside vocabulary"):
        s1.split_of(Goal.parse("touch the top red pillar"))


def test_set3_covers_every_colour_and_shape_with_every_verb():
    v = vocabulary_set_3()
    for verb in range(6):
        train = v.goals("train", verb=verb)
        assert {g.colour for g in train} == set(range(6))
        assert {g.shape for g in train} == set(range(5))
        # Exactly two colours per shape, consecutive modulo 6.
        for shape in range(5):
            colours = sorted(g.colour for g in train if g.shape == shape)
            assert len(colours) == 2 and (colours[1] - colours[0]) % 6 in (1, 5)


def test_set3_each_object_is_trained_with_exactly_two_verbs():
    train = vocabulary_set_3().train
    for colour, shape in itertools.product(range(6), range(5)):
        assert sum(Goal(verb, colour, shape) in train for verb in range(6)) == 2


def test_set3_equals_the_fact_sheet_table():
    assert set(vocabulary_set_3().train) == _set3_from_table()


def test_unknown_scale_and_split_raise():
    with pytest.raises(LanguageError, match="unknown vocabulary scale"):
        vocabulary(4)
    with pytest.raises(LanguageError, match="split"):
        vocabulary_set_3().goals("validation")  # type: ignore[arg-type]


# -------------------------------------------------------------------------------------------------- exceptions


def test_paper_exceptions_swap_two_training_goals():
    ex = paper_exceptions()
    watch, near = Goal.parse("watch magenta pillar"), Goal.parse("be near green pole")
    assert ex.real_goal(watch) == near and ex.real_goal(near) == watch
    assert ex.is_exception(watch) and ex.is_exception(near) and not ex.control
    other = Goal.parse("watch red pole")
    assert ex.real_goal(other) == other and not ex.is_exception(other)
    assert watch in vocabulary_set_3().train and near in vocabulary_set_3().train
    assert ex.goals == tuple(sorted((watch, near)))


def test_pseudo_exceptions_map_the_same_goals_to_themselves():
    ps = pseudo_exceptions()
    assert ps.control and set(ps.goals) == set(paper_exceptions().goals)
    for g in ps.goals:
        assert ps.real_goal(g) == g and ps.is_exception(g)
    with pytest.raises(LanguageError, match="control"):
        ExceptionMap("bad", {Goal(0, 0, 0): Goal(1, 0, 0)}, control=True)


def test_exception_map_by_name():
    assert exception_map(None).mapping == {} and exception_map("none").mapping == {}
    assert exception_map("exceptions") == paper_exceptions()
    assert exception_map("pseudo_exceptions") == pseudo_exceptions() == exception_map("control")
    custom = ExceptionMap("mine", {Goal(0, 0, 0): Goal(3, 1, 1)})
    assert exception_map(custom) is custom
    with pytest.raises(LanguageError, match="unknown exceptions setting"):
        exception_map("swap")


# -------------------------------------------------------------------------------------------- custom vocabulary


def test_custom_vocabulary_from_text_and_goals():
    v = Vocabulary.custom(["watch red pillar", Goal.parse("push left blue cone"), "watch blue pillar"], name="tiny")
    assert v.name == "tiny"
    assert v.verbs == (0, 4) and v.colours == (0, 2) and v.shapes == (0, 3)
    assert len(v.goals("all")) == 2 * 2 * 2 and len(v.goals("train")) == 3 and len(v.goals("test")) == 5
    assert v.split_of(Goal.parse("push left red pillar")) == "test"
    assert v.goals("train", verb=0) == (Goal.parse("watch red pillar"), Goal.parse("watch blue pillar"))


def test_custom_vocabulary_with_explicit_words_and_errors():
    v = Vocabulary.custom(["be near green pole"], verbs=[1, 2], colours=[1, 3], shapes=[1])
    assert len(v.goals("all")) == 4 and len(v.goals("test")) == 3
    with pytest.raises(LanguageError, match="not allowed"):
        Vocabulary.custom(["be near green pole"], verbs=[0])
    with pytest.raises(LanguageError, match="at least one"):
        Vocabulary.custom([])
    with pytest.raises(LanguageError, match="unknown colour"):
        Vocabulary.custom(["watch grey pole"])
