"""The settings of the short, quiet training runs the run-folder tests make: the smallest vocabulary, tiny batches,
no sweeps, no logger, no progress bar."""

from __future__ import annotations

QUIET_RUN: dict[str, object] = dict(
    vocabulary=1,
    batch_size=2,
    replay_capacity=8,
    rolling_window=10,
    sweep_every=0,
    unlearned_every=0,
    scalar_every=2,
    strip_every=0,
    progress_bar=False,
    keep_every=0,
    logger=None,
)
