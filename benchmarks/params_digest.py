"""A digest of every parameter and buffer after N epochs of a training run at a fixed seed.

A refactoring that must not change behaviour is checked by running this before and after it (on CPU, on one
machine, with the same thread count: another CPU model's kernels round differently) and comparing the digests:
equal digests mean bit-identical weights, optimiser moments excluded (they follow from the weights' history).
It also prints the sum of each state's absolute values, to see where two runs part when they do::

    python benchmarks/params_digest.py --epochs 100 --seed 0 --threads 1 --out digest_run

Any ``CDDTrainingRun`` keyword that the run needs beyond the paper's defaults can be given as ``--set key=value``
(Python literals), e.g. ``--set architecture='"sac_gru"' --set curiosity='"none"'``.
"""

from __future__ import annotations

import ast
import hashlib
from pathlib import Path

import torch
from _cli import apply_threads_and_seed, benchmark_parser, positive_int

from torchrl_cdd.trainers import CDDTrainingRun

#: the checkpoint entries that hold weights: the paper's world model, the baseline's encoders, the actor and critics
MODEL_STATES = ("world_model", "actor_encoder", "critic_encoder", "sac")


def state_digest(states: dict[str, dict[str, torch.Tensor]]) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of every tensor, in a fixed order."""
    digest = hashlib.sha256()
    for owner in sorted(states):
        for name in sorted(states[owner]):
            tensor = states[owner][name].detach().cpu().contiguous()
            digest.update(f"{owner}.{name}:{tensor.dtype}:{tuple(tensor.shape)}".encode())
            digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes() if tensor.numel() else b"")
    return digest.hexdigest()


def main() -> None:
    parser = benchmark_parser(__doc__, threads=1)
    parser.add_argument("--epochs", type=positive_int, default=100)
    parser.add_argument("--out", type=Path, required=True, help="the run folder (must not hold a run)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a CDDTrainingRun keyword")
    args = parser.parse_args()
    apply_threads_and_seed(args)
    extra = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            parser.error(f"--set expects KEY=VALUE, got {item!r}")
        try:
            extra[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            parser.error(f"--set {key}: {value!r} is not a Python literal")

    run = CDDTrainingRun(
        args.out, epochs=args.epochs, seed=args.seed, progress_bar=False, logger=None, resume="never", **extra
    )
    run.train()
    saved = run.parts.state_dict()  # what a checkpoint holds: the models' and the SAC losses' states by name
    states = {k: saved[k] for k in MODEL_STATES if k in saved}
    for owner in sorted(states):
        total = sum(float(t.double().abs().sum()) for t in states[owner].values() if t.is_floating_point())
        print(f"{owner}: {len(states[owner])} tensors, sum |x| = {total:.10e}")
    print(f"digest after {args.epochs} epochs (seed {args.seed}, {args.threads} threads): {state_digest(states)}")


if __name__ == "__main__":
    main()
