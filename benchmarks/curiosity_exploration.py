"""Does KL curiosity pay off in another agent? Stock SAC against SAC + KL curiosity and SAC + TorchRL's RND.

MountainCarContinuous-v0 is the classic sparse-reward continuous-control task: the only positive reward (+100)
comes at the flag, every step costs 0.1·a², and an agent that never finds the flag learns to stand still. Each agent
is ``examples/curiosity_in_your_agent.py``'s pipeline (TorchRL's ``GymEnv``, ``Collector``, replay buffer and stock
``SACLoss``) with one bonus:

* ``sac``: none;
* ``kl``: the paper's curiosity, the KL of a one-latent world model, through ``KLCuriosityTransform`` on the replay
  buffer, normalised by its running standard deviation;
* ``kl_fourier``: the same, with the world model's prior fed 128 random Fourier features of (o_t, a_t), so that it
  does not extrapolate into states it has not seen;
* ``kl_fourier_state``: the same, with the features computed from o_t alone and a_t appended as it is, so that an
  action rarely taken in a familiar state is not novel (``fourier_action=False``);
* ``disagreement``: the same transform and keys, fed the variance of an ensemble of five next-observation
  predictors (``TransitionEnsemble``) instead of a KL;
* ``rnd``: TorchRL's ``RNDTransform`` / ``RNDLoss``, normalised the same way.

Same budget, same seeds, same networks. Per agent it reports the fraction of seeds that reach the goal, the step of
the first goal, and the state coverage (visited cells of a 20 × 20 position × velocity grid). Each run is written to
``<out>/runs/<agent>_seed<seed>.json`` as it ends, so a stopped benchmark resumes where it was. The summary goes to
``<out>/summary.json`` and ``<out>/summary.md``, the figure to ``<out>/coverage.png``.

Run (the measured tables are in docs/curiosity_tutorial.rst)::

    python benchmarks/curiosity_exploration.py --out <folder> --jobs 2

The setting under which KL curiosity met the 4-of-5 target on held-out seeds (tutorial, "Fifteen seeds with α from
0.1")::

    python benchmarks/curiosity_exploration.py --out <folder> --agents kl_fourier sac rnd --seeds 10 11 12 13 14 \
        --updates-per-step 1.0 --normalize-decay 0.99 --alpha-init 0.1 --threads 1 --jobs 2

``--replot`` rebuilds the summary and figure from the run files.
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import math
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from _cli import benchmark_parser, positive_int

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "curiosity_in_your_agent.py"
AGENTS = ("sac", "kl", "kl_fourier", "kl_fourier_state", "disagreement", "rnd")
LABELS = {
    "sac": "stock SAC",
    "kl": "SAC + KL curiosity",
    "kl_fourier": "SAC + KL curiosity, Fourier-feature prior",
    "kl_fourier_state": "SAC + KL curiosity, Fourier features of o_t only",
    "disagreement": "SAC + ensemble disagreement",
    "rnd": "SAC + RND (TorchRL)",
}


def load_example():
    """The example module (``examples/`` is not a package)."""
    spec = importlib.util.spec_from_file_location("curiosity_in_your_agent", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)
    spec.loader.exec_module(module)
    return module


def run_one(agent: str, seed: int, settings: dict, path: str) -> dict:
    """One run in a worker process; the record is written atomically to ``path`` before it is returned."""
    import torch

    torch.set_num_threads(settings.pop("threads"))
    example = load_example()
    start = time.perf_counter()
    record = example.run(agent=agent, seed=seed, **settings)
    record["seconds"] = time.perf_counter() - start
    tmp = Path(path).with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1))
    tmp.replace(path)
    return record


def summarise(records: list[dict], agents: list[str], steps: int) -> dict:
    """Per agent: seeds reaching the goal, steps to the first goal, final coverage (mean, sd, per seed)."""
    summary = {}
    for agent in agents:
        runs = sorted((r for r in records if r["agent"] == agent), key=lambda r: r["seed"])
        if not runs:
            continue
        firsts = [r["first_goal_step"] for r in runs if r["first_goal_step"] is not None]
        # KL agents: the raw KL of each newly collected batch over that of replayed batches, every 1,000 steps.
        ratios = [p["fresh_kl"] / p["replay_kl"] for r in runs for p in r["curve"] if p.get("replay_kl")]
        growing, flat = novelty_by_growth(runs)
        coverage = [r["visited_fraction"] for r in runs]
        summary[agent] = {
            "seeds": [r["seed"] for r in runs],
            "reached": len(firsts),
            "runs": len(runs),
            "first_goal_steps": [r["first_goal_step"] for r in runs],
            "median_first_goal": statistics.median(firsts) if firsts else None,
            "coverage_mean": statistics.fmean(coverage),
            "coverage_sd": statistics.stdev(coverage) if len(coverage) > 1 else 0.0,
            "coverage": coverage,
            "max_position_mean": statistics.fmean(r["max_position"] for r in runs),
            "goals": [r["goals"] for r in runs],
            "seconds_mean": statistics.fmean(r.get("seconds", math.nan) for r in runs),
            "mean_raw_bonus": statistics.fmean(r["mean_raw_bonus"] for r in runs),
            "mean_scaled_bonus": statistics.fmean(r["mean_scaled_bonus"] for r in runs),
            "novelty_ratio_median": statistics.median(ratios) if ratios else None,
            "novelty_ratio_max": max(ratios) if ratios else None,
            "novelty_ratio_above_3": sum(x > 3 for x in ratios) / len(ratios) if ratios else None,
            "novelty_ratio_growing_median": statistics.median(growing) if growing else None,
            "novelty_ratio_flat_median": statistics.median(flat) if flat else None,
            "flat_share": len(flat) / (len(flat) + len(growing)) if ratios else None,
            **temperature_by_outcome(runs),
        }
    summary["_steps"] = steps
    return summary


def novelty_by_growth(runs: list[dict]) -> tuple[list[float], list[float]]:
    """The fresh / replayed KL ratio of each 1,000-step window, split by whether the window visited a new cell.

    A curve point's ``fresh_kl`` is the mean over the batches collected since the previous point, so it pairs with
    the coverage gained between the two points. Where the bonus flags novelty, the windows that grew have the
    larger ratio; where the agent meets nothing new, the ratio sits near 1 whatever the signal could do.
    """
    growing: list[float] = []
    flat: list[float] = []
    for run in runs:
        for before, point in itertools.pairwise(run["curve"]):
            if point.get("replay_kl"):
                grew = point["visited_fraction"] > before["visited_fraction"]
                (growing if grew else flat).append(point["fresh_kl"] / point["replay_kl"])
    return growing, flat


#: a run that reached the goal at least this often is counted as exploiting it (the measured runs reached it either
#: at most twice or over fifty times)
EXPLOITED_GOALS = 10


def temperature_by_outcome(runs: list[dict]) -> dict:
    """SAC's final temperature α and policy entropy per run, with their medians over the runs that exploited the goal
    and over the rest.

    The entropy is SAC's estimate (the mean of -log π) over the updates before the last curve point. Records written
    before the run kept α, or the entropy, have none of it and are left out of its medians.
    """
    alphas = [r.get("final_alpha") for r in runs]
    entropies = [next((p["entropy"] for p in reversed(r["curve"]) if "entropy" in p), None) for r in runs]
    exploited = [r["goals"] >= EXPLOITED_GOALS for r in runs]

    def median(values: list[float | None], wanted: bool) -> float | None:
        kept = [v for v, e in zip(values, exploited, strict=True) if v is not None and e == wanted]
        return statistics.median(kept) if kept else None

    return {
        "final_alpha": alphas,
        "final_entropy": entropies,
        "alpha_exploited_median": median(alphas, True),
        "alpha_other_median": median(alphas, False),
        "entropy_exploited_median": median(entropies, True),
        "entropy_other_median": median(entropies, False),
        "exploited_runs": sum(a is not None and e for a, e in zip(alphas, exploited, strict=True)),
        "other_runs": sum(a is not None and not e for a, e in zip(alphas, exploited, strict=True)),
    }


def temperature_table(summary: dict) -> str:
    """SAC's final α and policy entropy, median, where the run exploited the goal against where it did not (see
    ``EXPLOITED_GOALS``). A tanh-squashed policy on [-1, 1] has at most the uniform distribution's entropy, log 2."""
    lines = [
        f"| agent | runs with ≥ {EXPLOITED_GOALS} goals | their final α (median) | their entropy (median) | other runs | "
        "their final α (median) | their entropy (median) |",
        "|---|---|---|---|---|---|---|",
    ]
    for agent, s in summary.items():
        if agent.startswith("_") or not s["exploited_runs"] + s["other_runs"]:
            continue
        lines.append(
            f"| {LABELS.get(agent, agent)} | {s['exploited_runs']} | {_cell(s['alpha_exploited_median'], '.3g')} | "
            f"{_cell(s.get('entropy_exploited_median'))} | {s['other_runs']} | "
            f"{_cell(s['alpha_other_median'], '.3g')} | {_cell(s.get('entropy_other_median'))} |"
        )
    return "\n".join(lines)


def table(summary: dict) -> str:
    """The summary as a Markdown table."""
    lines = [
        "| agent | reached the goal | first goal (median step; per seed) | coverage, mean ± sd | max position (mean) |",
        "|---|---|---|---|---|",
    ]
    for agent, s in summary.items():
        if agent.startswith("_"):
            continue
        per_seed = ", ".join("—" if f is None else f"{f:,}" for f in s["first_goal_steps"])
        median = "—" if s["median_first_goal"] is None else f"{s['median_first_goal']:,.0f}"
        lines.append(
            f"| {LABELS.get(agent, agent)} | {s['reached']}/{s['runs']} | {median} ({per_seed}) | "
            f"{100 * s['coverage_mean']:.1f} ± {100 * s['coverage_sd']:.1f} % | {s['max_position_mean']:+.3f} |"
        )
    return "\n".join(lines)


def novelty_table(summary: dict) -> str:
    """Why the KL does or does not point at new states: raw bonus, scaled bonus and the fresh / replayed KL ratio."""
    lines = [
        "| agent | raw bonus per step | scaled bonus per step | fresh / replayed KL: median | max | share > 3 "
        "| median where coverage grew | where it did not | windows without a new cell |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for agent, s in summary.items():
        if agent.startswith("_") or s["novelty_ratio_median"] is None:
            continue
        lines.append(
            f"| {LABELS.get(agent, agent)} | {s['mean_raw_bonus']:.3g} | {s['mean_scaled_bonus']:.3f} | "
            f"{s['novelty_ratio_median']:.2f} | {s['novelty_ratio_max']:.1f} | {100 * s['novelty_ratio_above_3']:.0f} % | "
            f"{_cell(s.get('novelty_ratio_growing_median'))} | {_cell(s.get('novelty_ratio_flat_median'))} | "
            f"{100 * s.get('flat_share', math.nan):.0f} % |"
        )
    return "\n".join(lines)


def _cell(value: float | None, spec: str = ".2f") -> str:
    """A table cell: the value in ``spec``, or a dash where there is none."""
    return "—" if value is None else format(value, spec)


def plot(records: list[dict], agents: list[str], path: Path) -> None:
    """Coverage against env steps, one thin line per seed, a cross at each first goal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, agent in enumerate(agents):
        color = f"C{i}"
        runs = [r for r in records if r["agent"] == agent]
        for j, r in enumerate(runs):
            steps = [p["step"] for p in r["curve"]]
            ax.plot(
                steps,
                [100 * p["visited_fraction"] for p in r["curve"]],
                color=color,
                lw=1,
                alpha=0.7,
                label=LABELS.get(agent, agent) if j == 0 else None,
            )
            first = r["first_goal_step"]
            if first is not None:
                reached = [p for p in r["curve"] if p["step"] >= first]
                if reached:
                    ax.plot(first, 100 * reached[0]["visited_fraction"], "x", color=color, ms=8)
    ax.set_xlabel("env steps")
    ax.set_ylabel("visited cells of the 20 × 20 grid (%)")
    ax.set_title("MountainCarContinuous-v0: coverage per seed (× = first goal)")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    parser = benchmark_parser(__doc__, threads=1)
    parser.add_argument("--out", type=Path, required=True, help="results folder (resumed if it holds runs)")
    parser.add_argument("--agents", nargs="+", choices=AGENTS, default=list(AGENTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=positive_int, default=30_000, help="env steps per run")
    parser.add_argument("--updates-per-step", type=float, default=0.5, help="SAC updates per env step")
    parser.add_argument("--coefficient", type=float, default=1.0, help="bonus weight, in units of its running sd")
    parser.add_argument(
        "--normalize-decay",
        type=float,
        default=1.0,
        help="forgetting factor of the world-model bonuses' running scale (KLCuriosity's normalize_decay)",
    )
    parser.add_argument("--gamma", type=float, default=0.99, help="discount of SAC's value target (every agent)")
    parser.add_argument(
        "--target-entropy",
        type=float,
        default=None,
        help="SAC's target entropy, every agent (default: TorchRL's, minus the action dimension, i.e. -1)",
    )
    parser.add_argument(
        "--alpha-init", type=float, default=1.0, help="SAC's initial temperature α, every agent (TorchRL's default: 1)"
    )
    parser.add_argument(
        "--action-noise",
        type=float,
        default=0.0,
        help="sd of temporally correlated (Ornstein-Uhlenbeck) noise on the collected actions, every agent; 0: none",
    )
    parser.add_argument("--noise-steps", type=float, default=25.0, help="the noise's correlation time, env steps")
    parser.add_argument("--init-random-frames", type=positive_int, default=1000)
    parser.add_argument("--jobs", type=positive_int, default=2, help="runs in parallel (one process each)")
    parser.add_argument("--replot", action="store_true", help="only rebuild the summary and figure")
    args = parser.parse_args(argv)
    example = load_example()
    example.check_cli_settings(parser, args)
    runs_dir = args.out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    settings = {
        "steps": args.steps,
        "updates_per_step": args.updates_per_step,
        "coefficient": args.coefficient,
        "gamma": args.gamma,
        "init_random_frames": args.init_random_frames,
    }
    if args.normalize_decay != 1.0:  # only then, so that folders measured before the option still resume
        settings["normalize_decay"] = args.normalize_decay
    if args.target_entropy is not None:  # the same
        settings["target_entropy"] = args.target_entropy
    if args.alpha_init != 1.0:  # the same
        settings["alpha_init"] = args.alpha_init
    if args.action_noise > 0:  # the same
        settings["action_noise"], settings["noise_steps"] = args.action_noise, args.noise_steps
    settings_path = args.out / "settings.json"
    if settings_path.exists() and json.loads(settings_path.read_text()) != settings:
        parser.error(f"{settings_path} holds other settings; use a new --out folder")
    settings_path.write_text(json.dumps(settings, indent=1))

    start = time.perf_counter()
    todo = [(a, s) for s in args.seeds for a in args.agents if not (runs_dir / f"{a}_seed{s}.json").exists()]
    if todo and not args.replot:
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=get_context("spawn")) as pool:
            futures = {
                pool.submit(
                    run_one, a, s, {**settings, "threads": args.threads}, str(runs_dir / f"{a}_seed{s}.json")
                ): (a, s)
                for a, s in todo
            }
            for future in futures:
                record = future.result()
                print(f"{example.describe(record)} ({record['seconds']:.0f} s)", flush=True)
    records = [json.loads(p.read_text()) for p in sorted(runs_dir.glob("*.json"))]
    records = [r for r in records if r["agent"] in args.agents and r["seed"] in args.seeds]
    summary = summarise(records, args.agents, args.steps)
    summary["_wall_seconds"] = time.perf_counter() - start
    previous = args.out / "summary.json"
    if args.replot and previous.exists():  # a replot keeps the wall time of the run that measured
        summary["_wall_seconds"] = json.loads(previous.read_text()).get("_wall_seconds", summary["_wall_seconds"])
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    text = table(summary)
    for extra in (novelty_table(summary), temperature_table(summary)):
        if extra.count("\n") > 1:  # a header alone: no agent has the figures
            text += "\n\n" + extra
    (args.out / "summary.md").write_text(text + "\n")
    plot(records, args.agents, args.out / "coverage.png")
    print(f"\nMountainCarContinuous-v0, {args.steps:,} env steps per run, seeds {args.seeds}:\n{text}")
    print(f"wall time {summary['_wall_seconds']:.0f} s; figure: {args.out / 'coverage.png'}")
    return summary


if __name__ == "__main__":
    main()
