"""Checkpoint size at a full replay: TorchRL's stock replay state against the compact one, in one run.

Fills the paper's replay (256 episodes of at most 30 steps) with episodes the untrained agent collects through the
TorchRL Collector at the paper's defaults, then serialises the replay state two ways with ``torch.save``:

* stock: :meth:`torchrl.data.ReplayBuffer.state_dict` (the whole pre-allocated storage, every observation twice:
  at step t+1 and as step t's ``("next", ...)``);
* compact: :meth:`torchrl_cdd.trainers.EpisodeReplayBuffer.state_dict` (the stored episodes only, each frame once).

It also prints the models' and optimisers' share of a checkpoint, measured after ``--updates`` real updates (Adam
keeps two moments per parameter only once it has stepped), and checks that the compact state loads back into a
buffer equal to the original::

    python benchmarks/checkpoint_size.py --episodes 256
"""

from __future__ import annotations

import io
import itertools

import torch
from _cli import apply_threads_and_seed, benchmark_parser, positive_int
from torchrl.data import TensorDictReplayBuffer

from torchrl_cdd.trainers import (
    CDDOptimizationStepper,
    make_agent,
    make_collector,
    make_env_factory,
    make_losses,
    make_optimizers,
    make_replay_buffer,
)
from torchrl_cdd.trainers.replay import drop_acting_extras


def saved_mb(obj: object) -> float:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getbuffer().nbytes / 2**20


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--episodes", type=positive_int, default=256, help="episodes stored (the capacity is 256)")
    parser.add_argument("--updates", type=positive_int, default=2, help="updates before the optimisers are measured")
    args = parser.parse_args()
    apply_threads_and_seed(args)

    agent = make_agent()
    losses = make_losses(agent)
    optimizers = make_optimizers(losses)
    replay = make_replay_buffer(seed=args.seed)
    if args.episodes > replay.storage.max_size:
        parser.error(f"--episodes must be at most the capacity, {replay.storage.max_size}")
    collector = make_collector(make_env_factory(seed=args.seed), agent.policy)
    for episode in itertools.islice(collector, args.episodes):
        replay.extend(drop_acting_extras(episode))
    collector.shutdown()
    stepper = CDDOptimizationStepper(losses, optimizers)
    for _ in range(args.updates):  # every optimiser steps (the actor on the second update), as in a run
        stepper.update(replay.sample())

    stock = saved_mb(TensorDictReplayBuffer.state_dict(replay))
    compact_state = replay.state_dict()
    compact = saved_mb(compact_state)
    models = saved_mb(
        {
            "world_model": agent.world_model.state_dict(),
            "sac": losses.sac.state_dict(),
            "optimizers": {name: opt.state_dict() for name, opt in optimizers.items()},
        }
    )
    restored = make_replay_buffer(seed=args.seed + 1)
    restored.load_state_dict(compact_state)
    equal = all(torch.equal(restored[:].get(k), replay[:].get(k)) for k in replay[:].keys(True, True))
    steps = int(replay[:].get(("collector", "mask")).sum())
    print(f"replay: {len(replay)} episodes, {steps} steps (capacity {replay.storage.max_size} x 30)")
    print(f"stock replay state:   {stock:8.1f} MiB")
    print(f"compact replay state: {compact:8.1f} MiB  ({compact / stock:.2f} of stock)")
    print(f"models + optimisers:  {models:8.1f} MiB")
    print(
        f"checkpoint (replay + models + optimisers): {stock + models:.1f} MiB stock, {compact + models:.1f} MiB compact "
        f"({(compact + models) / (stock + models):.2f})"
    )
    print(f"compact state restores an equal buffer: {equal}")
    if not equal:
        raise SystemExit("the compact replay state did not restore the buffer exactly")


if __name__ == "__main__":
    main()
