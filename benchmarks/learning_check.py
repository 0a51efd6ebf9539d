"""Does the agent learn? A reduced but honest setting that fits in about an hour on a 2-core CPU.

Setting: the two primitive verbs (watch, be near) on a small vocabulary (red/green x pillar/pole): 8 goals, 4 of them
learned, two objects per scene (the distractor is the other learned object), the full agent with all curiosity
and every other hyperparameter at the paper's value. The script trains, then prints the rolling success rate on the
learned goals over epochs next to a uniformly random policy's success on the same goals (measured here, on the same
environment), and the periodic generalisation test on the 4 unlearned goals.

    python benchmarks/learning_check.py --epochs 6000 --out /tmp/learning_check
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np
import torch

from torchrl_cdd.language import VERBS, Goal, Vocabulary
from torchrl_cdd.trainers import CDDTrainingRun, make_env

VOCABULARY = Vocabulary.custom(
    ["watch red pillar", "watch green pole", "be near green pillar", "be near red pole"],
    name="learning_check",
    verbs=(0, 1),
    colours=(0, 1),
    shapes=(0, 1),
)


def random_policy_success(episodes: int, seed: int) -> dict[str, float]:
    """Success of uniformly random actions on the learned goals, per verb."""
    env = make_env(vocabulary=VOCABULARY, split="train", seed=seed)
    wins: dict[str, list[int]] = {}
    for _ in range(episodes):
        td = env.reset()
        rollout = env.rollout(30, tensordict=td, auto_reset=False, break_when_any_done=True)
        goal = Goal.from_tokens(td["command"].tolist())
        wins.setdefault(VERBS[goal.verb], []).append(int(rollout["next", "success"].any()))
    env.close()
    return {k: float(np.mean(v)) for k, v in wins.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--epochs", type=int, default=6000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--window", type=int, default=300, help="rolling window over training episodes")
    parser.add_argument("--every", type=int, default=500, help="print a row every this many epochs")
    parser.add_argument("--random-episodes", type=int, default=400)
    parser.add_argument("--out", type=Path, default=Path("outputs/learning_check"))
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: leave the default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    t0 = time.time()
    run = CDDTrainingRun(
        args.out,
        epochs=args.epochs,
        seed=args.seed,
        vocabulary=VOCABULARY,
        sweep_every=0,
        strip_every=0,
        checkpoint_every=500,
        keep_every=0,
        progress_bar=False,
    )
    run.train()
    train_time = time.time() - t0
    random_rates = random_policy_success(args.random_episodes, seed=args.seed + 7)

    with (args.out / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    train = [r for r in rows if r["phase"] == "train"]
    test = [r for r in rows if r["phase"] == "test"]
    print(
        f"trained {run.state.epoch} epochs in {train_time / 60:.1f} min ({train_time / max(run.state.epoch, 1):.3f} s/epoch)"
    )
    print(
        f"random policy on the learned goals ({args.random_episodes} episodes): "
        + ", ".join(f"{k} {v:.3f}" for k, v in sorted(random_rates.items()))
    )
    print(
        f"{'epoch':>6} {'learned (rolling ' + str(args.window) + ')':>22} {'watch':>7} {'be near':>8} {'unlearned (last 20 tests)':>26}"
    )
    for end in range(args.every, len(train) + 1, args.every):
        window = train[max(0, end - args.window) : end]
        by_verb = {v: [int(r["success"]) for r in window if int(r["verb"]) == v] for v in (0, 1)}
        tests = [int(r["success"]) for r in test if int(r["epoch"]) <= end][-20:]
        print(
            f"{end:>6} {np.mean([int(r['success']) for r in window]):>22.3f} {np.mean(by_verb[0]) if by_verb[0] else float('nan'):>7.3f}"
            f" {np.mean(by_verb[1]) if by_verb[1] else float('nan'):>8.3f} {np.mean(tests) if tests else float('nan'):>26.3f}"
        )


if __name__ == "__main__":
    main()
