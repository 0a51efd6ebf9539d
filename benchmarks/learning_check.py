"""Does the agent learn? A reduced but honest setting that fits in about an hour on a 2-core CPU.

Setting: a small vocabulary (red/green x pillar/pole with the verbs watch and be near; 8 goals, 4 of them learned),
two objects per scene (the distractor is another object of the vocabulary), the full agent with all curiosity and
every other hyperparameter at the paper's value. ``--verbs`` keeps a subset of the verbs (``--verbs "be near"``: 2
learned goals, 2 unlearned), ``--alpha-init`` sets the initial entropy temperature (default: the paper's, 1/4 for
the summed log-prob), ``--curiosity`` the curiosity level (default all), ``--updates-per-epoch`` the gradient
updates per episode (the paper: 1) and ``--precision bf16`` runs the world model's forward under bf16 autocast.

The script trains (resuming from ``--out`` if a run with the same settings is there), then measures a uniformly
random policy on the same learned goals and environment and prints, per block of epochs, the success rate on the
learned goals, its 95% interval, and the one-sided binomial p-value of that block against the random rate (the upper
end of its 95% interval, so the random estimate's own noise does not help the agent); then the
periodic generalisation test on the unlearned goals, the entropy temperature α, the policy entropy and the mean Q of
the policy's actions. ``--report-only`` prints that table for a run in ``--out`` (finished or not) without training.

    python benchmarks/learning_check.py --threads 1 --epochs 5000 --verbs "be near" --out outputs/lc_paper
    python benchmarks/learning_check.py --threads 1 --epochs 5000 --verbs "be near" --alpha-init 0.02 --out outputs/lc_alpha

Measured on the 2-core CPU (the two runs side by side, about 45 minutes): with the paper's α the success on the
learned goals goes from the random policy's 0.07-0.09 to 0.23 by epochs 4,501-5,000; with ``--alpha-init 0.02`` to
0.92 by epochs 3,001-3,500 and 0.996 by 4,501-5,000 (seed 0; with ``--seed 1`` that setting stayed below the random
policy for 1,968 epochs, and learned with ``--curiosity none``). docs/training.rst explains the differences (the
entropy temperature's schedule, the curiosity) with ``benchmarks/learning_probe.py``.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

import numpy as np
import torch
from _cli import nonnegative_int, positive_int

from torchrl_cdd.fidelity import FIDELITY_MODES
from torchrl_cdd.language import VERBS, Goal, Vocabulary, restrict_verbs
from torchrl_cdd.trainers import CDDTrainingRun, make_env

VOCABULARY = Vocabulary.custom(
    ["watch red pillar", "watch green pole", "be near green pillar", "be near red pole"],
    name="learning_check",
    verbs=(0, 1),
    colours=(0, 1),
    shapes=(0, 1),
)


def learning_check_vocabulary(verbs: list[str] | None = None) -> Vocabulary:
    """The check's vocabulary, restricted to ``verbs`` (names or indices) when given."""
    return VOCABULARY if not verbs else restrict_verbs(VOCABULARY, verbs)


def random_policy_success(
    episodes: int, seed: int, vocabulary: Vocabulary = VOCABULARY, fidelity: str = "reference", split: str = "train"
) -> dict[str, float]:
    """Success of uniformly random actions on the learned (``split="train"``) or unlearned (``"test"``) goals of
    ``vocabulary``, per verb (in the arena of ``fidelity``)."""
    env = make_env(vocabulary=vocabulary, split=split, seed=seed, fidelity=fidelity)
    wins: dict[str, list[int]] = {}
    for _ in range(episodes):
        td = env.reset()
        rollout = env.rollout(30, tensordict=td, auto_reset=False, break_when_any_done=True)
        goal = Goal.from_tokens(td["command"].tolist())
        wins.setdefault(VERBS[goal.verb], []).append(int(rollout["next", "success"].any()))
    env.close()
    return {k: float(np.mean(v)) for k, v in wins.items()}


def binomial_tail(successes: int, trials: int, p: float) -> float:
    """P(X >= successes) for X ~ Binomial(trials, p): how likely a random policy does at least this well."""
    if successes <= 0:
        return 1.0
    return float(sum(math.comb(trials, k) * p**k * (1 - p) ** (trials - k) for k in range(successes, trials + 1)))


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson score interval of a success rate."""
    if trials == 0:
        return float("nan"), float("nan")
    p = successes / trials
    denom = 1 + z**2 / trials
    centre = (p + z**2 / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2)) / denom
    return centre - half, centre + half


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--epochs", type=positive_int, default=5000)
    parser.add_argument("--seed", type=nonnegative_int, default=0)
    parser.add_argument("--verbs", nargs="+", default=None, help='keep these verbs, e.g. --verbs "be near"')
    parser.add_argument("--alpha-init", type=float, default=None, help="initial α (default: the paper's, 0.25)")
    parser.add_argument("--updates-per-epoch", type=positive_int, default=1)
    parser.add_argument("--curiosity", choices=("all", "sensory_motor", "none"), default="all")
    parser.add_argument("--block", type=positive_int, default=500, help="epochs per row of the table")
    parser.add_argument("--random-episodes", type=positive_int, default=600)
    parser.add_argument("--out", type=Path, default=Path("outputs/learning_check"))
    parser.add_argument("--threads", type=nonnegative_int, default=0, help="torch threads (0: leave the default)")
    parser.add_argument(
        "--fidelity", choices=FIDELITY_MODES, default="reference", help="reference (default) or improved"
    )
    parser.add_argument(
        "--precision", choices=("fp32", "bf16"), default="fp32", help="the world model's forward (optim.precision)"
    )
    parser.add_argument("--report-only", action="store_true", help="do not train: report the run in --out as it is")
    args = parser.parse_args()
    if args.alpha_init is not None and not args.alpha_init > 0:
        parser.error(f"--alpha-init must be positive, got {args.alpha_init}")
    if args.threads:
        torch.set_num_threads(args.threads)
    vocabulary = learning_check_vocabulary(args.verbs)

    t0 = time.time()
    if args.report_only:
        if not (args.out / "episodes.csv").exists():
            parser.error(f"--report-only: no run in {str(args.out)!r} (no episodes.csv)")
        report(args, vocabulary, training=None)
        return
    run = CDDTrainingRun(
        args.out,
        epochs=args.epochs,
        seed=args.seed,
        vocabulary=vocabulary,
        alpha_init=args.alpha_init,
        updates_per_epoch=args.updates_per_epoch,
        curiosity=args.curiosity,
        fidelity=args.fidelity,
        precision=args.precision,
        sweep_every=0,
        strip_every=0,
        checkpoint_every=500,
        keep_every=0,
        progress_bar=False,
    )
    start_epoch = run.counter.epoch
    run.train()
    report(args, vocabulary, training=(start_epoch, run.counter.epoch, time.time() - t0))


def report(args: argparse.Namespace, vocabulary: Vocabulary, training: tuple[int, int, float] | None) -> None:
    """Print the run's learning curve in blocks next to a freshly measured random policy."""
    random_rates = random_policy_success(
        args.random_episodes, seed=args.seed + 7, vocabulary=vocabulary, fidelity=args.fidelity
    )
    verbs = sorted(random_rates)
    p_random = float(np.mean([random_rates[v] for v in verbs]))  # learned goals are sampled uniformly
    # compare against the upper end of the random rate's 95% interval: its own sampling error favours no one
    p_random_high = wilson_interval(round(p_random * args.random_episodes), args.random_episodes)[1]

    with (args.out / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    with (args.out / "scalars.csv").open() as f:
        scalars: dict[str, list[tuple[int, float]]] = {}
        for r in csv.DictReader(f):
            scalars.setdefault(r["tag"], []).append((int(r["epoch"]), float(r["value"])))
    train = [r for r in rows if r["phase"] == "train"]
    test = [r for r in rows if r["phase"] == "test"]
    print(
        f"vocabulary {vocabulary.name}: learned goals "
        + ", ".join(g.text for g in vocabulary.goals("train"))
        + f"; curiosity {args.curiosity}, alpha_init {args.alpha_init if args.alpha_init is not None else 'paper (0.25)'}, "
        f"updates/epoch {args.updates_per_epoch}, precision {args.precision}, seed {args.seed}"
    )
    if training is not None:
        start, end, seconds = training
        print(f"trained epochs {start}..{end} in {seconds / 60:.1f} min ({seconds / max(end - start, 1):.3f} s/epoch)")
    print(
        f"random policy on the learned goals ({args.random_episodes} episodes): "
        + ", ".join(f"{k} {v:.3f}" for k, v in random_rates.items())
        + f"; overall {p_random:.3f} (95% upper bound {p_random_high:.3f}, used for the p-values)"
    )

    def at(tag: str, epoch: int) -> float:
        values = [v for e, v in scalars.get(tag, []) if e <= epoch]
        return values[-1] if values else float("nan")

    header = f"{'epochs':>11} {'learned':>8} {'95% CI':>13} {'p vs random':>12}"
    header += "".join(f" {v:>8}" for v in verbs) + f" {'unlearned':>10} {'alpha':>7} {'entropy':>8} {'Q':>6}"
    print(header)
    for start in range(0, len(train), args.block):
        block = train[start : start + args.block]
        end = start + len(block)
        wins = sum(int(r["success"]) for r in block)
        lo, hi = wilson_interval(wins, len(block))
        by_verb = [[int(r["success"]) for r in block if VERBS[int(r["verb"])] == v] for v in verbs]
        tests = [int(r["success"]) for r in test if start < int(r["epoch"]) <= end]
        line = f"{start + 1:>5}-{end:<5} {wins / len(block):>8.3f} {f'[{lo:.3f},{hi:.3f}]':>13}"
        line += f" {binomial_tail(wins, len(block), p_random_high):>12.2g}"
        line += "".join(f" {np.mean(b) if b else float('nan'):>8.3f}" for b in by_verb)
        line += f" {np.mean(tests) if tests else float('nan'):>10.3f}"
        line += f" {at('train/alpha', end):>7.3f} {at('train/entropy', end):>8.2f} {at('train/q_value', end):>6.2f}"
        print(line)


if __name__ == "__main__":
    main()
