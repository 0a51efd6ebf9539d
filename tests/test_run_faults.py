"""A run folder's faults: files a killed launch left, a full disk or a read-only folder at a checkpoint, a corrupt
last checkpoint, and a lock that two launches cannot hold at once."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from _runs import QUIET_RUN

from torchrl_cdd.trainers import CDDTrainingRun, CheckpointError, load_checkpoint
from torchrl_cdd.trainers.checkpoint import Checkpointer
from torchrl_cdd.trainers.run_folder import RunFolderError, RunFolderLock

ROOT = Path(__file__).resolve().parents[1]
SMALL = {**QUIET_RUN, "test_every": 0}


def _checkpointer(folder: Path) -> Checkpointer:
    return Checkpointer(folder, {"seed": 0})


def test_a_launch_removes_what_a_killed_one_left_and_says_so(tmp_path: Path, capsys) -> None:
    CDDTrainingRun(tmp_path, epochs=2, seed=0, checkpoint_every=1, **SMALL).train()
    folder = tmp_path / "checkpoints"
    left = [folder / ".last.pt.x1y2.tmp", folder / ".previous.pt.link", folder / ".epoch_2.pt.tmp"]
    for path in left:
        path.write_bytes(b"half a checkpoint")
    capsys.readouterr()
    run = CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=1, **SMALL)
    assert "removed 3 file(s) a stopped launch left" in capsys.readouterr().out
    run.train()
    assert sorted(p.name for p in folder.iterdir()) == ["last.pt", "previous.pt"]  # a run that ends leaves none
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # nor a lock


def test_a_failed_write_keeps_the_last_two_checkpoints(tmp_path: Path, monkeypatch) -> None:
    checkpointer = _checkpointer(tmp_path)
    for epoch in (1, 2):
        checkpointer.save(epoch, {"w": torch.full((2,), float(epoch))})

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(CheckpointError, match=rf"in {str(tmp_path)!r}: No space left on device"):
        checkpointer.save(3, {"w": torch.zeros(2)})
    monkeypatch.undo()
    assert load_checkpoint(tmp_path / "last.pt")["epoch"] == 2
    assert load_checkpoint(tmp_path / "previous.pt")["epoch"] == 1
    assert checkpointer.leftovers() == []


def test_the_kept_checkpoint_is_the_last_one_under_a_second_name(tmp_path: Path) -> None:
    checkpointer = Checkpointer(tmp_path, {"seed": 0}, keep_every=2)
    for epoch in (1, 2, 3):
        checkpointer.save(epoch, {"w": torch.full((2,), float(epoch))})
    assert load_checkpoint(tmp_path / "epoch_2.pt")["epoch"] == 2
    assert (
        load_checkpoint(tmp_path / "previous.pt")["epoch"] == 2 and load_checkpoint(tmp_path / "last.pt")["epoch"] == 3
    )
    assert checkpointer.leftovers() == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_checkpoint_folder_stops_the_launch_before_it_trains(tmp_path: Path) -> None:
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints").chmod(0o555)
    try:
        with pytest.raises(RunFolderError, match=r"cannot write to .*checkpoints.*Permission denied"):
            CDDTrainingRun(tmp_path, epochs=2, seed=0, checkpoint_every=1, **SMALL)
    finally:
        (tmp_path / "checkpoints").chmod(0o755)
    assert not (tmp_path / "episodes.csv").exists()


def test_the_writable_check_names_the_folder_and_the_cause(tmp_path: Path, monkeypatch) -> None:
    import tempfile

    from torchrl_cdd.trainers import run_folder

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "NamedTemporaryFile", refuse)
    with pytest.raises(RunFolderError, match=rf"cannot write to {str(tmp_path)!r} \(Permission denied\)"):
        run_folder.check_writable(tmp_path)


def test_a_corrupt_last_checkpoint_resumes_from_the_one_before_and_says_so(tmp_path: Path, capsys) -> None:
    straight = CDDTrainingRun(tmp_path / "straight", epochs=4, seed=2, checkpoint_every=0, **SMALL)
    straight.train()
    folder = tmp_path / "run" / "checkpoints"
    CDDTrainingRun(tmp_path / "run", epochs=3, seed=2, checkpoint_every=1, **SMALL).train()
    data = (folder / "last.pt").read_bytes()
    (folder / "last.pt").write_bytes(data[: len(data) // 2])  # truncated
    capsys.readouterr()
    resumed = CDDTrainingRun(tmp_path / "run", epochs=4, seed=2, checkpoint_every=1, **SMALL)
    out = capsys.readouterr().out
    assert "corrupt or truncated" in out and "resuming from the checkpoint before it" in out and "(epoch 2)" in out
    assert resumed.counter.epoch == 2
    resumed.train()
    for k, v in straight.losses.sac.state_dict().items():
        assert torch.equal(v, resumed.losses.sac.state_dict()[k]), k
    assert (tmp_path / "run" / "episodes.csv").read_text() == (tmp_path / "straight" / "episodes.csv").read_text()
    launches = (tmp_path / "run" / "launches.csv").read_text().splitlines()
    assert ",previous.pt," in launches[-1]


def test_a_corrupt_last_checkpoint_without_a_good_one_before_is_refused_naming_both(tmp_path: Path) -> None:
    folder = tmp_path / "checkpoints"
    checkpointer = _checkpointer(folder)
    checkpointer.save(1, {"w": torch.zeros(2)})
    checkpointer.save(2, {"w": torch.ones(2)})
    for name in ("last.pt", "previous.pt"):
        (folder / name).write_text("not a zip")
    with pytest.raises(CheckpointError, match=r"last\.pt' is not a checkpoint.*previous\.pt'.*not a checkpoint"):
        checkpointer.find("auto")


HOLD = textwrap.dedent(
    """
    import sys, time
    from torchrl_cdd.trainers.run_folder import RunFolderLock
    lock = RunFolderLock(sys.argv[1]); lock.acquire(); print("held", flush=True); time.sleep(60)
    """
)


def test_the_lock_is_the_kernels_and_cannot_be_held_twice(tmp_path: Path) -> None:
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunFolderError, match=rf"in use by pid {holder.pid}"):
            RunFolderLock(tmp_path).acquire()
        holder.kill()  # SIGKILL: no release; the kernel frees the lock, the file stays
        holder.wait()
        assert (tmp_path / ".lock").exists()
        lock = RunFolderLock(tmp_path)
        lock.acquire()  # no takeover step, so no window between checking the holder and taking it
        with pytest.raises(RunFolderError, match="in use"):
            RunFolderLock(tmp_path).acquire()
        lock.release()
        assert not (tmp_path / ".lock").exists()
    finally:
        holder.kill()


def test_a_lock_released_while_another_launch_opened_it_is_taken_on_the_new_file(tmp_path: Path, monkeypatch) -> None:
    """The holder removes the file as it releases: a launch that opened the old file locks it, sees that it is no
    longer the folder's lock file, and locks the new one; so two launches never both believe they hold it."""
    first = RunFolderLock(tmp_path)
    first.acquire()
    import torchrl_cdd.trainers.run_folder as run_folder

    real_flock = run_folder.fcntl.flock
    calls = {"n": 0}

    def release_in_between(fd, operation):
        calls["n"] += 1
        if calls["n"] == 1:  # the first holder releases after our open, before our lock
            first.release()
        return real_flock(fd, operation)

    monkeypatch.setattr(run_folder.fcntl, "flock", release_in_between)
    second = RunFolderLock(tmp_path)
    second.acquire()
    monkeypatch.undo()
    assert calls["n"] == 2 and second.held
    third = RunFolderLock(tmp_path)
    with pytest.raises(RunFolderError, match="in use"):
        third.acquire()
    second.release()


def test_a_checkpoint_fault_during_training_is_one_line_exit_2_and_in_the_log(tmp_path: Path) -> None:
    """A disk that fills at a checkpoint: one line naming the folder and the cause, exit code 2, the line in
    train_cdd.log, no traceback; the checkpoints already written stay."""
    script = textwrap.dedent(
        f"""
        import sys, torch
        import torchrl_cdd.trainers.checkpoint as checkpoint
        real, calls = torch.save, {{"n": 0}}
        def save(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] == 3:
                raise OSError(28, "No space left on device")
            return real(*args, **kwargs)
        checkpoint.torch.save = save
        sys.argv = [sys.argv[0], "preset=smoke", "epochs=6", "checkpoint.every=2", "eval.sweep_every=0",
                    "logger.backend=none", "logger.progress_bar=false", "hydra.run.dir={tmp_path}"]
        from torchrl_cdd.train import run
        run()
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "No space left on device" in errors[0] and str(tmp_path / "checkpoints") in errors[0]
    assert "Traceback" not in done.stderr
    assert errors[0] in (tmp_path / "train_cdd.log").read_text()
    assert load_checkpoint(tmp_path / "checkpoints" / "last.pt")["epoch"] == 4
    assert load_checkpoint(tmp_path / "checkpoints" / "previous.pt")["epoch"] == 2


def test_a_signal_the_launch_was_started_ignoring_stays_ignored() -> None:
    """SIGHUP under ``nohup``: the user asked the run to survive a closed terminal."""
    import signal

    from torchrl_cdd.trainers.progress import Progress

    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        progress = Progress(1, statistics=None, progress_bar=False)
        progress.setup(0)
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) == progress._on_signal
        progress.shutdown()
    finally:
        signal.signal(signal.SIGHUP, previous)


def test_a_launch_killed_during_the_pending_evaluation_leaves_no_duplicate_rows(tmp_path: Path, monkeypatch) -> None:
    """A stop during a sweep leaves its epoch's evaluation pending; the next launch evaluates it first and writes its
    rows. Killed before that launch's checkpoint, the one after must cut those rows (they follow the checkpoint),
    so the run ends as an uninterrupted one, TensorBoard included."""
    import signal

    import torchrl_cdd.trainers.evaluation as evaluation
    from torchrl_cdd.trainers.checkpoint import Checkpointer

    settings = dict(SMALL, test_every=2, sweep_every=2, sweep_max_goals=1, epochs=4, seed=4, logger="tensorboard")
    straight = CDDTrainingRun(tmp_path / "straight", checkpoint_every=0, **settings)
    straight.train()

    run_dir = tmp_path / "stopped"
    first = CDDTrainingRun(run_dir, checkpoint_every=0, **settings)
    real_run_episode = evaluation.run_episode

    def stop_in_the_sweep(env, policy, **kwargs):
        if "goal" in kwargs:
            first.request_stop(signal.SIGTERM)
        return real_run_episode(env, policy, **kwargs)

    monkeypatch.setattr(evaluation, "run_episode", stop_in_the_sweep)
    first.train()
    monkeypatch.undo()
    assert load_checkpoint(run_dir / "checkpoints" / "last.pt")["state"]["evaluation"]["pending"] == 2

    class Killed(BaseException):
        pass

    def killed(self, epoch, state=None):
        raise Killed  # as SIGKILL after the pending evaluation wrote its rows, before its checkpoint

    second = CDDTrainingRun(run_dir, checkpoint_every=0, **settings)
    monkeypatch.setattr(Checkpointer, "save", killed)
    with pytest.raises(Killed):
        second.train()
    monkeypatch.undo()
    assert [r for r in (run_dir / "episodes.csv").read_text().splitlines() if r.startswith("2,sweep")]  # written
    CDDTrainingRun(run_dir, checkpoint_every=0, **settings).train()
    assert (run_dir / "episodes.csv").read_text() == (tmp_path / "straight" / "episodes.csv").read_text()

    def scalars(folder: Path) -> list[str]:
        return [r for r in (folder / "scalars.csv").read_text().splitlines() if ",time/" not in r]

    assert scalars(run_dir) == scalars(tmp_path / "straight")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    def events(folder: Path) -> dict[str, list[tuple[int, float]]]:
        acc = EventAccumulator(str(folder / "tb"), size_guidance={"scalars": 0})
        acc.Reload()
        tags = [t for t in acc.Tags()["scalars"] if not t.startswith("time/")]
        return {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in tags}

    assert events(run_dir) == events(tmp_path / "straight")


def test_the_behaviour_film_draws_no_number_that_training_uses(tmp_path: Path) -> None:
    """The dashboard's film (every logger.strip_every epochs) is isolated as a sweep is: a run with it trains and
    tests exactly as one without it."""
    settings = dict(SMALL, test_every=2, epochs=4, seed=3, logger="tensorboard")
    plain = CDDTrainingRun(tmp_path / "plain", checkpoint_every=0, **settings)
    plain.train()
    filmed = CDDTrainingRun(tmp_path / "filmed", checkpoint_every=0, **{**settings, "strip_every": 2})
    filmed.train()
    assert (tmp_path / "filmed" / "episodes.csv").read_text() == (tmp_path / "plain" / "episodes.csv").read_text()
    for k, v in plain.losses.sac.state_dict().items():
        assert torch.equal(v, filmed.losses.sac.state_dict()[k]), k
