"""This machine's speed for training, in under two minutes: ``python -m torchrl_cdd.bench`` (or ``make bench``).

It prints, for the machine it runs on:

* the machine: CPU model, cores, load average, and the 1024² fp32 matmul rate: per CPU second at one thread (the
  CPU's own figure, which the docs name beside each timing so that a reader can scale them to their machine; other
  programs on the machine hardly change it) and in wall time at one thread and at every core (what a run gets now);
* for each preset (default ``paper`` and ``fast``): the seconds per training epoch at one thread and at every core,
  taken in turn (A B A B, so that a slow spell of the machine falls on both), and the projected hours of that
  preset's whole run at the faster setting;
* which ``threads`` value measured faster here, now, under this machine's present load.

An epoch is what a training run does between its evaluations: the TorchRL Collector's episode, storing it in the
replay, sampling the batch and the preset's update. The replay is first filled with a batch's worth of episodes
(32, collected without updates), so that every timed update works on a full batch, as nearly all of a run's do;
timed before that, the updates were undersized and the epochs took about half as long as a run's. It is timed on a real :class:`~torchrl_cdd.trainers.CDDTrainingRun`
(built from the packaged Hydra configs, in a temporary folder, with evaluation, logging and checkpoints off), so the
figures are the preset's own. A run's evaluation (one episode every 50 epochs, a full sweep every 5,000) and its
logging add a few percent that these figures leave out.

    python -m torchrl_cdd.bench [--presets paper fast] [--epochs 8] [--warmup 2]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

# TorchRL's INFO lines off (as in torchrl_cdd.train); read when torchrl is first imported
os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import torch  # noqa: E402

from torchrl_cdd.arguments import positive_int  # noqa: E402

__all__ = ["matmul_gflops", "machine_summary", "time_epochs", "main"]


def matmul_gflops(
    device: str = "cpu", size: int = 1024, repeats: int = 20, clock: Callable[[], float] = time.perf_counter
) -> float:
    """The best of ``repeats`` fp32 ``size``² products on ``device`` (at the current thread count), in GFLOP/s.

    ``clock`` times each product: wall time by default; ``time.process_time`` gives the rate per CPU second, the
    one to set against other CPU-time figures on a busy machine (one thread: with several, CPU time adds up
    across them)."""
    a, b = torch.randn(size, size, device=device), torch.randn(size, size, device=device)
    cuda = torch.device(device).type == "cuda"
    torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        if cuda:
            torch.cuda.synchronize()
        t0 = clock()
        torch.mm(a, b)
        if cuda:
            torch.cuda.synchronize()
        best = min(best, clock() - t0)
    return 2 * size**3 / best / 1e9


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, ``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def machine_summary(thread_counts: Sequence[int]) -> tuple[str, dict[str, float]]:
    """One line naming the machine (CPU, cores, load), and the 1024² matmul rates: per CPU second at one thread
    (the CPU's own figure, which other programs on the machine hardly change) and in wall time at each thread
    count (what this process gets now)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    rates = {"cpu": matmul_gflops(clock=time.process_time)}
    for n in thread_counts:
        torch.set_num_threads(n)
        rates[f"wall at {n} thread(s)"] = matmul_gflops()
    torch.set_num_threads(before)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    line = f"{cpu_model()}, {os.cpu_count()} cores, load average {load}"
    return line, rates


def _build_run(preset: str, folder: Path, overrides: Sequence[str] = ()):
    """A :class:`~torchrl_cdd.trainers.CDDTrainingRun` of ``preset`` in ``folder``, evaluation, logging and
    checkpoints off (the packaged configs, composed as ``python -m torchrl_cdd.train`` composes them)."""
    from hydra import compose, initialize_config_module

    from torchrl_cdd.train import validate  # registers the typed schema the configs name
    from torchrl_cdd.trainers import CDDTrainingRun

    off = [
        "eval.test_every=0",
        "eval.sweep_every=0",
        "logger.backend=none",
        "logger.progress_bar=false",
        "logger.strip_every=0",
        "checkpoint.every=0",
        "checkpoint.keep_every=0",
    ]
    with initialize_config_module(config_module="torchrl_cdd.configs", version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"preset={preset}", *off, *overrides])
    config = validate(cfg)
    return CDDTrainingRun(folder, config), config.epochs


def time_epochs(
    run, epochs: int, settings: dict[str, Callable[[], None]], warmup: int
) -> dict[str, list[tuple[float, float]]]:
    """Wall and CPU seconds (the process's, summed over its threads) of ``epochs`` epochs of ``run`` under each
    setting, taken in turn (A B A B ...), after the replay holds a full batch of episodes (collected untimed,
    without updates) and ``warmup`` untimed epochs; an epoch is the collector's episode, storing it, sampling the
    batch and the update."""
    episodes = iter(run.collector)
    while len(run.replay) < run.config.replay.batch_size:  # every timed update on a full batch, as in a run
        run.replay.extend(run.recipe.batch_process(next(episodes)))

    def epoch() -> tuple[float, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        run.replay.extend(run.recipe.batch_process(next(episodes)))
        run.stepper.update(run.replay.sample())
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        return time.perf_counter() - t0, time.process_time() - c0

    for _ in range(warmup):
        epoch()
    seconds: dict[str, list[tuple[float, float]]] = {name: [] for name in settings}
    for _ in range(epochs):
        for name, apply in settings.items():
            apply()
            seconds[name].append(epoch())
    return seconds


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m torchrl_cdd.bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--presets", nargs="+", default=["paper", "fast"], help="presets to time (configs/preset)")
    parser.add_argument("--epochs", type=positive_int, default=8, help="timed epochs per thread count and preset")
    parser.add_argument("--warmup", type=positive_int, default=2, help="untimed epochs first")
    args = parser.parse_args(argv)
    known = sorted(p.stem for p in (Path(__file__).parent / "configs" / "preset").glob("*.yaml"))
    unknown = [p for p in args.presets if p not in known]
    if unknown:
        parser.error(f"unknown preset(s) {', '.join(unknown)}; the presets are {', '.join(known)}")

    cores = os.cpu_count() or 1
    counts = [1] if cores == 1 else [1, cores]
    started = time.perf_counter()
    machine, rates = machine_summary(counts)
    print(f"machine: {machine}", flush=True)
    print(
        f"1024² matmul: {rates.pop('cpu'):.1f} GFLOP/s per CPU second at 1 thread; in wall time now "
        + ", ".join(f"{rate:.1f} GFLOP/s {name.removeprefix('wall ')}" for name, rate in rates.items()),
        flush=True,
    )
    settings = {f"threads={n}": (lambda n=n: torch.set_num_threads(n)) for n in counts}
    threads_before = torch.get_num_threads()
    best_votes: dict[str, int] = {name: 0 for name in settings}
    for preset in args.presets:
        with tempfile.TemporaryDirectory(prefix="cdd_bench_") as tmp:
            run, run_epochs = _build_run(preset, Path(tmp))
            try:
                seconds = time_epochs(run, args.epochs, settings, args.warmup)
            finally:
                run.close()
                torch.set_num_threads(threads_before)
        medians = {name: statistics.median(w for w, _ in s) for name, s in seconds.items()}
        cpu = {name: statistics.median(c for _, c in s) for name, s in seconds.items()}
        best = min(medians, key=medians.get)
        best_votes[best] += 1
        parts = ", ".join(f"{m:.3f} s (CPU {cpu[name]:.3f} s) at {name}" for name, m in medians.items())
        hours = run_epochs * medians[best] / 3600
        print(
            f"{preset}: {parts} per epoch (median of {args.epochs}); its {run_epochs:,} epochs: "
            f"{hours:.1f} h at {best} ({1 / medians[best]:.2f} epochs/s)",
            flush=True,
        )
    choice = max(best_votes, key=best_votes.get)
    print(
        f"faster here, at this load: {choice} (a run's `{choice}`; with other runs or programs on the cores, "
        "one thread per run is the choice: docs 'Reproducing the paper')",
        flush=True,
    )
    print(f"bench took {time.perf_counter() - started:.0f} s", flush=True)


if __name__ == "__main__":
    sys.exit(main())
