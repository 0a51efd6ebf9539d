"""The paired comparison of two presets over seeds (H1: curiosity against none), against textbook values."""

from __future__ import annotations

import math

import pytest

from torchrl_cdd.analysis.paired import paired_comparison


def test_the_paired_t_test_and_interval_match_the_textbook_values() -> None:
    # differences 0.10, 0.20, 0.05, 0.15: mean 0.125, sd 0.06455, t = 3.873 with 3 degrees of freedom
    a = {4: 0.60, 5: 0.70, 6: 0.55, 7: 0.65, 9: 0.9}  # seed 9 has no partner: left out
    b = {4: 0.50, 5: 0.50, 6: 0.50, 7: 0.50, 8: 0.1}
    result = paired_comparison(a, b, measure="learned")
    assert result.seeds == (4, 5, 6, 7)
    assert result.mean == pytest.approx(0.125)
    assert result.p_t == pytest.approx(0.03047, abs=2e-5)  # scipy.stats.ttest_rel on the same pairs
    half = 3.182446 * 0.0645497 / 2  # t(0.975, 3) · sd / √n
    assert result.interval == pytest.approx((0.125 - half, 0.125 + half), abs=1e-5)
    # every difference positive: only the all-plus and all-minus patterns are as extreme, 2 of 16
    assert result.p_exact == pytest.approx(2 / 16)
    assert result.smallest_exact_p == pytest.approx(0.125)
    assert "over 4 pairs" in result.summary()


def test_the_sign_flip_test_counts_the_patterns_at_least_as_extreme() -> None:
    # differences +0.3, -0.1, +0.1 (sum 0.3); with the first sign +: (+,+,+) 0.3, (+,-,+) 0.5, (+,-,-) 0.3 reach
    # |sum| >= 0.3 and (+,+,-) 0.1 does not; the patterns with the first sign - mirror them: 6 of 8
    result = paired_comparison({0: 0.4, 1: 0.2, 2: 0.3}, {0: 0.1, 1: 0.3, 2: 0.2}, measure="m")
    assert result.differences == pytest.approx((0.3, -0.1, 0.1))
    assert result.p_exact == pytest.approx(6 / 8)


def test_equal_differences_have_no_spread_and_no_t_test() -> None:
    same = paired_comparison({1: 0.5, 2: 0.5}, {1: 0.5, 2: 0.5}, measure="m")
    assert same.mean == 0.0 and math.isnan(same.p_t) and same.p_exact == 1.0 and same.interval == (0.0, 0.0)
    shifted = paired_comparison({1: 0.7, 2: 0.6}, {1: 0.5, 2: 0.4}, measure="m")
    assert math.isnan(shifted.p_t) and shifted.p_exact == pytest.approx(0.5)
    assert "no t-test: every pair differs by the same amount" in shifted.summary()


@pytest.mark.parametrize(
    ("a", "b", "message"),
    [
        ({1: 0.5}, {1: 0.4}, "needs two seeds"),
        ({1: 0.5, 2: 0.4}, {3: 0.4, 4: 0.1}, "needs two seeds"),
        ({1: 0.5, 2: math.nan}, {1: 0.4, 2: 0.1}, r"seed\(s\) \[2\] are not finite"),
    ],
)
def test_too_few_pairs_or_a_bad_value_is_refused_by_name(a, b, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        paired_comparison(a, b, measure="learned")


def test_a_confidence_outside_zero_one_is_refused() -> None:
    with pytest.raises(ValueError, match="confidence must lie in"):
        paired_comparison({1: 0.5, 2: 0.4}, {1: 0.4, 2: 0.1}, measure="m", confidence=95)
