"""How often one update reads a value back from the device (issue 38, D5's measure), and where.

On a GPU each such read waits for every queued kernel: ``bool(t.any())``, ``float(t)``, ``t.item()``,
``t.tolist()``, ``t.nonzero()``, an index by a boolean tensor. On this CPU they cost nothing, so the measure is a
count, not a time: a :class:`~torch.overrides.TorchFunctionMode` counts the calls that read, and names the line of
the package (or of TorchRL and tensordict) that made each. One update of the paper's agent (free energy, curiosity,
SAC) on a batch of 32 padded episodes × 30 steps, after two warm-up updates, in each fidelity::

    python benchmarks/host_reads.py [--sac-updates 1] [--device cpu]

It prints, per fidelity, the total and one line per reading site, most frequent first. The count covers
``CDDOptimizationStepper.update`` (its one check of the batch's values included); the stepper's check of every loss
term and parameter after it (one read per device) and the metrics' conversion to Python numbers when the logger
flushes are outside it.

On the CPU a read costs nothing, so the modules read where it picks a faster path to the same numbers (all frames
valid, no row restarting at a frame: :func:`~torchrl_cdd.tensor_ops.shortcut_reads_allowed`). ``--reads-wait``
counts on the CPU what an update reads on a device where each read waits (a GPU): the CPU is taken out of
:data:`~torchrl_cdd.tensor_ops.FREE_READ_DEVICES` for the count. The sparse dropout's positions are still read
there; on a GPU itself the dropout is ``nn.Dropout``, which reads nothing.
"""

from __future__ import annotations

import collections
import contextlib
import traceback
from collections.abc import Callable, Iterator
from typing import Any

import torch
from _cli import apply_threads_and_seed, benchmark_parser, positive_int
from model_speed import episode_batch
from tensordict import TensorDict
from torch.overrides import TorchFunctionMode

from torchrl_cdd import keys, tensor_ops
from torchrl_cdd.trainers import CDDOptimizationStepper, make_agent, make_losses, make_optimizers

#: the tensor methods that read a value back to the host
READING_METHODS = frozenset({"item", "__bool__", "__float__", "__int__", "__index__", "tolist", "numpy", "nonzero"})
#: the frames of these libraries count as the reading site (the first such frame from the top of the stack)
OWN_CODE = ("torchrl_cdd/", "torchrl/", "tensordict/")


def _site() -> str:
    for frame in reversed(traceback.extract_stack()[:-2]):
        for marker in OWN_CODE:
            if marker in frame.filename:
                return f"{marker}{frame.filename.rsplit(marker, 1)[1]}:{frame.lineno}"
    return "(elsewhere)"


def _is_boolean_index(func: Callable[..., Any], args: tuple[Any, ...]) -> bool:
    if getattr(func, "__name__", "") != "__getitem__" or len(args) < 2:
        return False
    index = args[1] if isinstance(args[1], tuple) else (args[1],)
    return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in index)


class HostReads(TorchFunctionMode):
    """Counts the host reads made while it is active, by (method, site)."""

    def __init__(self) -> None:
        super().__init__()
        self.sites: collections.Counter[tuple[str, str]] = collections.Counter()

    def __torch_function__(self, func, types, args=(), kwargs=None):  # noqa: ANN001, ANN204 (torch's protocol)
        name = getattr(func, "__name__", "")
        if name in READING_METHODS:
            self.sites[(name, _site())] += 1
        elif _is_boolean_index(func, args):
            self.sites[("boolean index", _site())] += 1
        return func(*args, **(kwargs or {}))


def update_batch(batch: int = 32, steps: int = 30, *, device: str = "cpu") -> TensorDict:
    """:func:`model_speed.episode_batch` with what the SAC also reads: the reward and the episode's end, at the
    last step, and a win in every fourth episode."""
    td = episode_batch(batch, steps, device=device)
    last = torch.zeros(batch, steps, 1, dtype=torch.bool, device=device)
    last[:, -1] = True
    wins = last & (torch.arange(batch, device=device) % 4 == 0).reshape(batch, 1, 1)
    td["next", keys.REWARD] = wins.float() * 10.0
    td["next", keys.DONE] = last
    td["next", keys.TERMINATED] = last
    td["next", keys.TRUNCATED] = torch.zeros_like(last)
    td["next", keys.SUCCESS] = wins
    return td


@contextlib.contextmanager
def reads_wait() -> Iterator[None]:
    """Inside, no device counts as one where a read is free (the modules take the paths that read nothing)."""
    free = tensor_ops.FREE_READ_DEVICES
    tensor_ops.FREE_READ_DEVICES = ()
    try:
        yield
    finally:
        tensor_ops.FREE_READ_DEVICES = free


def count_update_reads(
    fidelity: str, *, sac_updates: int = 1, device: str = "cpu", seed: int = 0, waiting: bool = False
) -> HostReads:
    """The host reads of one update (the third on the same batch shape) of a fresh agent in ``fidelity``; with
    ``waiting``, as on a device where each read waits (:func:`reads_wait`)."""
    with reads_wait() if waiting else contextlib.nullcontext():
        return _count_update_reads(fidelity, sac_updates=sac_updates, device=device, seed=seed)


def _count_update_reads(fidelity: str, *, sac_updates: int, device: str, seed: int) -> HostReads:
    torch.manual_seed(seed)
    agent = make_agent(fidelity=fidelity, device=device)
    losses = make_losses(agent, fidelity=fidelity)
    stepper = CDDOptimizationStepper(losses, make_optimizers(losses), fidelity=fidelity, sac_updates=sac_updates)
    batch = update_batch(device=device)
    for _ in range(2):
        stepper.update(batch.clone())
    with HostReads() as reads:
        stepper.update(batch.clone())
    return reads


def main() -> None:
    parser = benchmark_parser(__doc__, threads=1)
    parser.add_argument("--sac-updates", type=positive_int, default=1)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--reads-wait", action="store_true", help="count as on a device where each read waits")
    args = parser.parse_args()
    apply_threads_and_seed(args)
    for fidelity in ("reference", "improved"):
        reads = count_update_reads(
            fidelity, sac_updates=args.sac_updates, device=args.device, seed=args.seed, waiting=args.reads_wait
        )
        where = " where reads wait" if args.reads_wait else ""
        print(f"{fidelity}: {sum(reads.sites.values())} host reads in one update{where}")
        for (method, site), n in reads.sites.most_common():
            print(f"  {n:4d}  {method:14s} {site}")


if __name__ == "__main__":
    main()
