"""Command line of the analyses: ``python -m torchrl_cdd.analysis <command> ...``.

Commands:

``figures --runs FOLDER --out DIR``
    Draws every figure the folder allows. Each subfolder of FOLDER is a condition holding its runs (any directory
    with an ``episodes.csv``, at any depth, e.g. a Hydra multirun). Per condition: learned vs unlearned (and
    combined) success per verb (Fig. 4 style). Across conditions: unlearned, learned and combined success per
    verb (Fig. 3 style). With exception runs: the exception curves with the U-shape lines (Fig. 7), the score
    comparison and the Welch test (the exception and control conditions are found by name, a name containing
    "pseudo" or "control" being the control, or named with ``--exceptions`` / ``--control``). Every
    ``command_latents*.npz`` under FOLDER gives a PCA figure (Figs. 5, 8) and every ``mental_planning*.npz`` a
    planning strip (Fig. 6).
``u-shape --exceptions FOLDER --control FOLDER``
    Prints every robot's U-shape score (reference_code.rst §5.1; window 10,000) and the one-tailed Welch t-test.
``pca --latents FILE.npz --out DIR``
    The three PCA panels of saved command latents; ``--tensorboard LOGDIR`` also writes the projector files.
``planning --arrays FILE.npz --out DIR``
    The mental-planning strip of a saved rollout and its per-step imagined-vs-real vision error.
``collect-latents --checkpoint RUN/checkpoints/last.pt --out FILE.npz``
    Runs the trained agent on every goal of its vocabulary (``--episodes-per-goal`` 5, two distinct objects, a
    fresh belief per episode) and saves the command latents for ``pca`` (reference_code.rst §5.2).
``plan --checkpoint RUN/checkpoints/last.pt --goal "touch the top yellow pillar" --out DIR``
    Mental planning from a checkpoint (paper Fig. 6): writes ``DIR/mental_planning.npz`` and the strip, and
    prints the per-step imagined-vs-real vision error.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from torchrl_cdd.analysis.curves import (
    ConditionCurves,
    Run,
    condition_curves,
    exception_curves,
    load_conditions,
    load_runs,
)
from torchrl_cdd.analysis.figures import (
    PAPER_UNLEARNED,
    imagined_vision_error,
    load_planning_arrays,
    plot_command_pca,
    plot_condition_comparison,
    plot_exception_curves,
    plot_learned_vs_unlearned,
    plot_mental_planning,
    plot_u_scores,
    save_figure,
)
from torchrl_cdd.analysis.pca import CommandLatents, command_latent_pca, write_embedding
from torchrl_cdd.analysis.u_shape import UShapeResult, WelchResult, u_shape_score, welch_test
from torchrl_cdd.analysis.verbs import verb_table
from torchrl_cdd.arguments import positive_int, seed_int
from torchrl_cdd.language import Goal, paper_exceptions

if TYPE_CHECKING:  # the trainers are imported only by the commands that run an agent
    from torchrl_cdd.trainers.trained_agent import LoadedAgent

__all__ = ["main", "build_parser", "score_runs"]


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in text).strip("_") or "figure"


def score_runs(runs: Sequence[Run], *, window: int = 10_000) -> tuple[list[np.ndarray], list[UShapeResult]]:
    """Each run's exception curve (rolling window ``window``) and its U-shape score (reference_code.rst §5.1)."""
    _, curves = exception_curves(runs, window=window)
    return curves, [u_shape_score(c) for c in curves]


def _score_table(label: str, runs: Sequence[Run], results: Sequence[UShapeResult]) -> str:
    lines = [
        f"{label} ({len(runs)} robots)",
        f"  {'robot':<24} {'score':>6} {'impr.':>6} {'depth':>6} {'width':>6}  i_L/i_M/i_R",
    ]
    for run, r in zip(runs, results, strict=True):
        idx = "/".join(str(i) for i in r.indices) if r.indices else f"- ({r.reason})"
        lines.append(f"  {run.name:<24} {r.score:6.3f} {r.improvement:6.3f} {r.depth:6.3f} {r.width:6.3f}  {idx}")
    return "\n".join(lines)


def _u_shape_report(
    exc_runs: Sequence[Run], ctrl_runs: Sequence[Run], window: int, labels: tuple[str, str]
) -> tuple[dict, list[np.ndarray], list[UShapeResult], list[np.ndarray], list[UShapeResult], WelchResult | None]:
    exc_curves, exc_results = score_runs(exc_runs, window=window)
    ctrl_curves, ctrl_results = score_runs(ctrl_runs, window=window) if ctrl_runs else ([], [])
    welch = None
    if len(exc_results) >= 2 and len(ctrl_results) >= 2:
        welch = welch_test([r.score for r in exc_results], [r.score for r in ctrl_results])
    report = {
        "window": window,
        labels[0]: [{"robot": run.name, **_result_dict(r)} for run, r in zip(exc_runs, exc_results, strict=True)],
        labels[1]: [{"robot": run.name, **_result_dict(r)} for run, r in zip(ctrl_runs, ctrl_results, strict=True)],
        "welch": None if welch is None else {k: v for k, v in welch.__dict__.items()},
    }
    return report, exc_curves, exc_results, ctrl_curves, ctrl_results, welch


def _result_dict(r: UShapeResult) -> dict:
    return {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in r.__dict__.items()}


def _cmd_u_shape(args: argparse.Namespace) -> int:
    exc_runs, ctrl_runs = load_runs(args.exceptions), load_runs(args.control)
    labels = ("exceptions", "control")
    report, exc_curves, exc_results, ctrl_curves, ctrl_results, welch = _u_shape_report(
        exc_runs, ctrl_runs, args.window, labels
    )
    print(f"U-shape scores (reference_code.rst §5.1), exception curves rolled over {args.window} episodes")
    print(_score_table(f"exceptions: {args.exceptions}", exc_runs, exc_results))
    print(_score_table(f"control: {args.control}", ctrl_runs, ctrl_results))
    if welch is None:
        print("Welch t-test: needs at least 2 robots per group")
    else:
        print(welch.summary("exceptions", "control"))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "u_shape.json").write_text(json.dumps(report, indent=2))
        written = save_figure(
            plot_exception_curves(
                exc_curves,
                ctrl_curves,
                exception_results=exc_results,
                control_results=ctrl_results,
                names=([r.name for r in exc_runs], [r.name for r in ctrl_runs]),
            ),
            out / "exception_curves",
            formats=args.formats,
        )
        written += save_figure(
            plot_u_scores([r.score for r in exc_results], [r.score for r in ctrl_results], welch),
            out / "u_shape_scores",
            formats=args.formats,
        )
        print("wrote " + ", ".join(str(p) for p in [out / "u_shape.json", *written]))
    return 0


def _pair_exception_conditions(
    conditions: dict[str, ConditionCurves], exceptions: str | None, control: str | None
) -> tuple[str | None, str | None, str]:
    with_exc = [n for n, c in conditions.items() if c.has_exceptions]
    for flag, name in (("--exceptions", exceptions), ("--control", control)):
        if name is not None and name not in conditions:
            raise ValueError(f"{flag} {name!r} is not among the conditions drawn: {sorted(conditions)}")
    if exceptions is None:
        cands = [n for n in with_exc if not any(w in n.lower() for w in ("pseudo", "control")) and n != control]
        exceptions = cands[0] if len(cands) == 1 else None
        if len(cands) > 1:
            return None, None, f"several exception conditions {cands}: choose one with --exceptions"
    if control is None:
        cands = [n for n in with_exc if any(w in n.lower() for w in ("pseudo", "control")) and n != exceptions]
        control = cands[0] if len(cands) == 1 else None
        if len(cands) > 1:
            return exceptions, None, f"several control conditions {cands}: choose one with --control"
    return exceptions, control, ""


def _conditions_to_draw(root: Path, names: Sequence[str] | None) -> dict[str, list[Run]]:
    """The runs of each condition under ``root`` (only ``names``, if given) that have episodes."""
    found = load_conditions(root)
    unknown = sorted(set(names or ()) - set(found))
    if unknown:
        raise ValueError(f"no condition {', '.join(map(repr, unknown))} under {root} (its conditions: {sorted(found)})")
    runs_by_condition = {}
    for name, runs in found.items():
        if names and name not in names:
            continue
        for r in runs:
            if not len(r.episodes):
                print(f"skipping {r.path}: episodes.csv has no rows yet")
        kept = [r for r in runs if len(r.episodes)]
        if kept:
            runs_by_condition[name] = kept
    if not runs_by_condition:
        raise ValueError(f"no run under {root} has any episode yet")
    return runs_by_condition


def _exception_figures(
    args: argparse.Namespace,
    conditions: dict[str, ConditionCurves],
    runs_by_condition: dict[str, list[Run]],
    out: Path,
) -> list[Path]:
    """Paper Fig. 7 and the U-shape statistics, where a condition has the exception swap."""
    exc_name, ctrl_name, note = _pair_exception_conditions(conditions, args.exceptions, args.control)
    if note:
        print(note)
    if exc_name is None:
        return []
    labels = (exc_name, ctrl_name or "control")
    ctrl_runs = runs_by_condition[ctrl_name] if ctrl_name else []
    report, exc_curves, exc_results, ctrl_curves, ctrl_results, welch = _u_shape_report(
        runs_by_condition[exc_name], ctrl_runs, args.u_window, labels
    )
    print(_score_table(f"U-shape scores, {exc_name}", runs_by_condition[exc_name], exc_results))
    if ctrl_name:
        print(_score_table(f"U-shape scores, {ctrl_name}", ctrl_runs, ctrl_results))
    if welch is not None:
        print(welch.summary(exc_name, ctrl_name or "control"))
    (out / "u_shape.json").write_text(json.dumps(report, indent=2))
    written = [out / "u_shape.json"]
    fig = plot_exception_curves(
        exc_curves,
        ctrl_curves,
        exception_results=exc_results,
        control_results=ctrl_results if ctrl_name else None,
        labels=labels,
        names=([r.name for r in runs_by_condition[exc_name]], [r.name for r in ctrl_runs]),
    )
    written += save_figure(fig, out / "exception_curves", formats=args.formats)
    if ctrl_name:
        fig = plot_u_scores([r.score for r in exc_results], [r.score for r in ctrl_results], welch, labels=labels)
        written += save_figure(fig, out / "u_shape_scores", formats=args.formats)
    return written


def _saved_array_figures(root: Path, out: Path, formats: Sequence[str]) -> list[Path]:
    """Paper Figs. 5, 6 and 8 from the command latents and mental plans saved under ``root``."""
    written: list[Path] = []
    exception_goals = tuple(paper_exceptions().goals)
    for path in sorted(root.rglob("command_latents*.npz")):
        latents = CommandLatents.load(path)
        rel = path.relative_to(root).with_suffix("")
        lowered = str(rel).lower()
        is_swap = "exception" in lowered and not any(w in lowered for w in ("pseudo", "control"))
        highlight = exception_goals if is_swap else ()
        fig = plot_command_pca(command_latent_pca(latents), title=f"{rel}", highlight=highlight)
        written += save_figure(fig, out / f"pca_{_slug(str(rel))}", formats=formats)
    for path in sorted(root.rglob("mental_planning*.npz")):
        arrays = load_planning_arrays(path)
        rel = path.relative_to(root).with_suffix("")
        error = imagined_vision_error(arrays["imagined"], arrays["truth"])
        print(f"{rel}: imagined-vs-real vision MSE per step {np.array2string(error, precision=4)}")
        fig = plot_mental_planning(
            arrays["truth"], arrays["imagined"], arrays["real_views"], title=arrays["title"] or str(rel)
        )
        written += save_figure(fig, out / f"planning_{_slug(str(rel))}", formats=formats)
    return written


def _cmd_figures(args: argparse.Namespace) -> int:
    root, out = Path(args.runs), Path(args.out)
    written: list[Path] = []
    runs_by_condition = _conditions_to_draw(root, args.conditions)
    for flag, name in (("--exceptions", args.exceptions), ("--control", args.control)):
        if name is not None and name not in runs_by_condition:
            raise ValueError(f"{flag} {name!r} is not among the conditions drawn: {sorted(runs_by_condition)}")
    out.mkdir(parents=True, exist_ok=True)
    conditions = {
        name: condition_curves(runs, name=name, window=args.window, exception_window=args.exception_window)
        for name, runs in runs_by_condition.items()
    }
    for name, cond in conditions.items():
        print(f"condition {name}: {len(cond.seeds)} robots, epochs 0-{int(cond.epochs[-1])}, verbs {cond.verbs}")
        fig = plot_learned_vs_unlearned(cond, level=args.level, combine=args.combine)
        written += save_figure(fig, out / f"success_{_slug(name)}", formats=args.formats)
    for group in ("unlearned", "learned", "combined"):
        marks = {"all": PAPER_UNLEARNED} if args.paper_marks and group == "unlearned" else None
        fig = plot_condition_comparison(
            list(conditions.values()), group=group, level=args.level, combine=args.combine, marks=marks
        )
        written += save_figure(fig, out / f"{group}_by_condition", formats=args.formats)
    (out / "per_verb.md").write_text(verb_table(runs_by_condition, block=args.block))
    written.append(out / "per_verb.md")
    written += _exception_figures(args, conditions, runs_by_condition, out)
    written += _saved_array_figures(root, out, args.formats)
    print(f"wrote {len(written)} files to {out}")
    for p in written:
        print(f"  {p}")
    return 0


def _cmd_pca(args: argparse.Namespace) -> int:
    latents = CommandLatents.load(args.latents)
    result = command_latent_pca(latents, random_state=args.random_state)
    highlight = tuple(Goal.parse(text) for text in args.highlight)
    out = Path(args.out)
    written = save_figure(
        plot_command_pca(result, title=args.title, highlight=highlight), out / "command_pca", formats=args.formats
    )
    evr = result.explained_variance_ratio
    print(f"{len(latents)} points, {latents.points.shape[1]}-D; explained variance PC1 {evr[0]:.3f}, PC2 {evr[1]:.3f}")
    for agreement in result.order_agreement("verb", "colour"):
        print(agreement.summary())
    if args.tensorboard:
        write_embedding(args.tensorboard, latents)
        print(f"embedding written to TensorBoard log dir {args.tensorboard}")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _cmd_planning(args: argparse.Namespace) -> int:
    arrays = load_planning_arrays(args.arrays)
    error = imagined_vision_error(arrays["imagined"], arrays["truth"])
    print("step  vision MSE (imagined vs real)")
    for t, e in enumerate(error):
        print(f"{t:4d}  {e:.5f}")
    print(f"mean  {error.mean():.5f}")
    fig = plot_mental_planning(
        arrays["truth"], arrays["imagined"], arrays["real_views"], title=arrays["title"], show_depth=args.depth
    )
    written = save_figure(fig, Path(args.out) / "mental_planning", formats=args.formats)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _with_threads(command):
    """Run a model command with ``--threads`` torch CPU threads, restoring the previous setting afterwards."""

    def run(args: argparse.Namespace) -> int:
        import torch

        before = torch.get_num_threads()
        if args.threads is not None:
            torch.set_num_threads(args.threads)
        try:
            return command(args)
        finally:
            torch.set_num_threads(before)

    return run


def _load_agent(args: argparse.Namespace) -> LoadedAgent:
    """The agent of ``--checkpoint``, or the shipped robot for ``--pretrained`` (:mod:`torchrl_cdd.pretrained`)."""
    from torchrl_cdd.pretrained import robot_weights
    from torchrl_cdd.trainers.checkpoint import CheckpointError
    from torchrl_cdd.trainers.trained_agent import load_agent

    try:
        return load_agent(robot_weights() if args.pretrained else args.checkpoint)
    except CheckpointError as err:
        raise ValueError(str(err)) from err


def _agent_source(p: argparse.ArgumentParser) -> None:
    """What both commands that run a trained agent take: ``--checkpoint PATH`` or ``--pretrained`` (one of them),
    ``--deterministic`` and ``--threads``."""
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="a run's checkpoint or weights file, or its run directory")
    source.add_argument("--pretrained", action="store_true", help="the robot shipped in the package")
    p.add_argument("--deterministic", action="store_true", help="act with tanh(mean) instead of sampling")
    p.add_argument(
        "--threads",
        type=positive_int,
        default=1,
        help="torch CPU threads (1: the one-step model calls are fastest on one)",
    )


def _cmd_collect_latents(args: argparse.Namespace) -> int:
    import time

    from torchrl_cdd.analysis.composition import collect_command_latents

    loaded = _load_agent(args)
    goals = loaded.vocabulary.goals("all")
    print(
        f"checkpoint {loaded.path} (epoch {loaded.epoch}, vocabulary {loaded.vocabulary.name}): "
        f"{len(goals)} goals x {args.episodes_per_goal} episodes"
    )

    def progress(done: int, total: int, goal: Goal) -> None:
        if done == total or done % max(1, total // 10) == 0:
            print(f"  {done}/{total} goals ({goal.text})", flush=True)

    start = time.perf_counter()
    data = collect_command_latents(
        loaded,
        episodes_per_goal=args.episodes_per_goal,
        seed=args.seed,
        deterministic=args.deterministic,
        max_steps=args.max_steps,
        progress=progress,
    )
    elapsed = time.perf_counter() - start
    path = data.save(args.out)
    distinct = bool(np.all(np.any(data.objects[:, 0] != data.objects[:, 1], axis=1)))
    print(
        f"{len(data.latents)} points ({data.latents.points.shape[1]}-D) from {len(data.steps)} episodes in "
        f"{elapsed:.1f} s; success {data.success.mean():.1%}; two distinct objects in every episode: {distinct}"
    )
    print(f"wrote {path}")
    return 0


def _cmd_plan(args: argparse.Namespace) -> int:
    from torchrl_cdd.analysis.planning import mental_plan

    loaded = _load_agent(args)
    plan = mental_plan(
        loaded,
        Goal.parse(args.goal),
        seed=args.seed,
        feed=args.feed,
        deterministic=args.deterministic,
        max_steps=args.max_steps,
        view_size=args.view_size,
    )
    out = Path(args.out)
    path = plan.save(out / "mental_planning.npz")
    written = save_figure(plan.figure(show_depth=args.depth), out / "mental_planning", formats=args.formats)
    print(plan.title)
    print("step  vision MSE (imagined vs real)")
    for t, e in enumerate(plan.error):
        print(f"{t:4d}  {e:.5f}")
    print(f"mean over steps 1-{plan.steps}: {plan.error[1:].mean():.5f}" if plan.steps else "no steps")
    print("wrote " + ", ".join(str(p) for p in [path, *written]))
    return 0


def _formats(p: argparse.ArgumentParser) -> None:
    p.add_argument("--formats", nargs="+", default=["png", "svg"], choices=["png", "svg", "pdf"])


def _add_figures_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figures", help="draw every figure a folder of runs allows")
    p.add_argument("--runs", required=True, help="folder of conditions (subfolders) holding runs")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--window", type=positive_int, default=500, help="rolling window of the success curves (500)")
    p.add_argument("--exception-window", type=positive_int, default=3000, help="window of the exception curves (3000)")
    p.add_argument("--u-window", type=positive_int, default=10_000, help="window of the U-shape input (10000)")
    p.add_argument("--level", type=float, default=0.99, help="band level across robots (0.99)")
    p.add_argument(
        "--combine",
        choices=["seeds", "quantiles"],
        default="seeds",
        help="combined curve: per robot, then band (seeds) or the reference's mean of quantiles",
    )
    p.add_argument("--exceptions", help="the condition with the exception swap")
    p.add_argument("--control", help="the pseudo-exception control condition")
    p.add_argument("--conditions", nargs="+", help="draw only these conditions (subfolder names; default: all)")
    p.add_argument(
        "--paper-marks", action="store_true", help="mark the paper's unlearned-goal success on the comparison's 'all'"
    )
    p.add_argument(
        "--block", type=positive_int, default=1000, help="per_verb.md: the learned goals' last epochs (1000)"
    )
    _formats(p)
    p.set_defaults(func=_cmd_figures)


def _add_agent_commands(sub: argparse._SubParsersAction) -> None:
    """The two commands that run a trained agent: ``collect-latents`` and ``plan``."""
    p = sub.add_parser("collect-latents", help="command latents of a trained agent over every goal (for pca)")
    _agent_source(p)
    p.add_argument("--out", required=True, help="the .npz to write")
    p.add_argument("--episodes-per-goal", type=positive_int, default=5, help="episodes per goal (5)")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--max-steps", type=positive_int, default=None, help="episode step limit (the run's, 30)")
    p.set_defaults(func=_with_threads(_cmd_collect_latents))

    p = sub.add_parser("plan", help="mental planning from a checkpoint (Fig. 6)")
    _agent_source(p)
    p.add_argument("--goal", required=True, help='the command, e.g. "touch the top yellow pillar"')
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=seed_int, default=0, help="seeds the scene and the agent's draws")
    p.add_argument("--max-steps", type=positive_int, default=None, help="step limit (the run's, 30)")
    p.add_argument("--feed", choices=["imagined", "real"], default="imagined", help="imagined (Fig. 6) or real inputs")
    p.add_argument("--view-size", type=positive_int, default=128, help="side of the shoulder views (128)")
    p.add_argument("--depth", action="store_true", help="add the depth rows")
    _formats(p)
    p.set_defaults(func=_with_threads(_cmd_plan))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m torchrl_cdd.analysis", description="Figures and statistics of torchrl-cdd training runs."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_figures_command(sub)
    p = sub.add_parser("u-shape", help="U-shape scores and the one-tailed Welch t-test")
    p.add_argument("--exceptions", required=True, help="folder of the exception runs")
    p.add_argument("--control", required=True, help="folder of the pseudo-exception control runs")
    p.add_argument("--window", type=positive_int, default=10_000, help="rolling window of the exception curves (10000)")
    p.add_argument("--out", help="also write u_shape.json and the figures here")
    _formats(p)
    p.set_defaults(func=_cmd_u_shape)

    p = sub.add_parser("pca", help="PCA panels of saved command latents")
    p.add_argument("--latents", required=True, help=".npz with points, verb, colour, shape")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--title", default="")
    p.add_argument("--highlight", nargs="*", default=[], help='goals to circle, e.g. "watch magenta pillar"')
    p.add_argument("--random-state", type=int, default=42)
    p.add_argument("--tensorboard", help="also write the embedding projector files to this log dir")
    _formats(p)
    p.set_defaults(func=_cmd_pca)

    p = sub.add_parser("planning", help="mental-planning strip and per-step vision error")
    p.add_argument("--arrays", required=True, help=".npz with truth, imagined (and real_views, title)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--depth", action="store_true", help="add the depth rows")
    _formats(p)
    p.set_defaults(func=_cmd_planning)

    _add_agent_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
