"""Stop one short training run at seeded random moments, relaunch the same command each time, and compare the result
with the same run uninterrupted.

A cluster preempts with SIGTERM and kills with SIGKILL; a user presses Ctrl-C or closes the terminal. The script
first runs the command once to its end (the reference, and the time a launch takes), then launches it in a second
folder and stops it ``--stops`` times, each after a random delay drawn from ``--seed`` between 0 and the start-up
plus twice the stop's share of the training still to do, shared with the final launch (so the stops fall in start-up, collection, update,
evaluation and checkpoint writes alike, and the run is still unfinished at the last stop) with a signal
drawn from ``--signals``, and finally lets it finish. The two folders must then hold:

* ``episodes.csv``: byte-identical (the goal draws included);
* ``scalars.csv`` and the TensorBoard scalars: equal but for the ``time/*`` tags;
* the final parameters (``weights.pt``): equal tensor for tensor;
* the same files, none left over (temporary files, links, a lock), but for each launch's own records
  (``launches.csv``, ``train_cdd.log``, Hydra's ``.hydra/``).

It prints each stop (signal, delay, exit code, the epoch the folder's checkpoint holds) and each comparison, and
exits 1 when one fails::

    python benchmarks/kill_test.py --out kill_test --stops 20 --seed 0
    python benchmarks/kill_test.py --out kill_fast --stops 20 -- fidelity=improved replay.hindsight=1.0 loss.sac_updates=8

Everything after ``--`` is a Hydra override of the run (default: ``preset=smoke`` at 40 epochs, a checkpoint every
epoch, no progress bar; another ``preset=`` replaces the smoke preset).
"""

from __future__ import annotations

import argparse
import csv
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch
from _cli import nonnegative_int, positive_int
from omegaconf import OmegaConf

SIGNALS = {"term": signal.SIGTERM, "kill": signal.SIGKILL, "int": signal.SIGINT, "hup": signal.SIGHUP}
#: a launch's own records, which differ between the two folders by design
OWN_RECORDS = {"launches.csv", "train_cdd.log", ".hydra", "stdout.txt"}
BASE = ["epochs=40", "checkpoint.every=1", "logger.progress_bar=false"]


def command(run_dir: Path, overrides: list[str]) -> list[str]:
    preset = [] if any(o.startswith("preset=") for o in overrides) else ["preset=smoke"]
    return [sys.executable, "-m", "torchrl_cdd.train", *preset, *BASE, *overrides, f"hydra.run.dir={run_dir}"]


def launch(run_dir: Path, overrides: list[str]) -> subprocess.Popen:
    run_dir.mkdir(parents=True, exist_ok=True)
    out = (run_dir / "stdout.txt").open("a")
    # each launch starts with every signal's default action, as from a terminal (not SIGHUP ignored, as under nohup)
    return subprocess.Popen(
        command(run_dir, overrides), stdout=out, stderr=subprocess.STDOUT, preexec_fn=_default_signals
    )


def _default_signals() -> None:
    for signum in SIGNALS.values():
        if signum != signal.SIGKILL:
            signal.signal(signum, signal.SIG_DFL)


def timed_launch(run_dir: Path, overrides: list[str]) -> tuple[float, float]:
    """Run the command to its end: its wall time, and the seconds until its first episode was recorded."""
    start, startup = time.monotonic(), None
    process = launch(run_dir, overrides)
    while process.poll() is None:
        if startup is None and (run_dir / "episodes.csv").exists():
            startup = time.monotonic() - start
        time.sleep(0.1)
    wall = time.monotonic() - start
    return wall, wall if startup is None else startup


def checkpoint_epoch(run_dir: Path) -> int | None:
    from torchrl_cdd.trainers import CheckpointError, load_checkpoint

    try:
        return int(load_checkpoint(run_dir / "checkpoints" / "last.pt")["epoch"])
    except CheckpointError:
        return None


def _rows(path: Path) -> list[tuple[str, str, str]]:
    with path.open(newline="") as f:
        return [(r["epoch"], r["tag"], r["value"]) for r in csv.DictReader(f) if not r["tag"].startswith("time/")]


def _tensorboard(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir / "tb"), size_guidance={"scalars": 0})
    events.Reload()
    return {
        tag: [(e.step, e.value) for e in events.Scalars(tag)]
        for tag in events.Tags()["scalars"]
        if not tag.startswith("time/")
    }


def _files(run_dir: Path) -> set[str]:
    return {
        str(p.relative_to(run_dir))
        for p in run_dir.rglob("*")
        if p.is_file() and not (set(p.relative_to(run_dir).parts) & OWN_RECORDS) and "tb" not in p.parts
    }


def compare(straight: Path, stopped: Path) -> list[tuple[str, bool, str]]:
    """``(what, equal, detail)`` for each comparison of the module docstring."""
    from torchrl_cdd.trainers.weights import load_weights

    out = []
    a, b = (straight / "episodes.csv").read_bytes(), (stopped / "episodes.csv").read_bytes()
    lines = a.count(b"\n"), b.count(b"\n")
    out.append(("episodes.csv byte-identical", a == b, f"{lines[0]} and {lines[1]} lines"))
    sa, sb = _rows(straight / "scalars.csv"), _rows(stopped / "scalars.csv")
    out.append(("scalars.csv equal but time/*", sa == sb, f"{len(sa)} and {len(sb)} rows"))
    ta, tb = _tensorboard(straight), _tensorboard(stopped)
    out.append(("TensorBoard scalars equal but time/*", ta == tb, f"{len(ta)} and {len(tb)} tags"))
    wa, wb = load_weights(straight / "weights.pt")["state"], load_weights(stopped / "weights.pt")["state"]
    unequal = [
        f"{owner}.{name}"
        for owner in wa
        for name, tensor in wa[owner].items()
        if name not in wb.get(owner, {}) or not torch.equal(tensor, wb[owner][name])
    ]
    out.append(("final parameters equal", not unequal and wa.keys() == wb.keys(), ", ".join(unequal[:3]) or "all"))
    fa, fb = _files(straight), _files(stopped)
    out.append(("the same files, none left over", fa == fb, ", ".join(sorted(fa ^ fb)) or f"{len(fa)} files"))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="a new folder for the two runs")
    parser.add_argument("--stops", type=positive_int, default=20)
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="draws the delays and the signals")
    parser.add_argument("--signals", default="term,kill,int,hup", help="comma-separated: term, kill, int, hup")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of the run (after --)")
    args = parser.parse_args(argv)
    names = [s.strip() for s in args.signals.split(",") if s.strip()]
    unknown = sorted(set(names) - set(SIGNALS))
    if unknown or not names:
        parser.error(f"--signals: unknown {', '.join(unknown) or 'empty list'}; choose from {', '.join(SIGNALS)}")
    if args.out.exists() and any(args.out.iterdir()):
        parser.error(f"--out {str(args.out)!r} is not empty")
    rng = random.Random(args.seed)

    straight = args.out / "straight"
    wall, startup = timed_launch(straight, args.overrides)
    print(f"uninterrupted: {wall:.1f} s, its first episode after {startup:.1f} s", flush=True)
    if not (straight / "weights.pt").exists():
        print(f"the uninterrupted run failed: see {straight / 'stdout.txt'}", file=sys.stderr)
        return 1
    epochs = int(OmegaConf.load(straight / "config.yaml").epochs)
    training = max(wall - startup, 1.0)

    stopped = args.out / "stopped"
    stops = 0
    while stops < args.stops:
        # a delay up to the start-up plus twice this stop's share of the training still to do (shared with the final
        # launch): some stops hit the start-up, the rest fall anywhere in the epochs, a launch trains less than its
        # share on average, and even the last stop's longest delay ends the training no sooner than it would end
        done = checkpoint_epoch(stopped) if (stopped / "checkpoints" / "last.pt").exists() else None
        remaining = 1.0 - (done or 0) / epochs
        longest = startup + 2.0 * training * remaining / (args.stops - stops + 1)
        name, delay = rng.choice(names), rng.uniform(0.0, longest)
        process = launch(stopped, args.overrides)
        try:
            code = process.wait(timeout=delay)
            print(f"the run completed after {stops} stops, before the next ({delay:.1f} s)", flush=True)
            break
        except subprocess.TimeoutExpired:
            process.send_signal(SIGNALS[name])
            code = process.wait()
        stops += 1
        print(
            f"stop {stops:2d}: SIG{name.upper():4s} at {delay:5.1f} s: exit {code:4d}, checkpoint at epoch "
            f"{checkpoint_epoch(stopped)}",
            flush=True,
        )
        # 128 + n: the launch stopped itself cleanly, after a checkpoint; -n: the signal ended it outright (a
        # SIGKILL, or any signal while the run is built or after its last epoch), which a shell shows as 128 + n
        if code not in (0, 128 + SIGNALS[name], -SIGNALS[name]):
            print(f"a launch failed with exit {code}: see {stopped / 'stdout.txt'}", file=sys.stderr)
            return 1
    code = launch(stopped, args.overrides).wait()
    print(f"final launch: exit {code}; {stops} stops", flush=True)

    failed = 0
    for what, equal, detail in compare(straight, stopped):
        failed += not equal
        print(f"{'ok  ' if equal else 'FAIL'} {what} ({detail})")
    if stops < args.stops:
        print(f"FAIL only {stops} of {args.stops} stops: give the run more epochs", flush=True)
    return 1 if failed or code != 0 or stops < args.stops else 0


if __name__ == "__main__":
    sys.exit(main())
