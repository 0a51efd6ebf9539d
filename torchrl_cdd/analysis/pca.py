"""PCA of the command latents: do verbs, colours and shapes get their own directions? (paper Figs. 5 and 8)

reference_code.rst §5.2. The points are the 16-D posterior samples of the command latent (mu + sigma * eps), one per valid
step, labelled with the commanded goal's verb, colour and shape. The analysis:

1. :class:`sklearn.preprocessing.StandardScaler` on all points, then ``PCA(n_components=2, random_state=42)``
   fitted on all points.
2. The reference then "aligns" the projection with itself by :func:`scipy.spatial.procrustes`, which only
   centres it and scales it to unit Frobenius norm; ``unit_norm=True`` does the same (it changes no shape in the
   figure, only the axis numbers).
3. Three panels from the one projection (verb x colour, verb x shape, colour x shape); each marker is the
   **centroid** of the projections of all points that share that pair of attributes.

This module works from arrays (:class:`CommandLatents`): collecting them from a checkpoint (every goal, several
episodes each, two *distinct* objects in the scene, unlike the reference's quirk #5) belongs to the code that
runs the agent. :meth:`CommandLatents.save` / :meth:`CommandLatents.load` fix the ``.npz`` format that the
``python -m torchrl_cdd.analysis pca`` command reads. The figure is
:func:`torchrl_cdd.analysis.figures.plot_command_pca`; :func:`write_embedding` sends the points to TensorBoard's
embedding projector with verb, colour and shape labels.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import spearmanr
from sklearn.decomposition import PCA
from sklearn.preprocessing import StandardScaler

from torchrl_cdd.language import COLOURS, SHAPES, VERBS, Goal

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter

__all__ = [
    "ATTRIBUTES",
    "ATTRIBUTE_PAIRS",
    "CommandLatents",
    "CommandLatentPCA",
    "OrderAgreement",
    "command_latent_pca",
    "write_embedding",
]

#: The three labels of a command latent, in goal order.
ATTRIBUTES: tuple[str, ...] = ("verb", "colour", "shape")
#: The three panels of Figs. 5 and 8 (reference_code.rst §5.2).
ATTRIBUTE_PAIRS: tuple[tuple[str, str], ...] = (("verb", "colour"), ("verb", "shape"), ("colour", "shape"))
_SIZES = {"verb": len(VERBS), "colour": len(COLOURS), "shape": len(SHAPES)}
_NAMES = {"verb": VERBS, "colour": COLOURS, "shape": SHAPES}


@dataclass(frozen=True)
class CommandLatents:
    """Command-latent points and their goal labels.

    Attributes:
        points: float64 [N, D] (D = 16 for the paper's command latent).
        verb, colour, shape: int64 [N] indices into :data:`~torchrl_cdd.language.VERBS`,
            :data:`~torchrl_cdd.language.COLOURS`, :data:`~torchrl_cdd.language.SHAPES`.
        epoch: the training epoch of the checkpoint they came from, if known.
    """

    points: np.ndarray
    verb: np.ndarray
    colour: np.ndarray
    shape: np.ndarray
    epoch: int | None = None

    def __post_init__(self) -> None:
        points = np.asarray(self.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[0] < 3 or points.shape[1] < 2:
            raise ValueError(f"points must be [N, D] with N >= 3 and D >= 2, got shape {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ValueError("points hold NaN or infinity")
        object.__setattr__(self, "points", points)
        for name in ATTRIBUTES:
            raw = np.asarray(getattr(self, name))
            if raw.shape != (points.shape[0],):
                raise ValueError(f"{name} labels must have shape ({points.shape[0]},), got {raw.shape}")
            if raw.size and not np.issubdtype(raw.dtype, np.integer):
                raise ValueError(f"{name} labels must be integer indices, got dtype {raw.dtype}")
            labels = raw.astype(np.int64)
            if np.any((labels < 0) | (labels >= _SIZES[name])):
                bad = int(labels[(labels < 0) | (labels >= _SIZES[name])][0])
                raise ValueError(f"{name} label {bad} is outside [0, {_SIZES[name]})")
            object.__setattr__(self, name, labels)
        if self.epoch is not None:
            object.__setattr__(self, "epoch", int(self.epoch))

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def labels(self, attribute: str) -> np.ndarray:
        if attribute not in ATTRIBUTES:
            raise ValueError(f"attribute must be one of {ATTRIBUTES}, got {attribute!r}")
        return getattr(self, attribute)

    def save(self, path: str | Path) -> None:
        """Write an ``.npz`` with arrays ``points``, ``verb``, ``colour``, ``shape`` (and ``epoch`` if known)."""
        extra = {} if self.epoch is None else {"epoch": np.asarray(self.epoch)}
        np.savez_compressed(path, points=self.points, verb=self.verb, colour=self.colour, shape=self.shape, **extra)

    @classmethod
    def load(cls, path: str | Path) -> CommandLatents:
        """Read the ``.npz`` written by :meth:`save`."""
        with np.load(path) as data:
            missing = [k for k in ("points", *ATTRIBUTES) if k not in data]
            if missing:
                raise ValueError(f"{path}: missing arrays {missing} (need points, verb, colour, shape)")
            epoch = int(data["epoch"]) if "epoch" in data else None
            return cls(data["points"], data["verb"], data["colour"], data["shape"], epoch=epoch)


@dataclass(frozen=True)
class CommandLatentPCA:
    """The 2-D projection of the command latents and what produced it (reference_code.rst §5.2).

    Attributes:
        latents: the input points and labels.
        projection: float64 [N, 2], PC1 and PC2 of every point (centred, unit Frobenius norm if ``unit_norm``).
        explained_variance_ratio: [2], of the standardised data.
        components: [2, D], the principal axes in standardised coordinates.
        scaler: the fitted :class:`~sklearn.preprocessing.StandardScaler`.
        pca: the fitted :class:`~sklearn.decomposition.PCA`.
    """

    latents: CommandLatents
    projection: np.ndarray
    explained_variance_ratio: np.ndarray
    components: np.ndarray
    scaler: StandardScaler
    pca: PCA

    def centroids(self, attributes: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """The centroid of the projections of every label combination of ``attributes`` that occurs.

        Args:
            attributes: e.g. ``("verb", "colour")`` for the first panel, or ``("verb",)``.

        Returns:
            ``(keys, centres)``: int64 [K, len(attributes)] label combinations (sorted) and float64 [K, 2].
        """
        attrs = tuple(attributes)
        if not attrs or len(set(attrs)) != len(attrs) or any(a not in ATTRIBUTES for a in attrs):
            raise ValueError(f"attributes must be distinct names from {ATTRIBUTES}, got {attrs}")
        labels = np.stack([self.latents.labels(a) for a in attrs], axis=1)
        keys, inverse = np.unique(labels, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        counts = np.bincount(inverse, minlength=keys.shape[0]).astype(np.float64)
        centres = np.stack(
            [np.bincount(inverse, weights=self.projection[:, d], minlength=keys.shape[0]) / counts for d in range(2)],
            axis=1,
        )
        return keys.astype(np.int64), centres

    def order_agreement(self, of: str = "verb", within: str = "colour") -> tuple[OrderAgreement, OrderAgreement]:
        """How alike the order of one attribute's centroids is from group to group, on each component.

        Paper Fig. 5 reads a factorised command representation off the verb-and-colour panel: after 60,000 epochs
        the verbs keep one arrangement inside every colour, after 30,000 it is partly broken. This puts a number on
        that reading. For each group of ``within`` (each colour), the centroids of ``of`` (each verb's points of that
        colour) are ranked along a component; the measure is Spearman's rank correlation of those ranks between
        every pair of groups. 1 means the same order in every group; values near 0 mean no shared order.

        Args:
            of: the attribute whose order is compared (``"verb"``).
            within: the attribute that makes the groups (``"colour"``).

        Returns:
            One :class:`OrderAgreement` per component (PC1, PC2). Only the labels of ``of`` that occur in both
            groups of a pair are compared; a pair that shares fewer than three is left out.
        """
        if of not in ATTRIBUTES or within not in ATTRIBUTES or of == within:
            raise ValueError(f"of and within must be two distinct names from {ATTRIBUTES}, got {of!r}, {within!r}")
        keys, centres = self.centroids((within, of))
        groups = {int(g): (keys[keys[:, 0] == g, 1], centres[keys[:, 0] == g]) for g in np.unique(keys[:, 0])}
        per_component = []
        for component in range(2):
            correlations = []
            for a, b in combinations(sorted(groups), 2):
                shared, in_a, in_b = np.intersect1d(groups[a][0], groups[b][0], return_indices=True)
                if shared.size >= 3:
                    rho = spearmanr(groups[a][1][in_a, component], groups[b][1][in_b, component]).statistic
                    correlations.append(float(rho))
            if not correlations:
                raise ValueError(f"no two {within} groups share three {of} labels: nothing to compare")
            per_component.append(OrderAgreement(of, within, component + 1, tuple(correlations)))
        return per_component[0], per_component[1]


@dataclass(frozen=True)
class OrderAgreement:
    """Spearman correlations of one attribute's centroid order between groups, on one component.

    Attributes:
        of: the attribute whose order is compared.
        within: the attribute that makes the groups.
        component: 1 or 2.
        correlations: one per pair of groups compared.
    """

    of: str
    within: str
    component: int
    correlations: tuple[float, ...]

    @property
    def mean(self) -> float:
        return float(np.mean(self.correlations))

    @property
    def lowest(self) -> float:
        return float(np.min(self.correlations))

    def summary(self) -> str:
        return (
            f"{self.of} order within each {self.within}, PC{self.component}: mean Spearman {self.mean:.3f} "
            f"(lowest {self.lowest:.3f}) over {len(self.correlations)} pairs of {self.within}s"
        )


def command_latent_pca(latents: CommandLatents, *, random_state: int = 42, unit_norm: bool = True) -> CommandLatentPCA:
    """StandardScaler, then ``PCA(n_components=2, random_state=random_state)`` on all points (reference_code.rst §5.2).

    Args:
        latents: the points and labels.
        random_state: the PCA's seed (the reference's 42; it matters only for randomised solvers).
        unit_norm: centre the projection and scale it to unit Frobenius norm, as the reference's self-Procrustes.
    """
    scaler = StandardScaler()
    standardised = scaler.fit_transform(latents.points)
    pca = PCA(n_components=2, random_state=random_state)
    projection = pca.fit_transform(standardised)
    if unit_norm:
        projection = projection - projection.mean(axis=0)
        norm = float(np.linalg.norm(projection))
        if norm == 0.0:
            raise ValueError("every command latent projects to the same point: nothing to normalise")
        projection = projection / norm
    return CommandLatentPCA(
        latents=latents,
        projection=projection,
        explained_variance_ratio=np.asarray(pca.explained_variance_ratio_, dtype=np.float64),
        components=np.asarray(pca.components_, dtype=np.float64),
        scaler=scaler,
        pca=pca,
    )


def _metadata(latents: CommandLatents) -> list[list[str]]:
    return [
        [VERBS[v], COLOURS[c], SHAPES[s], Goal(int(v), int(c), int(s)).text]
        for v, c, s in zip(latents.verb, latents.colour, latents.shape, strict=True)
    ]


def write_embedding(
    writer: SummaryWriter | str | os.PathLike[str],
    latents: CommandLatents,
    *,
    tag: str = "command_latents",
    global_step: int | None = None,
) -> None:
    """Send the command latents to TensorBoard's embedding projector, labelled by verb, colour, shape and goal.

    Args:
        writer: a :class:`torch.utils.tensorboard.SummaryWriter`, or a log directory (a writer is opened on it and
            closed afterwards).
        latents: the points (the raw latents: the projector runs its own PCA / t-SNE / UMAP).
        tag: the embedding's name in the projector.
        global_step: the training epoch, if any (defaults to ``latents.epoch``).
    """
    import torch
    from torch.utils.tensorboard import SummaryWriter

    own = not isinstance(writer, SummaryWriter)
    sw = SummaryWriter(log_dir=str(writer)) if own else writer
    try:
        sw.add_embedding(
            torch.as_tensor(latents.points, dtype=torch.float32),
            metadata=_metadata(latents),
            metadata_header=["verb", "colour", "shape", "goal"],
            tag=tag,
            global_step=latents.epoch if global_step is None else global_step,
        )
        sw.flush()
    finally:
        if own:
            sw.close()
