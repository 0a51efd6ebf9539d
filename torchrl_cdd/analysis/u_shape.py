"""U-shape score of a success curve and the one-tailed Welch t-test between two groups of robots.

This is the paper's Supplementary "Statistical Analysis of U-Shaped Patterns", done exactly as the reference's
``test_u_shape.py`` does it (reference_code.rst §5.1). The input is one robot's rolling success rate on the exception goals
(window 10,000 episodes, see :func:`torchrl_cdd.analysis.curves.rolling_success`); the score says how well a
"good, then worse, then good again" two-phase model explains it, compared with the best monotone one.

Steps of :func:`u_shape_score` (numbers are the defaults, reference_code.rst §5.1):

1. n < 40 gives 0. The first 10% is dropped as burn-in (only when that leaves more than 10 points); if fewer than
   40 points remain, the score is 0.
2. Savitzky-Golay smoothing (:func:`scipy.signal.savgol_filter`, ``mode="interp"``), window max(7, floor(0.03 n))
   made odd, polynomial order 2.
3. Robust normalisation z = clip((y - P5) / (P95 - P5), 0, 1) (the scale is at least 1e-8).
4. The valley i_min = argmin z over the interior [floor(0.2 n), floor(0.8 n)] (both ends included).
5. Baseline: the smaller mean squared error of an increasing or a decreasing isotonic fit
   (:class:`sklearn.isotonic.IsotonicRegression`) of z over the whole series.
6. Breakpoint search: k runs over [i_min - floor(0.25 n), i_min + floor(0.25 n)] within the interior, in steps of
   max(1, floor(0.01 n)); a decreasing isotonic fit on [0, k) and an increasing one on [k, n) give MSE(k); the
   objective is MSE(k) + 2.0 (|k - i_min| / n)^2 MSE_base. The best k is then refined one index at a time within
   +-max(2, step). Splits leaving fewer than 3 points on a side are skipped.
7. improvement = max(0, (MSE_base - MSE_best) / MSE_base).
8. depth = max(0, min(P90(z[:i_min - band]), P90(z[i_min + band:])) - z[i_min]), band = max(3, floor(0.02 n)).
9. width = min(1, (min(i_min, n - i_min) / n) / 0.25).
10. depth < 0.03 or width < 0.06 gives 0; otherwise score = clip(0.6 improvement + 0.25 depth + 0.15 width, 0, 1).

Note (derived): with the default interior the valley lies in [0.2 n, 0.8 n], so the width is at least 0.8 and the
6% width gate never fires; it matters only with a wider ``interior``. The depth gate and the "no peaks" check
do the real filtering. One score of a 60,000-epoch curve takes about 6-12 s on one CPU core (about 1,100
pairs of isotonic fits, mostly in the local refinement).

The indices for the paper's Fig. 7 red lines are the left peak i_L = argmax of z left of the valley band, the
valley i_M = i_min and the right peak i_R = argmax of z right of the valley band, reported on the *input* series
(burn-in added back).

The group comparison is a one-tailed **Welch** t-test (unequal variances, :func:`scipy.stats.ttest_ind` with
``equal_var=False``). The reference prints its result under the heading "Permutation Test Results", but no
permutation is involved: it is Welch's t-test, and :func:`welch_test` says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter
from scipy.stats import ttest_ind
from sklearn.isotonic import IsotonicRegression

__all__ = ["UShapeResult", "WelchResult", "u_shape_score", "welch_test", "smooth_and_normalise"]


@dataclass(frozen=True)
class UShapeResult:
    """The U-shape score of one curve and its parts (reference_code.rst §5.1).

    Attributes:
        score: the composite score in [0, 1]; 0 when the curve is too short, exactly monotone, or fails a gate.
        accepted: True when the curve passed every check and the depth and width gates (``score`` is then the
            composite; it can still be 0 only if every component is 0).
        reason: why the score is 0 when ``accepted`` is False: ``"too short"``, ``"monotone"`` (a monotone fit
            is exact: a flat or noise-free monotone curve), ``"no split"``, ``"no peaks"``, ``"too shallow"`` or
            ``"too narrow"``; ``""`` when accepted.
        improvement, depth, width: the three components (NaN where the computation stopped before them).
        mse_base: MSE of the best monotone isotonic fit of the normalised curve.
        mse_best: MSE of the best two-piece (decreasing, then increasing) isotonic fit.
        i_left, i_valley, i_right: the left peak i_L, the valley i_M and the right peak i_R as indices into the
            input series (burn-in added back); None where not computed.
        split: the chosen breakpoint k as an index into the input series; None where not computed.
        burn_in: how many leading points were dropped.
        n: the length of the series after burn-in.
    """

    score: float
    accepted: bool
    reason: str
    improvement: float
    depth: float
    width: float
    mse_base: float
    mse_best: float
    i_left: int | None
    i_valley: int | None
    i_right: int | None
    split: int | None
    burn_in: int
    n: int

    @property
    def indices(self) -> tuple[int, int, int] | None:
        """(i_L, i_M, i_R) when the curve was accepted as a U, else None (the reference draws no red lines then)."""
        if not self.accepted or self.i_left is None or self.i_valley is None or self.i_right is None:
            return None
        return (self.i_left, self.i_valley, self.i_right)


def _rejected(reason: str, burn_in: int, n: int, **parts: float | int | None) -> UShapeResult:
    values: dict = {
        "improvement": float("nan"),
        "depth": float("nan"),
        "width": float("nan"),
        "mse_base": float("nan"),
        "mse_best": float("nan"),
        "i_left": None,
        "i_valley": None,
        "i_right": None,
        "split": None,
    }
    values.update(parts)
    return UShapeResult(score=0.0, accepted=False, reason=reason, burn_in=burn_in, n=n, **values)


def _as_curve(y: Sequence[float] | np.ndarray) -> np.ndarray:
    arr = np.asarray(y, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"a success curve must be 1-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"the success curve holds a non-finite value at index {bad} ({arr[bad]})")
    return arr


def smooth_and_normalise(y: np.ndarray, *, smooth_frac: float = 0.03, polyorder: int = 2) -> np.ndarray:
    """Savitzky-Golay smoothing and the robust P5/P95 normalisation to [0, 1] (reference_code.rst §5.1, steps 2-3).

    The window is max(7, floor(smooth_frac * n)), made odd, and kept below n.
    """
    y = _as_curve(y)
    n = y.size
    if n < 7:
        raise ValueError(f"smoothing needs at least 7 points, got {n}")
    window = max(7, int(np.floor(n * smooth_frac)))
    if window % 2 == 0:
        window += 1
    if window >= n:
        window = n - 1 if n % 2 == 0 else n
    smoothed = savgol_filter(y, window_length=window, polyorder=min(polyorder, window - 1), mode="interp")
    lo, hi = np.percentile(smoothed, [5, 95])
    scale = max(float(hi - lo), 1e-8)
    return np.clip((smoothed - lo) / scale, 0.0, 1.0)


def _mse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean((a - b) ** 2))


def u_shape_score(
    y: Sequence[float] | np.ndarray,
    *,
    burn_in_frac: float = 0.1,
    interior: tuple[float, float] = (0.2, 0.8),
    smooth_frac: float = 0.03,
    search_radius_frac: float = 0.25,
    step_frac: float = 0.01,
    band_frac: float = 0.02,
    anchor_weight: float = 2.0,
    min_depth: float = 0.03,
    min_width: float = 0.06,
    min_length: int = 40,
) -> UShapeResult:
    """Score how U-shaped a success curve is (paper Supplementary "Statistical Analysis of U-Shaped Patterns";
    reference_code.rst §5.1). The steps are listed in the module docstring; the defaults are the reference's.

    Args:
        y: one robot's rolling success rate, one value per epoch (a fraction in [0, 1] or a percentage: the
            score is scale-free because of the normalisation).
        burn_in_frac: fraction of leading points dropped (10%).
        interior: where the valley may lie, as fractions of the length (20%-80%).
        smooth_frac: Savitzky-Golay window as a fraction of the length (3%).
        search_radius_frac: breakpoint search radius around the valley (25%).
        step_frac: breakpoint search step (1%).
        band_frac: half-width of the band around the valley that the peaks ignore (2%).
        anchor_weight: the lambda of the drift penalty (2.0).
        min_depth, min_width: the gates (0.03 and 0.06).
        min_length: series shorter than this (before or after burn-in) score 0 (40).

    Returns:
        A :class:`UShapeResult`.

    Raises:
        ValueError: if ``y`` is not 1-D or holds NaN or infinity.
    """
    y = _as_curve(y)
    n0 = y.size
    if n0 < min_length:
        return _rejected("too short", 0, n0)
    b = int(n0 * burn_in_frac)
    if not 0 < b < n0 - 10:
        b = 0
    y = y[b:]
    n = y.size
    if n < min_length:
        return _rejected("too short", b, n)

    z = smooth_and_normalise(y, smooth_frac=smooth_frac)

    lo, hi = int(n * interior[0]), int(n * interior[1])
    if hi - lo < 5:
        return _rejected("too short", b, n)
    i_min = lo + int(np.argmin(z[lo : hi + 1]))

    mse_base, best_k, best_mse = _two_piece_fit(
        z, i_min, (lo, hi), search_radius_frac=search_radius_frac, step_frac=step_frac, anchor_weight=anchor_weight
    )
    return _scored(
        z, i_min, b, mse_base, best_k, best_mse, band_frac=band_frac, min_depth=min_depth, min_width=min_width
    )


def _two_piece_fit(
    z: np.ndarray,
    i_min: int,
    interior: tuple[int, int],
    *,
    search_radius_frac: float,
    step_frac: float,
    anchor_weight: float,
) -> tuple[float, int | None, float]:
    """Steps 5-6 (reference_code.rst §5.1): MSE_base, the smaller MSE of an increasing or a decreasing isotonic
    fit of ``z``, and the best breakpoint k with its MSE(k) (:func:`_best_split`; ``(None, nan)`` when none)."""
    x = np.arange(z.size, dtype=np.float64)
    increasing = IsotonicRegression(increasing=True)
    decreasing = IsotonicRegression(increasing=False)
    mse_base = min(_mse(z, increasing.fit_transform(x, z)), _mse(z, decreasing.fit_transform(x, z)))
    best_k, best_mse = _best_split(
        z,
        i_min,
        interior,
        mse_base,
        (increasing, decreasing),
        search_radius_frac=search_radius_frac,
        step_frac=step_frac,
        anchor_weight=anchor_weight,
    )
    return mse_base, best_k, best_mse


def _scored(
    z: np.ndarray,
    i_min: int,
    b: int,
    mse_base: float,
    best_k: int | None,
    best_mse: float,
    *,
    band_frac: float,
    min_depth: float,
    min_width: float,
) -> UShapeResult:
    """Steps 7-10 (reference_code.rst §5.1) on the normalised series ``z`` (burn-in ``b`` dropped): improvement
    = max(0, (MSE_base − MSE_best) / MSE_base), the depth and width gates, and score = clip(0.6 improvement +
    0.25 depth + 0.15 width, 0, 1); indices are reported on the input series."""
    n = z.size
    valley_at = {"i_valley": i_min + b, "mse_base": mse_base}
    if best_k is None:
        return _rejected("no split", b, n, **valley_at)
    if mse_base < 1e-12:
        return _rejected("monotone", b, n, **valley_at, split=best_k + b, mse_best=best_mse)

    improvement = max(0.0, (mse_base - best_mse) / (mse_base + 1e-12))

    band = max(3, int(band_frac * n))
    fit = {**valley_at, "split": best_k + b, "mse_best": best_mse, "improvement": improvement}
    shape = _valley_shape(z, i_min, band)
    if shape is None:
        return _rejected("no peaks", b, n, **fit)
    depth, width, i_left, i_right = shape
    fit.update(depth=depth, width=width, i_left=i_left + b, i_right=i_right + b)

    if depth < min_depth:
        return _rejected("too shallow", b, n, **fit)
    if width < min_width:
        return _rejected("too narrow", b, n, **fit)

    score = float(np.clip(0.6 * improvement + 0.25 * depth + 0.15 * width, 0.0, 1.0))
    return UShapeResult(score=score, accepted=True, reason="", burn_in=b, n=n, **fit)


def _best_split(
    z: np.ndarray,
    i_min: int,
    interior: tuple[int, int],
    mse_base: float,
    fits: tuple[IsotonicRegression, IsotonicRegression],
    *,
    search_radius_frac: float,
    step_frac: float,
    anchor_weight: float,
) -> tuple[int | None, float]:
    """The breakpoint search of step 6 (reference_code.rst §5.1): the k in the ``interior`` index range within
    floor(search_radius_frac·n) of the valley ``i_min`` that minimises MSE(k) + λ (|k − i_min| / n)^2 MSE_base,
    MSE(k) that of a decreasing isotonic fit on [0, k) and an increasing one on [k, n), searched in steps of
    max(1, floor(step_frac·n)), then one index at a time within ±max(2, step) of the best. Splits leaving fewer
    than 3 points on a side are skipped.

    Args:
        fits: the increasing and the decreasing isotonic regressions.

    Returns:
        The best k and its MSE(k); ``(None, nan)`` when no split was possible.
    """
    n = z.size
    x = np.arange(n, dtype=np.float64)
    increasing, decreasing = fits
    lo, hi = interior

    def split_mse(k: int) -> float:
        left = decreasing.fit_transform(x[:k], z[:k])
        right = increasing.fit_transform(x[k:], z[k:])
        return _mse(z, np.concatenate([left, right]))

    def objective(k: int, mse: float) -> float:
        return mse + anchor_weight * (abs(k - i_min) / n) ** 2 * mse_base

    radius = max(2, int(search_radius_frac * n))
    k_lo, k_hi = max(lo, i_min - radius), min(hi, i_min + radius)
    step = max(1, int(step_frac * n))

    best_obj, best_k, best_mse = np.inf, None, np.nan

    def consider(ks: range) -> None:
        nonlocal best_obj, best_k, best_mse
        for k in ks:
            if k < 3 or n - k < 3:
                continue
            mse = split_mse(k)
            obj = objective(k, mse)
            if obj < best_obj:
                best_obj, best_k, best_mse = obj, k, mse

    consider(range(k_lo, k_hi + 1, step))
    if best_k is not None:
        reach = max(2, step)
        consider(range(max(k_lo, best_k - reach), min(k_hi, best_k + reach) + 1))
    return best_k, best_mse


def _valley_shape(z: np.ndarray, i_min: int, band: int) -> tuple[float, float, int, int] | None:
    """Steps 8-9 (reference_code.rst §5.1) and the Fig. 7 peaks: depth = max(0, min(P90(z[:i_min - band]),
    P90(z[i_min + band:])) − z[i_min]), width = min(1, (min(i_min, n − i_min) / n) / 0.25), and the left and right
    peaks i_L, i_R (argmax of z on either side of the valley band), as indices into ``z``.

    Returns:
        (depth, width, i_L, i_R), or ``None`` when a side of the band holds fewer than 3 points (no peaks).
    """
    n = z.size
    left_side = z[: max(0, i_min - band)]
    right_side = z[min(n, i_min + band) :]
    if left_side.size < 3 or right_side.size < 3:
        return None

    valley = z[i_min]
    depth = max(0.0, min(float(np.percentile(left_side, 90)), float(np.percentile(right_side, 90))) - float(valley))
    width = min(1.0, (min(i_min, n - i_min) / n) / 0.25)

    i_left = int(np.argmax(z[: max(1, i_min - band)]))
    i_right = int(min(n - 1, i_min + band + int(np.argmax(right_side))))
    return depth, width, i_left, i_right


@dataclass(frozen=True)
class WelchResult:
    """A one-tailed Welch t-test of "group a scores higher than group b" (paper Supplementary; reference_code.rst §5.1).

    Attributes:
        t: Welch's t statistic (mean_a - mean_b) / sqrt(s_a^2 / n_a + s_b^2 / n_b).
        df: the Welch-Satterthwaite degrees of freedom.
        p_two_sided: the two-sided p-value from :func:`scipy.stats.ttest_ind` (``equal_var=False``).
        p_one_sided: p_two_sided / 2 when t > 0, else 1 - p_two_sided / 2 (the reference's conversion).
        mean_a, mean_b: the group means; effect = mean_a - mean_b.
        n_a, n_b: the group sizes.
    """

    t: float
    df: float
    p_two_sided: float
    p_one_sided: float
    mean_a: float
    mean_b: float
    effect: float
    n_a: int
    n_b: int

    name: str = "one-tailed Welch t-test (unequal variances)"

    def summary(self, label_a: str = "a", label_b: str = "b") -> str:
        """One readable paragraph of the result."""
        return (
            f"{self.name}: H1 mean({label_a}) > mean({label_b})\n"
            f"  mean {label_a} = {self.mean_a:.4f} (n={self.n_a}), mean {label_b} = {self.mean_b:.4f} (n={self.n_b}),"
            f" difference = {self.effect:.4f}\n"
            f"  t = {self.t:.4f}, df = {self.df:.2f}, p (one-tailed) = {self.p_one_sided:.4g},"
            f" p (two-tailed) = {self.p_two_sided:.4g}"
        )


def welch_test(group_a: Sequence[float] | np.ndarray, group_b: Sequence[float] | np.ndarray) -> WelchResult:
    """One-tailed Welch t-test that ``group_a`` (e.g. the exception robots' U-shape scores) has the larger mean
    than ``group_b`` (the pseudo-exception controls). reference_code.rst §5.1.

    If both groups have zero variance, t and the p-values are NaN (the test is undefined), as scipy reports them.

    Raises:
        ValueError: if a group is not 1-D, has fewer than 2 values, or holds NaN or infinity.
    """
    arrays = []
    for label, group in (("group_a", group_a), ("group_b", group_b)):
        arr = np.asarray(group, dtype=np.float64)
        if arr.ndim != 1:
            raise ValueError(f"{label} must be 1-D, got shape {arr.shape}")
        if arr.size < 2:
            raise ValueError(f"{label} needs at least 2 values for a Welch t-test, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{label} holds NaN or infinity")
        arrays.append(arr)
    a, b = arrays
    result = ttest_ind(a, b, equal_var=False)
    t, p2 = float(result.statistic), float(result.pvalue)
    p1 = p2 / 2 if t > 0 else 1 - p2 / 2
    return WelchResult(
        t=t,
        df=float(result.df),
        p_two_sided=p2,
        p_one_sided=p1,
        mean_a=float(a.mean()),
        mean_b=float(b.mean()),
        effect=float(a.mean() - b.mean()),
        n_a=int(a.size),
        n_b=int(b.size),
    )
