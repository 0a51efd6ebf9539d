"""Paired comparisons of two presets with the seed as the unit of evidence.

The paper's first claim about curiosity (Results, "Effects of curiosity: Experiment 1") is that it speeds the
development up: with all curiosity the robots generalise to 85.1% of the unlearned goals at 60,000 epochs, without
it 41% (80.8% only at 120,000). A run is one robot, so the evidence is one number per seed and preset (its success
on the learned goals over the last block, its sweep of the unlearned goals at the end), and two presets run on the
same seeds form pairs. :func:`paired_comparison` compares them by the per-seed differences:

* the mean difference with its Student-t interval (``confidence``, default 95%), and the paired t-test's two-sided
  p-value, which assume the differences roughly normal;
* the exact sign-flip (permutation) test's two-sided p-value, which assumes only that, without an effect, each
  difference is as likely positive as negative. With n pairs it cannot go below 2 / 2ⁿ (0.125 for four pairs,
  :attr:`PairedComparison.smallest_exact_p`): few seeds can show a large effect by the t-test, and never by the
  permutation test alone.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

from scipy import stats

__all__ = ["PairedComparison", "paired_comparison"]

#: above this many pairs the sign-flip test samples no more: it enumerates 2ⁿ sign patterns
MAX_EXACT_PAIRS = 20


@dataclass(frozen=True)
class PairedComparison:
    """``a − b`` per seed and what the seeds say about its mean (see the module docstring)."""

    measure: str
    seeds: tuple[int, ...]
    differences: tuple[float, ...]
    mean: float
    interval: tuple[float, float]
    confidence: float
    #: NaN where every pair differs by the same amount (no spread: the t statistic is undefined)
    p_t: float
    p_exact: float

    @property
    def pairs(self) -> int:
        return len(self.seeds)

    @property
    def smallest_exact_p(self) -> float:
        """The smallest two-sided p-value the sign-flip test can give with this many pairs."""
        return min(1.0, 2.0 / 2**self.pairs)

    def summary(self) -> str:
        """One line: the mean difference, its interval, both p-values and the number of pairs."""
        low, high = self.interval
        t_test = (
            "no t-test: every pair differs by the same amount"
            if math.isnan(self.p_t)
            else f"{self.confidence:.0%} interval {low:+.3f} to {high:+.3f}; paired t-test p = {self.p_t:.3f}"
        )
        return (
            f"{self.measure}: mean difference {self.mean:+.3f} over {self.pairs} pairs ({t_test}; exact sign-flip "
            f"p = {self.p_exact:.3f}, at least {self.smallest_exact_p:.3f} with {self.pairs} pairs)"
        )


def _sign_flip_p(differences: tuple[float, ...]) -> float:
    """The share of the 2ⁿ sign patterns whose mean is at least as far from 0 as the observed one."""
    observed = abs(sum(differences))
    tolerance = 1e-12 * max(1.0, observed)
    hits = sum(
        abs(sum(s * d for s, d in zip(signs, differences, strict=True))) >= observed - tolerance
        for signs in itertools.product((1.0, -1.0), repeat=len(differences))
    )
    return hits / 2 ** len(differences)


def paired_comparison(
    a: Mapping[int, float], b: Mapping[int, float], *, measure: str, confidence: float = 0.95
) -> PairedComparison:
    """Compare ``a[seed] − b[seed]`` over the seeds both have (see the module docstring).

    Raises:
        ValueError: fewer than two common seeds, more than :data:`MAX_EXACT_PAIRS`, a value that is not finite, or
            a ``confidence`` outside (0, 1).
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    seeds = tuple(sorted(set(a) & set(b)))
    if len(seeds) < 2:
        raise ValueError(f"{measure}: a paired comparison needs two seeds that both presets ran, got {list(seeds)}")
    if len(seeds) > MAX_EXACT_PAIRS:
        raise ValueError(f"{measure}: at most {MAX_EXACT_PAIRS} pairs (the sign-flip test enumerates 2^n patterns)")
    differences = tuple(float(a[s]) - float(b[s]) for s in seeds)
    bad = [s for s, d in zip(seeds, differences, strict=True) if not math.isfinite(d)]
    if bad:
        raise ValueError(f"{measure}: the values of seed(s) {bad} are not finite")
    n = len(differences)
    mean = sum(differences) / n
    sd = math.sqrt(sum((d - mean) ** 2 for d in differences) / (n - 1))
    if sd == 0.0:  # every pair differs by the same amount: no spread, no t statistic
        interval, p_t = (mean, mean), math.nan
    else:
        half = stats.t.ppf(0.5 + confidence / 2, n - 1) * sd / math.sqrt(n)
        interval = (mean - half, mean + half)
        p_t = float(2 * stats.t.sf(abs(mean) / (sd / math.sqrt(n)), n - 1))
    return PairedComparison(
        measure=measure,
        seeds=seeds,
        differences=differences,
        mean=mean,
        interval=(float(interval[0]), float(interval[1])),
        confidence=confidence,
        p_t=p_t,
        p_exact=_sign_flip_p(differences),
    )
