"""The paper's figures, drawn headless (PNG / SVG) from curves and arrays.

Every function returns a :class:`matplotlib.figure.Figure` built without :mod:`matplotlib.pyplot`, so nothing
here opens a window, needs a display or touches pyplot's global state; :func:`save_figure` writes it with the
Agg / SVG backends. The figures:

* :func:`plot_success_curves` - rolling success per verb, across-robot median and 99% band (paper Figs. 3, 4 and
  the supplementary success figures); :func:`plot_learned_vs_unlearned` (Fig. 4 style, one condition) and
  :func:`plot_condition_comparison` (Fig. 3 style, several conditions) build on it.
* :func:`plot_exception_curves` - each robot's exception-goal curve with the U-shape red lines i_L, i_M, i_R
  (Fig. 7), exceptions next to the pseudo-exception control.
* :func:`plot_u_scores` - the robots' U-shape scores per group with the one-tailed Welch t-test.
* :func:`plot_command_pca` - the three PCA panels of the command latents (Figs. 5 and 8).
* :func:`plot_mental_planning` - real view, true vision and imagined vision per step (Fig. 6), with
  :func:`imagined_vision_error`, the per-step error of the imagined against the real vision.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from torchrl_cdd.analysis.curves import Band, ConditionCurves
from torchrl_cdd.analysis.pca import ATTRIBUTE_PAIRS, CommandLatentPCA
from torchrl_cdd.analysis.u_shape import UShapeResult, WelchResult
from torchrl_cdd.language import COLOURS, SHAPES, VERBS, Goal

__all__ = [
    "PAPER_UNLEARNED",
    "save_figure",
    "plot_success_curves",
    "plot_learned_vs_unlearned",
    "plot_condition_comparison",
    "plot_exception_curves",
    "plot_u_scores",
    "plot_command_pca",
    "imagined_vision_error",
    "plot_mental_planning",
    "save_planning_arrays",
    "load_planning_arrays",
    "VERB_LETTERS",
]

#: Letters marking the verbs in the PCA panels (as in the paper's Figs. 5 and 8).
VERB_LETTERS: tuple[str, ...] = ("W", "N", "T", "F", "L", "R")
_COLOUR_HEX: tuple[str, ...] = ("#FF0000", "#00CC00", "#0000FF", "#00CCCC", "#FF00FF", "#CCCC00")
_SHAPE_MARKERS: tuple[str, ...] = ("s", "d", "8", "^", "X")
_GROUP_STYLE = {"learned": ("#1f77b4", "-"), "unlearned": ("#d62728", "-"), "combined": ("#333333", "--")}


#: The paper's success on the unlearned goals, all actions (paper, "Effects of curiosity: Experiment 1", and the
#: 120,000-epoch figure of its supplement): label -> percent, for the "all" panel of paper Fig. 3's comparison.
PAPER_UNLEARNED: dict[str, float] = {
    "paper, all curiosity at 60,000 epochs": 85.1,
    "paper, no curiosity at 120,000": 80.8,
    "paper, no curiosity at 60,000": 41.0,
}


def save_figure(
    fig: Figure, path: str | Path, *, formats: Sequence[str] = ("png", "svg"), dpi: int = 120
) -> list[Path]:
    """Write ``fig`` to ``path`` with each suffix in ``formats`` (the suffix of ``path`` is replaced).

    Returns:
        The files written.
    """
    base = Path(path)
    base.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        if fmt not in ("png", "svg", "pdf"):
            raise ValueError(f"unsupported figure format {fmt!r}; use png, svg or pdf")
        out = base.with_suffix(f".{fmt}")
        fig.savefig(out, format=fmt, dpi=dpi, bbox_inches="tight")
        written.append(out)
    return written


def _thin(n: int, max_points: int | None) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spread points of a length-n curve (the last one kept)."""
    if max_points is None or n <= max_points:
        return np.arange(n)
    idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(np.int64))
    return idx


def _percent_axis(ax) -> None:
    ax.set_ylim(0, 100)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _pos: f"{y:.0f}%"))


def _draw_band(ax, band: Band, color: str, label: str, linestyle: str = "-", max_points: int | None = 2000) -> None:
    idx = _thin(band.epochs.size, max_points)
    x = band.epochs[idx]
    ax.fill_between(x, 100 * band.lower[idx], 100 * band.upper[idx], color=color, alpha=0.15, linewidth=0)
    ax.plot(x, 100 * band.median[idx], color=color, linestyle=linestyle, linewidth=1.4, label=label)


def _panel_order(keys) -> list[str]:
    keys = set(keys)
    ordered = [v for v in VERBS if v in keys]
    if "all" in keys:
        ordered.append("all")
    ordered += sorted(k for k in keys if k not in ordered)
    return ordered


def plot_success_curves(
    series: Mapping[str, Mapping[str, Band]],
    *,
    title: str = "",
    ncols: int = 4,
    colors: Mapping[str, str] | None = None,
    linestyles: Mapping[str, str] | None = None,
    max_points: int | None = 2000,
    ylabel: str = "Rolling success rate",
    marks: Mapping[str, Mapping[str, float]] | None = None,
) -> Figure:
    """Rolling success curves, one panel per verb (and "all"), one median line and band per series.

    Args:
        series: label -> (panel key -> :class:`~torchrl_cdd.analysis.curves.Band`), e.g.
            ``{"learned": {...}, "unlearned": {...}}`` or ``{condition: {...}}``. Panel keys are verb names or
            "all"; panels appear in verb order, "all" last.
        title: the figure title.
        ncols: panels per row.
        colors, linestyles: per series label (defaults: a fixed palette).
        max_points: draw at most this many points per line (None: all).
        ylabel: the y-axis label.
        marks: panel key -> (label -> success in percent), drawn as labelled dotted horizontal lines, e.g. the
            paper's values (:data:`PAPER_UNLEARNED`).
    """
    if not series:
        raise ValueError("nothing to plot: no series")
    panels = _panel_order({k for bands in series.values() for k in bands})
    ncols = max(1, min(ncols, len(panels)))
    nrows = int(np.ceil(len(panels) / ncols))
    fig = Figure(figsize=(4.2 * ncols, 3.2 * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    palette = [f"C{i}" for i in range(10)]
    for i, label in enumerate(series):
        color = (colors or {}).get(label) or _GROUP_STYLE.get(label, (palette[i % 10], "-"))[0]
        style = (linestyles or {}).get(label) or _GROUP_STYLE.get(label, (None, "-"))[1]
        for ax, key in zip(axes, panels, strict=False):
            if key in series[label]:
                band = series[label][key]
                _draw_band(ax, band, color, f"{label} (n={band.n_seeds})", style, max_points)
    for ax, key in zip(axes, panels, strict=False):
        ax.set_title(key)
        ax.set_xlabel("Epochs")
        ax.set_ylabel(ylabel)
        _percent_axis(ax)
        ax.grid(alpha=0.3)
    for ax, key in zip(axes, panels, strict=False):
        above: float | None = None  # the last label drawn above its line: a close one below goes under its line
        for label, value in sorted((marks or {}).get(key, {}).items(), key=lambda kv: -kv[1]):
            under = above is not None and above - value < 8
            ax.axhline(value, color="0.35", linestyle=":", linewidth=1.0)
            ax.annotate(
                f"{label}: {value:g} %",
                (0.02, value),
                xycoords=("axes fraction", "data"),
                xytext=(0, -2 if under else 2),
                textcoords="offset points",
                fontsize=7,
                color="0.25",
                va="top" if under else "bottom",
            )
            above = None if under else value
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8, loc="upper left")
    if title:
        fig.suptitle(title)
    return fig


def plot_learned_vs_unlearned(
    condition: ConditionCurves,
    *,
    level: float = 0.99,
    combined: bool = True,
    combine: str = "seeds",
    **kwargs,
) -> Figure:
    """Learned (training) and unlearned (test) goals per verb for one condition, median and ``level`` band across
    robots (paper Fig. 4 style), optionally with the combined (1 x learned + 2 x unlearned) / 3 curve. A condition
    with exception goals gets one more panel, their success (the condition's exception window)."""
    groups = ["learned", "unlearned"] + (["combined"] if combined else [])
    series = {
        g: {k: condition.band(g, k, level=level, combine=combine) for k in condition.verbs}  # type: ignore[arg-type]
        for g in groups
    }
    if condition.has_exceptions:  # the exception goals are training goals: a learned-only panel
        series["learned"]["exception goals"] = condition.band("exception", level=level)
    title = kwargs.pop("title", f"{condition.name}: rolling success, median and {level:.0%} band")
    return plot_success_curves(series, title=title, **kwargs)


def plot_condition_comparison(
    conditions: Sequence[ConditionCurves],
    *,
    group: str = "unlearned",
    level: float = 0.99,
    combine: str = "seeds",
    **kwargs,
) -> Figure:
    """One group (default: unlearned goals) per verb, one line per condition (paper Fig. 3 style)."""
    if not conditions:
        raise ValueError("no conditions to compare")
    series = {
        c.name: {k: c.band(group, k, level=level, combine=combine) for k in c.verbs}  # type: ignore[arg-type]
        for c in conditions
    }
    words = {"learned": "learned goals", "unlearned": "unlearned goals", "combined": "all goals (combined)"}
    title = kwargs.pop("title", f"Rolling success, {words.get(group, group)}: median and {level:.0%} band")
    return plot_success_curves(series, title=title, **kwargs)


def _draw_exception_panel(ax, curve: np.ndarray, result: UShapeResult | None, color: str, title: str, max_points):
    y = 100 * np.asarray(curve, dtype=np.float64)
    idx = _thin(y.size, max_points)
    ax.plot(idx, y[idx], color=color, linewidth=1.3)
    if result is not None and result.indices is not None:
        i_l, i_m, i_r = result.indices
        for i in (i_l, i_m, i_r):
            ax.axvline(i, color="red", linestyle="--", linewidth=1.5)
        ax.plot([i_l, i_m, i_r], y[[i_l, i_m, i_r]], "o", color="red", markersize=4)
    if result is not None:
        title = f"{title}  U-score {result.score:.3f}" + ("" if result.accepted else f" ({result.reason})")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("Epochs")
    ax.set_ylabel("Success rate")
    _percent_axis(ax)
    ax.grid(alpha=0.3)


def plot_exception_curves(
    exceptions: Sequence[np.ndarray],
    controls: Sequence[np.ndarray] = (),
    *,
    exception_results: Sequence[UShapeResult] | None = None,
    control_results: Sequence[UShapeResult] | None = None,
    labels: tuple[str, str] = ("Exceptions", "Pseudo-exceptions"),
    names: tuple[Sequence[str], Sequence[str]] | None = None,
    max_points: int | None = 2000,
) -> Figure:
    """Each robot's exception-goal success curve, one row per robot, exceptions left and the control right (paper
    Fig. 7). Where a curve's U-shape result was accepted, red dashed lines mark i_L, i_M and i_R.

    Args:
        exceptions, controls: per robot, the success curve on the epoch axis (index = epoch).
        exception_results, control_results: the matching :class:`~torchrl_cdd.analysis.u_shape.UShapeResult`
            (from the same curves), or None to draw no markers.
        labels: the two column titles.
        names: per-robot names for the panel titles.
        max_points: draw at most this many points per curve.
    """
    groups = [(list(exceptions), exception_results, labels[0], "#1f55c0")]
    if len(controls):
        groups.append((list(controls), control_results, labels[1], "#2a9d3a"))
    for curves, results, label, _ in groups:
        if not curves:
            raise ValueError(f"no {label} curves to plot")
        if results is not None and len(results) != len(curves):
            raise ValueError(f"{label}: {len(curves)} curves but {len(results)} U-shape results")
    nrows = max(len(g[0]) for g in groups)
    fig = Figure(figsize=(6.5 * len(groups), 2.4 * nrows), layout="constrained")
    axes = fig.subplots(nrows, len(groups), squeeze=False)
    for col, (curves, results, label, color) in enumerate(groups):
        for row in range(nrows):
            ax = axes[row, col]
            if row >= len(curves):
                ax.set_visible(False)
                continue
            name = names[col][row] if names is not None else f"robot {row}"
            result = results[row] if results is not None else None
            _draw_exception_panel(ax, curves[row], result, color, f"{label}: {name}", max_points)
    fig.suptitle("Success on the exception goals" + (" vs the control" if len(groups) == 2 else ""))
    return fig


def plot_u_scores(
    exception_scores: Sequence[float],
    control_scores: Sequence[float],
    welch: WelchResult | None = None,
    *,
    labels: tuple[str, str] = ("Exceptions", "Pseudo-exceptions"),
    seed: int = 0,
) -> Figure:
    """The U-shape score of every robot per group (points, jittered sideways with ``seed``), the group means,
    and the one-tailed Welch t-test in the title."""
    fig = Figure(figsize=(4.8, 4.2), layout="constrained")
    ax = fig.subplots()
    rng = np.random.default_rng(seed)
    for i, (scores, color) in enumerate(((exception_scores, "#1f55c0"), (control_scores, "#2a9d3a"))):
        s = np.asarray(scores, dtype=np.float64)
        ax.scatter(i + rng.uniform(-0.12, 0.12, s.size), s, color=color, alpha=0.8, zorder=3)
        if s.size:
            ax.hlines(s.mean(), i - 0.25, i + 0.25, color="black", linewidth=2, zorder=4)
    ax.set_xticks([0, 1], labels)
    ax.set_xlim(-0.6, 1.6)
    ax.set_ylim(-0.03, 1.03)
    ax.set_ylabel("U-shape score")
    ax.grid(alpha=0.3, axis="y")
    if welch is not None:
        ax.set_title(f"one-tailed Welch t-test\nt = {welch.t:.2f}, df = {welch.df:.1f}, p = {welch.p_one_sided:.2g}")
    return fig


def _pca_panel(ax, result: CommandLatentPCA, pair: tuple[str, str], highlight: Sequence[Goal]) -> None:
    keys, centres = result.centroids(pair)
    for key, (x, y) in zip(keys, centres, strict=True):
        labels = dict(zip(pair, (int(k) for k in key), strict=True))
        colour = _COLOUR_HEX[labels["colour"]] if "colour" in labels else "black"
        if "shape" in labels:
            face = colour if "colour" in labels else "#888888"
            ax.scatter(x, y, marker=_SHAPE_MARKERS[labels["shape"]], s=140, color=face, alpha=0.35, linewidths=0)
        if "verb" in labels:
            letter_colour = colour if "colour" in labels else "black"
            ax.scatter(x, y, marker=f"${VERB_LETTERS[labels['verb']]}$", s=110, color=letter_colour, zorder=3)
    for goal in highlight:
        g = {"verb": goal.verb, "colour": goal.colour, "shape": goal.shape}
        match = np.all(keys == np.array([g[a] for a in pair]), axis=1)
        for x, y in centres[match]:
            ax.scatter(x, y, s=420, facecolors="none", edgecolors="black", linewidths=1.2, zorder=4)
    names = {"verb": "Verb", "colour": "Colour", "shape": "Shape"}
    ax.set_title(f"{names[pair[0]]} and {names[pair[1]]}")
    ax.set_xlabel("Component 1")
    ax.set_ylabel("Component 2")
    ax.set_xticks([])
    ax.set_yticks([])
    span = centres.max(axis=0) - centres.min(axis=0)
    pad = np.where(span > 0, 0.1 * span, 0.01)
    ax.set_xlim(centres[:, 0].min() - pad[0], centres[:, 0].max() + pad[0])
    ax.set_ylim(centres[:, 1].min() - pad[1], centres[:, 1].max() + pad[1])


def plot_command_pca(result: CommandLatentPCA, *, title: str = "", highlight: Sequence[Goal] = ()) -> Figure:
    """The three PCA panels of the command latents (paper Figs. 5 and 8; reference_code.rst §5.2): verb x colour,
    verb x shape and colour x shape, each marker the centroid of all points sharing that pair, plus a legend.

    Verbs are letters (W watch, N be near, T touch the top, F push forward, L push left, R push right), colours
    are the marker colours and shapes are marker shapes. ``highlight`` circles the centroids that belong to the
    given goals (Fig. 8 circles the two exception goals).
    """
    fig = Figure(figsize=(17, 5.2), layout="constrained")
    axes = fig.subplots(1, 4, gridspec_kw={"width_ratios": [1, 1, 1, 0.45]})
    for ax, pair in zip(axes[:3], ATTRIBUTE_PAIRS, strict=True):
        _pca_panel(ax, result, pair, highlight)
    legend = axes[3]
    y = 0.0
    for letter, verb in zip(VERB_LETTERS, VERBS, strict=True):
        legend.scatter(0.1, y, marker=f"${letter}$", s=110, color="black")
        legend.text(0.3, y, verb, va="center", fontsize=9)
        y -= 1
    for colour, hex_ in zip(COLOURS, _COLOUR_HEX, strict=True):
        legend.scatter(0.1, y, marker="o", s=90, color=hex_, alpha=0.6)
        legend.text(0.3, y, colour, va="center", fontsize=9)
        y -= 1
    for shape, marker in zip(SHAPES, _SHAPE_MARKERS, strict=True):
        legend.scatter(0.1, y, marker=marker, s=90, color="#888888", alpha=0.6)
        legend.text(0.3, y, shape, va="center", fontsize=9)
        y -= 1
    legend.set_xlim(0, 1.2)
    legend.set_ylim(y, 1)
    legend.axis("off")
    evr = result.explained_variance_ratio
    epoch = result.latents.epoch
    default = "PCA of the command latents" + (f", epoch {epoch}" if epoch is not None else "")
    fig.suptitle(f"{title or default}  (explained variance {evr[0]:.0%}, {evr[1]:.0%})")
    return fig


def _vision_array(name: str, arr: np.ndarray) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 4 or arr.shape[1] != 4:
        raise ValueError(f"{name} must be [steps, 4, H, W] (RGB + depth, channel-first), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} holds NaN or infinity")
    return arr


def imagined_vision_error(
    imagined: np.ndarray, real: np.ndarray, *, channels: Sequence[int] | None = None
) -> np.ndarray:
    """Per-step mean squared error of the imagined vision against the real one (mental planning, paper Fig. 6).

    Args:
        imagined: [T, 4, H, W] the vision the agent predicted in closed-loop imagination.
        real: [T, 4, H, W] the vision the real episode produced at the same steps.
        channels: which channels to compare (default all four: R, G, B, depth).

    Returns:
        float64 [T], the MSE over the chosen channels and pixels at each step.
    """
    imagined, real = _vision_array("imagined", imagined), _vision_array("real", real)
    if imagined.shape != real.shape:
        raise ValueError(f"imagined {imagined.shape} and real {real.shape} vision differ in shape")
    ch = list(range(4)) if channels is None else [int(c) for c in channels]
    if not ch or any(not 0 <= c < 4 for c in ch):
        raise ValueError(f"channels must be indices in [0, 4), got {channels}")
    diff = imagined[:, ch] - real[:, ch]
    return np.mean(diff**2, axis=(1, 2, 3))


def _rgb(frame: np.ndarray) -> np.ndarray:
    """A [4, H, W] vision frame (or an [H, W, 3] image) as an [H, W, 3] float image in [0, 1]."""
    if frame.ndim == 3 and frame.shape[0] == 4:
        return np.clip(np.transpose(frame[:3], (1, 2, 0)), 0, 1)
    img = np.asarray(frame)
    if img.dtype == np.uint8:
        return img.astype(np.float64) / 255.0
    return np.clip(img.astype(np.float64), 0, 1)


def plot_mental_planning(
    truth: np.ndarray,
    imagined: np.ndarray,
    real_views: np.ndarray | None = None,
    *,
    title: str = "",
    show_depth: bool = False,
    show_error: bool = True,
    step_offset: int = 0,
) -> Figure:
    """Mental planning as a strip of frames per step (paper Fig. 6): the real scene from over the robot's shoulder,
    the true vision and the imagined vision, one column per step; below, the imagined-vs-real vision error.

    Args:
        truth: [T, 4, 16, 16] the real vision at each step (RGB + depth in [0, 1]).
        imagined: [T, 4, 16, 16] the vision the agent imagined (its own predictions fed back after step 0).
        real_views: [T, H, W, 3] rendered views of the scene (uint8, or float in [0, 1]), or None.
        title: the figure title (e.g. the command).
        show_depth: add rows for the true and imagined depth channel.
        show_error: add a panel with :func:`imagined_vision_error` per step.
        step_offset: the number of the first step (for the column labels).
    """
    truth, imagined = _vision_array("truth", truth), _vision_array("imagined", imagined)
    if truth.shape != imagined.shape:
        raise ValueError(f"truth {truth.shape} and imagined {imagined.shape} differ in shape")
    steps = truth.shape[0]
    rows: list[tuple[str, list[np.ndarray], str | None]] = []
    if real_views is not None:
        views = np.asarray(real_views)
        if views.ndim != 4 or views.shape[0] != steps or views.shape[-1] != 3:
            raise ValueError(f"real_views must be [{steps}, H, W, 3], got shape {views.shape}")
        rows.append(("Real scene", [_rgb(v) for v in views], None))
    rows.append(("True vision", [_rgb(f) for f in truth], None))
    rows.append(("Imagined vision", [_rgb(f) for f in imagined], None))
    if show_depth:
        rows.append(("True depth", list(truth[:, 3]), "gray"))
        rows.append(("Imagined depth", list(imagined[:, 3]), "gray"))
    n_rows = len(rows) + (1 if show_error else 0)
    heights = [1.0] * len(rows) + ([1.3] if show_error else [])
    fig = Figure(figsize=(max(6.0, 1.1 * steps), 1.25 * sum(heights) + 0.6), layout="constrained")
    grid = fig.add_gridspec(n_rows, steps, height_ratios=heights)
    for r, (label, frames, cmap) in enumerate(rows):
        for t, frame in enumerate(frames):
            ax = fig.add_subplot(grid[r, t])
            ax.imshow(frame, cmap=cmap, vmin=0, vmax=1, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if t == 0:
                ax.set_ylabel(label, fontsize=8)
            if r == 0:
                ax.set_title(f"{t + step_offset}", fontsize=8)
    if show_error:
        ax = fig.add_subplot(grid[len(rows), :])
        error = imagined_vision_error(imagined, truth)
        ax.plot(np.arange(steps) + step_offset, error, "o-", color="#c0392b", markersize=3)
        ax.set_xlim(step_offset - 0.5, step_offset + steps - 0.5)
        ax.set_xlabel("Step")
        ax.set_ylabel("Vision MSE")
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def save_planning_arrays(
    path: str | Path,
    *,
    truth: np.ndarray,
    imagined: np.ndarray,
    real_views: np.ndarray | None = None,
    title: str = "",
) -> None:
    """Write a mental-planning rollout as the ``.npz`` that ``python -m torchrl_cdd.analysis planning`` and the
    ``figures`` command read: arrays ``truth`` and ``imagined`` [T, 4, H, W], optional ``real_views``
    [T, H, W, 3] and a ``title`` string."""
    truth, imagined = _vision_array("truth", truth), _vision_array("imagined", imagined)
    if truth.shape != imagined.shape:
        raise ValueError(f"truth {truth.shape} and imagined {imagined.shape} differ in shape")
    extra = {} if real_views is None else {"real_views": np.asarray(real_views)}
    np.savez_compressed(path, truth=truth, imagined=imagined, title=np.asarray(title), **extra)


def load_planning_arrays(path: str | Path) -> dict:
    """Read the ``.npz`` of :func:`save_planning_arrays`: keys ``truth``, ``imagined``, ``real_views`` (or None)
    and ``title``."""
    with np.load(path) as data:
        missing = [k for k in ("truth", "imagined") if k not in data]
        if missing:
            raise ValueError(f"{path}: missing arrays {missing} (need truth and imagined)")
        return {
            "truth": data["truth"],
            "imagined": data["imagined"],
            "real_views": data.get("real_views"),
            "title": str(data["title"]) if "title" in data else "",
        }
