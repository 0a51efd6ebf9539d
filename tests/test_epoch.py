"""One epoch of a run (torchrl_cdd.trainers.epoch): its clocks, and its steps in the documented order on TorchRL's
Trainer, with the store before or after the update as the fidelity says."""

from __future__ import annotations

from pathlib import Path

import pytest

from torchrl_cdd.trainers import CDDTrainingRun
from torchrl_cdd.trainers.clocks import Clock, EpochClocks


def test_clocks_say_which_epochs_run_a_step() -> None:
    clocks = EpochClocks.of(test_every=3, sweep_every=4, strip_every=0, log_every=2, checkpoint_every=2)
    epochs = range(0, 6)
    assert [e for e in epochs if clocks.test.due(e)] == [0, 3]  # the generalisation test runs at epoch 0 too
    assert [e for e in epochs if clocks.sweep.due(e)] == [4]
    assert [e for e in epochs if clocks.strip.due(e)] == []  # 0: never
    assert [e for e in range(1, 6) if clocks.checkpoint.due(e, epochs=5)] == [2, 4, 5]  # and the last epoch
    assert [e for e in range(1, 6) if clocks.log.due(e, epochs=5)] == [2, 4, 5]
    with pytest.raises(ValueError, match="clock sweep: every must be a non-negative int, got -1"):
        Clock("sweep", -1)


@pytest.mark.parametrize(("fidelity", "stored_at_update"), [("reference", 1), ("improved", 2)])
def test_an_epoch_runs_its_steps_in_order(tmp_path: Path, fidelity: str, stored_at_update: int) -> None:
    """collect → store → record → update → evaluate → log → checkpoint → progress, each epoch; with the reference's
    timing epoch 2's update sees one stored episode (its own is stored after it), with the improved one two."""
    run = CDDTrainingRun(
        tmp_path, epochs=2, seed=0, fidelity=fidelity, vocabulary=1, batch_size=1, replay_capacity=4, test_every=2,
        sweep_every=0, strip_every=0, logger=None, progress_bar=False, checkpoint_every=2, keep_every=0,
        scalar_every=1,
    )  # fmt: skip
    epoch, calls = run.epoch, []

    def spy(owner: object, name: str, label: str | None = None) -> None:
        original = getattr(owner, name)

        def wrapped(*args, **kwargs):
            calls.append((label or name, run.counter.epoch, len(run.replay)))
            return original(*args, **kwargs)

        setattr(owner, name, wrapped)

    spy(epoch.replay, "extend", "store")
    spy(epoch.statistics, "record_training", "record")
    spy(run.stepper, "update")
    spy(epoch.evaluation, "run", "evaluate")
    spy(epoch.metrics, "flush", "log")
    spy(epoch.checkpointer, "save", "checkpoint")
    spy(epoch.progress_display, "show", "progress")
    run.train()
    names = [c[0] for c in calls]
    first = ["store", "record"] if fidelity == "reference" else ["store", "record", "update"]
    assert names == [*first, "evaluate", "log", "progress", "store", "record", "update", "evaluate", "log",
                     "checkpoint", "progress"]  # fmt: skip
    assert [c[1] for c in calls if c[0] == "evaluate"] == [1, 2]  # after the epoch is counted
    assert [c[2] for c in calls if c[0] == "update"][-1] == stored_at_update
