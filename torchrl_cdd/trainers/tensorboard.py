"""TorchRL's :class:`~torchrl.record.loggers.TensorboardLogger` that a resumed run can reopen without duplicates."""

from __future__ import annotations

import os

from torch.utils.tensorboard import SummaryWriter
from torchrl.record.loggers import TensorboardLogger

__all__ = ["ResumableTensorboardLogger"]


class ResumableTensorboardLogger(TensorboardLogger):
    """A :class:`~torchrl.record.loggers.TensorboardLogger` whose writer purges events from ``purge_step`` on.

    A run resumed from the checkpoint of epoch N re-runs epochs N+1.. that an interrupted launch may already have
    logged; with ``purge_step=N + 1`` TensorBoard drops those stale events, so every step appears once. (TorchRL's
    logger takes no writer options; this subclass only passes ``purge_step`` to the ``SummaryWriter``.)
    """

    def __init__(self, exp_name: str, log_dir: str = "tb_logs", *, purge_step: int | None = None) -> None:
        self.purge_step = purge_step
        super().__init__(exp_name=exp_name, log_dir=log_dir)

    def _create_experiment(self) -> SummaryWriter:
        return SummaryWriter(log_dir=str(os.path.join(self.log_dir, self.exp_name)), purge_step=self.purge_step)
