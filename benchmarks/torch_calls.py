"""How many times one update and one episode of acting call each torch function, here and at another commit.

On a machine that other work shares, a timing of one epoch moves by 10-20 % from round to round
(``epoch_speed.py --against`` needs many rounds to see a few per cent); a count of calls does not move at all. A
:class:`~torch.overrides.TorchFunctionMode` counts every torch function and tensor method called, by name:

* in one update of the paper's agent (:class:`~torchrl_cdd.trainers.CDDOptimizationStepper`, the third on a batch
  of 32 padded episodes × 30 steps), in each fidelity;
* in the 30 steps of one episode acted by the collector's one-robot policy
  (:class:`~torchrl_cdd.modules.LeanActingStep`).

``--against <git-ref>`` counts the same in a temporary worktree of that commit (a fresh process on its package)
and prints every function whose count differs, or that every count is equal. Equal counts of every function on the
same shapes (the params digest's equal weights show the shapes and values are the same) mean the same arithmetic:
what can still differ is Python bookkeeping around it, which the last line counts (the profiler's Python calls)::

    python benchmarks/torch_calls.py --against 281eaa2
"""

from __future__ import annotations

import argparse
import collections
import cProfile
import json
import os
import subprocess
import sys
from typing import Any

import torch
from _cli import CHECKOUT, apply_threads_and_seed, benchmark_parser, worktree_of
from host_reads import update_batch
from torch.overrides import TorchFunctionMode

#: how many times each part is counted (one update, one episode)
PARTS = ("update reference", "update improved", "acting")


class TorchCalls(TorchFunctionMode):
    """Counts the torch calls made while it is active, by function name."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: collections.Counter[str] = collections.Counter()

    def __torch_function__(self, func, types, args=(), kwargs=None):  # noqa: ANN001, ANN204 (torch's protocol)
        self.calls[getattr(func, "__qualname__", None) or getattr(func, "__name__", repr(func))] += 1
        return func(*args, **(kwargs or {}))


def _profiled(run: Any) -> tuple[collections.Counter[str], int]:
    """The torch calls of ``run()`` and the number of Python calls the profiler saw."""
    profile = cProfile.Profile()
    with TorchCalls() as counter:
        profile.enable()
        run()
        profile.disable()
    return counter.calls, sum(entry.callcount for entry in profile.getstats())


def count_update(fidelity: str, seed: int) -> tuple[collections.Counter[str], int]:
    """The calls of one update (the third on the same batch) of a fresh agent in ``fidelity``."""
    from torchrl_cdd.trainers import CDDOptimizationStepper, make_agent, make_losses, make_optimizers

    torch.manual_seed(seed)
    agent = make_agent(fidelity=fidelity)
    losses = make_losses(agent, fidelity=fidelity)
    stepper = CDDOptimizationStepper(losses, make_optimizers(losses), fidelity=fidelity)
    batch = update_batch()
    for _ in range(2):
        stepper.update(batch.clone())
    return _profiled(lambda: stepper.update(batch.clone()))


def count_acting(seed: int) -> tuple[collections.Counter[str], int]:
    """The calls of 30 steps of the one-robot acting policy on the first observation of an episode."""
    from torchrl.envs import TransformedEnv
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from torchrl.modules.utils import get_env_transforms_from_module

    from torchrl_cdd.modules import LeanActingStep
    from torchrl_cdd.trainers import make_agent, make_env

    torch.manual_seed(seed)
    agent = make_agent()
    policy = LeanActingStep(agent.world_model, agent.actor)
    env = TransformedEnv(make_env(seed=seed), get_env_transforms_from_module(policy))
    observation = env.reset()
    try:
        with set_exploration_type(ExplorationType.RANDOM):
            policy(observation.clone())  # warm-up
            return _profiled(lambda: [policy(observation.clone()) for _ in range(30)])
    finally:
        env.close()


def worker(seed: int) -> dict[str, dict[str, Any]]:
    """Every part's counts for the package on ``sys.path``."""
    parts = {
        "update reference": count_update("reference", seed),
        "update improved": count_update("improved", seed),
        "acting": count_acting(seed),
    }
    return {name: {"torch": dict(calls), "python": python} for name, (calls, python) in parts.items()}


def _run_worker(path: os.PathLike[str] | str, seed: int) -> dict[str, dict[str, Any]]:
    env = {**os.environ, "PYTHONPATH": str(path), "OMP_NUM_THREADS": "1"}
    command = [sys.executable, __file__, "--worker", "--seed", str(seed), "--threads", "1"]
    done = subprocess.run(command, env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _report(name: str, here: dict[str, Any], there: dict[str, Any] | None, ref: str | None) -> None:
    calls = here["torch"]
    print(f"{name}: {sum(calls.values())} torch calls ({len(calls)} functions), {here['python']} Python calls")
    if there is None:
        return
    other = there["torch"]
    differ = sorted(f for f in set(calls) | set(other) if calls.get(f, 0) != other.get(f, 0))
    if not differ:
        print(f"  every torch function's count equals {ref}'s")
    for f in differ:
        print(f"  {f}: {other.get(f, 0)} at {ref}, {calls.get(f, 0)} here")
    print(f"  Python calls: {there['python']} at {ref}, {here['python']} here")


def main() -> None:
    parser = benchmark_parser(__doc__, threads=1)
    parser.add_argument("--against", default=None, help="a git ref to count against")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    apply_threads_and_seed(args)
    if args.worker:
        print(json.dumps(worker(args.seed)))
        return
    here = _run_worker(CHECKOUT, args.seed)
    there = None
    if args.against is not None:
        with worktree_of(args.against) as tree:
            there = _run_worker(tree, args.seed)
    for name in PARTS:
        _report(name, here[name], None if there is None else there[name], args.against)


if __name__ == "__main__":
    main()
