"""TorchRL's :class:`~torchrl.record.loggers.TensorboardLogger` that a resumed run can reopen without duplicates,
and whose hyperparameters live in the run's own event file, with the run's success rates as their metrics."""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from PIL import Image
from tensorboard.compat.proto.summary_pb2 import Summary
from tensorboard.plugins.hparams import api_pb2, plugin_data_pb2
from torch.utils.tensorboard import SummaryWriter
from torch.utils.tensorboard.summary import hparams as hparams_summaries
from torch.utils.tensorboard.summary import scalar as scalar_summary
from torchrl.record.loggers import TensorboardLogger

from torchrl_cdd.trainers.tags import tag_description

__all__ = ["ResumableTensorboardLogger", "HPARAM_METRICS", "DASHBOARD_LAYOUT", "hparam_value"]

#: the scalar tags that TensorBoard's HParams tab shows as each run's metrics (their latest values)
HPARAM_METRICS: tuple[str, ...] = ("train/success", "train/learned", "eval/unlearned")

#: The dashboard's first tab (TensorBoard's Custom Scalars): what a run is judged by, one chart each, as
#: ``{category: {chart: [tag regexes]}}`` over the tags of docs/training.rst, "Dashboards".
DASHBOARD_LAYOUT: dict[str, dict[str, list[str]]] = {
    "1 success": {
        "learned goals (rolling, training episodes)": [r"train/learned$", r"train/success$"],
        "unlearned goals (generalisation test; deterministic sweep)": [
            r"eval/unlearned$",
            r"eval/sweep_deterministic/unlearned$",
        ],
        "learned goals per verb": [r"train/learned/.*"],
    },
    "2 free energy": {
        "prediction error per modality (negative log-likelihood, the accuracy term before υ; lower is better)": [
            r"train/nll_.*",
            r"loss/accuracy_.*",
        ],
        "complexity per modality (KL of posterior to prior, before β)": [r"train/kl_.*", r"loss/complexity_.*"],
    },
    "3 exploration": {
        "alpha (entropy weight)": [r"train/alpha$"],
        "policy entropy": [r"train/entropy$"],
        "curiosity per modality and the rewards per step": [
            r"curiosity/.*",
            r"train/intrinsic_reward$",
            r"train/extrinsic_reward$",
        ],
    },
    "4 critics": {
        "Q of the policy's actions; the critics' spread over actions": [r"train/q_value$", r"train/q_action_spread$"],
        "critic loss": [r"loss/qvalue$"],
    },
}


def hparam_value(value: object) -> bool | int | float | str:
    """A hyperparameter as TensorBoard's HParams plugin stores it: numbers and booleans as they are (so they sort
    and filter as numbers), anything else as its text. (``None``, a setting left to its default, is not logged at
    all: :meth:`ResumableTensorboardLogger.log_hparams`.)"""
    if isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


class ResumableTensorboardLogger(TensorboardLogger):
    """A :class:`~torchrl.record.loggers.TensorboardLogger` whose writer purges events from ``purge_step`` on, and
    whose :meth:`log_hparams` writes into the run's own event file.

    A run resumed from the checkpoint of epoch N re-runs epochs N+1.. that an interrupted launch may already have
    logged; with ``purge_step=N + 1`` TensorBoard drops those stale events, so every step appears once. (TorchRL's
    logger takes no writer options; this subclass only passes ``purge_step`` to the ``SummaryWriter``.)
    """

    def __init__(self, exp_name: str, log_dir: str = "tb_logs", *, purge_step: int | None = None) -> None:
        self.purge_step = purge_step
        self._described: set[str] = set()
        super().__init__(exp_name=exp_name, log_dir=log_dir)

    def log_scalar(self, name: str, value: float, step: int | None = None) -> None:
        """TorchRL's ``log_scalar``; the first value of a tag carries its chart's description
        (:func:`~torchrl_cdd.trainers.tags.tag_description`, the docs' tag table), which TensorBoard shows on the
        chart (it keeps the first metadata of a tag). ``SummaryWriter.add_scalar`` takes no description."""
        description = None if name in self._described else tag_description(name)
        self._described.add(name)
        writer = self.experiment.file_writer
        if description is None or writer is None:
            super().log_scalar(name, value, step)
            return
        summary = scalar_summary(name, float(value))
        summary.value[0].metadata.summary_description = description
        writer.add_summary(summary, step)

    def _create_experiment(self) -> SummaryWriter:
        return SummaryWriter(log_dir=str(os.path.join(self.log_dir, self.exp_name)), purge_step=self.purge_step)

    def log_layout(self, layout: Mapping[str, Mapping[str, Sequence[str]]] = DASHBOARD_LAYOUT) -> None:
        """The dashboard's Custom Scalars tab: ``layout`` (:data:`DASHBOARD_LAYOUT` by default), one multi-line
        chart per entry, written once, into the run's own event file, when a run starts."""
        self.experiment.add_custom_scalars(
            {
                category: {chart: ["Multiline", list(tags)] for chart, tags in charts.items()}
                for category, charts in layout.items()
            }
        )

    def log_gif(self, tag: str, frames: np.ndarray, *, step: int, fps: float) -> None:
        """``frames`` (``(F, H, W, 3)`` uint8) as a looping animated GIF, each frame shown ``1000 / fps`` ms, in
        TensorBoard's Images tab as ``add_video``'s would be. ``SummaryWriter.add_video`` encodes through moviepy,
        whose GIF carries no frame time (browsers then play it at their own speed); Pillow writes it here."""
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or not len(frames):
            raise ValueError(f"log_gif needs (F, H, W, 3) uint8 frames, got {frames.shape} {frames.dtype}")
        images = [Image.fromarray(frame) for frame in frames]
        buffer = io.BytesIO()
        images[0].save(
            buffer, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
        )
        height, width = frames.shape[1:3]
        image = Summary.Image(height=height, width=width, colorspace=3, encoded_image_string=buffer.getvalue())
        writer = self.experiment.file_writer
        if writer is None:
            raise RuntimeError("the TensorBoard writer is closed: log_gif needs the run's logger open")
        writer.add_summary(Summary(value=[Summary.Value(tag=tag, image=image)]), global_step=step)

    def log_hparams(self, cfg: Mapping[str, Any], metrics: Sequence[str] = HPARAM_METRICS) -> None:
        """Write ``cfg`` (a flat mapping) as the run's hyperparameters, with ``metrics`` (scalar tags this run logs)
        as their metrics.

        TorchRL's ``log_hparams`` calls ``SummaryWriter.add_hparams``, which opens a timestamped sub-run beside the
        run (each run then appears twice, the copy without scalars) and logs no metric. Here the three HParams
        summaries go into the run's own event file, and TensorBoard reads each metric's value from the run's
        scalars of that tag. A setting whose value is ``None`` (left to its preset's or fidelity's default) is left
        out, so that its cell is empty rather than the text "None" in a column of numbers (which would make
        TensorBoard sort and filter the column as text).
        """
        values = {str(k): hparam_value(v) for k, v in cfg.items() if v is not None}
        writer = self.experiment.file_writer  # the SummaryWriter's public FileWriter (None once it is closed)
        if writer is None:
            raise RuntimeError("the TensorBoard writer is closed: log_hparams needs the run's logger open")
        for summary in _with_booleans(hparams_summaries(values, {tag: 0.0 for tag in metrics}), values):
            writer.add_summary(summary)


def _with_booleans(summaries: Sequence[Any], values: Mapping[str, object]) -> list[Any]:
    """torch's ``hparams`` tests ``isinstance(v, (int, float))`` first, so a bool becomes the number 0 or 1: here
    each bool's value and type are set back to a boolean in the experiment and session summaries (TensorBoard then
    shows true/false and filters by them)."""
    booleans = {k for k, v in values.items() if isinstance(v, bool)}
    out = []
    for summary in summaries:
        metadata = summary.value[0].metadata.plugin_data
        data = plugin_data_pb2.HParamsPluginData.FromString(metadata.content)
        if data.HasField("experiment"):
            for info in data.experiment.hparam_infos:
                if info.name in booleans:
                    info.type = api_pb2.DATA_TYPE_BOOL
        if data.HasField("session_start_info"):
            for name in booleans:
                data.session_start_info.hparams[name].bool_value = bool(values[name])
        metadata.content = data.SerializeToString()
        out.append(summary)
    return out
