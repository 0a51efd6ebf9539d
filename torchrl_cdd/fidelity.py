"""The two fidelity modes of the package, resolved once into named flags (:doc:`/differences`).

* ``"reference"``: everything that changes what the agent sees, does or learns follows the authors' code, its
  quirks included. Every preset of the paper's experiments uses it, and the components default to it.
* ``"improved"``: this package's corrections (a proper tanh log-density, losses averaged over valid steps only,
  bootstrapping through the time limit, one SAC pass, ...).

A mode is a name for one set of :class:`FidelityFlags`, one flag per row of the table in :doc:`/differences`
(``True``: as the authors' code). :func:`fidelity_flags` is the one place that reads a mode's name; every builder
and component takes either the name or the flags, and reads only the flags. A run can start from a mode and
change single flags (``fidelity=reference fidelity_flags.done_at_time_limit=false``)::

    >>> flags = fidelity_flags("reference", done_at_time_limit=False)
    >>> flags.padding_dilution, flags.done_at_time_limit
    (True, False)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

__all__ = ["FIDELITY_MODES", "Fidelity", "FidelityFlags", "FIDELITY_FLAG_NAMES", "check_fidelity", "fidelity_flags"]

Fidelity = Literal["reference", "improved"]
#: The accepted values of every ``fidelity`` argument.
FIDELITY_MODES: tuple[str, ...] = ("reference", "improved")


@dataclass(frozen=True)
class FidelityFlags:
    """Each difference between the authors' code and this package's corrections, as a flag (``True``: the
    authors' way). One field per row of :doc:`/differences`, in its order.

    Attributes:
        done_at_time_limit: the critic target stops at the 30-step limit as well as at a win (``done`` as the
            terminal key); ``False``: TorchRL's bootstrap through ``truncated``.
        padding_dilution: the accuracy, complexity and critic losses average over every padded slot
            (reference_code.rst quirk #8); ``False``: over valid steps only.
        batchnorm_over_padding: the encoders' and decoders' BatchNorm statistics include the padded frames.
        sequential_sac: critics, then the actor on the updated critics, then α on a fresh sample (three SAC passes);
            ``False``: one SAC forward and backward pass.
        store_after_update: an epoch's update runs before its episode is stored, so epoch 1 has no update;
            ``False``: the episode is stored first and the first update is at epoch 1.
        reference_tanh: the tanh log-density with the reference's log(1 − a² + 1e-6) correction; ``False``:
            TorchRL's exact one.
        silent_voice_init: the heads that read the robot's always-silent voice start from the reference's
            Xavier-normal fan-in (520 + e_m).
        reference_robot: the authors' robot body: colliding wheels and camera discs, pure black parts.
        white_floor: the authors' white floor; ``False``: a light warm-grey one.
        default_light: PyBullet's default camera light; ``False``: a fixed directional light.
        gaussian_resize: the 32 → 16 camera resize of ``skimage.transform.resize`` (Gaussian pre-filter, then
            block mean); ``False``: the plain block mean.
        zbuffer_depth: the depth channel is the raw z-buffer, min-max normalised per image; ``False``: metric
            depth over the far plane.
        reference_near_plane: the camera's near plane at 0.91 from the eye; ``False``: 0.92.
        joint_overshoot: a joint past its software limit is only restored afterwards (overshoot up to about 0.04
            rad); ``False``: each substep's target also stops it at the limit.
        silent_control_feedback: in the pseudo-exception control, performing the goal is answered with silence
            (quirk #6); ``False``: with its name.
    """

    done_at_time_limit: bool
    padding_dilution: bool
    batchnorm_over_padding: bool
    sequential_sac: bool
    store_after_update: bool
    reference_tanh: bool
    silent_voice_init: bool
    reference_robot: bool
    white_floor: bool
    default_light: bool
    gaussian_resize: bool
    zbuffer_depth: bool
    reference_near_plane: bool
    joint_overshoot: bool
    silent_control_feedback: bool

    def __post_init__(self) -> None:
        for name, value in self.as_dict().items():
            if not isinstance(value, bool):
                raise TypeError(f"fidelity flag {name} must be True or False, got {value!r}")

    def as_dict(self) -> dict[str, bool]:
        """``{flag: value}`` in the table's order (what a run records)."""
        return dataclasses.asdict(self)

    @property
    def first_update_epoch(self) -> int:
        """The epoch of the first update: 2 where the update runs before the episode is stored (epoch 1's replay
        is empty), else 1."""
        return 2 if self.store_after_update else 1


#: The flags' names, in the table's order.
FIDELITY_FLAG_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(FidelityFlags))


def check_fidelity(fidelity: str) -> Fidelity:
    """``fidelity`` itself if it names a mode; otherwise a ``ValueError`` that lists the modes."""
    if fidelity not in FIDELITY_MODES:
        raise ValueError(f"fidelity must be one of {', '.join(FIDELITY_MODES)}, got {fidelity!r}")
    return fidelity  # type: ignore[return-value]


def fidelity_flags(fidelity: str | FidelityFlags = "reference", **overrides: bool) -> FidelityFlags:
    """The flags of a mode (``"reference"``: every flag ``True``; ``"improved"``: every flag ``False``), or of
    given flags, with ``overrides`` changing single flags by name. An unknown mode or flag, or a value that is not
    a bool, is a ``ValueError`` / ``TypeError`` naming it."""
    if isinstance(fidelity, FidelityFlags):
        flags = fidelity
    else:
        reference = check_fidelity(fidelity) == "reference"
        flags = FidelityFlags(**dict.fromkeys(FIDELITY_FLAG_NAMES, reference))
    unknown = sorted(set(overrides) - set(FIDELITY_FLAG_NAMES))
    if unknown:
        raise ValueError(
            f"unknown fidelity flag(s) {', '.join(unknown)}; the flags are {', '.join(FIDELITY_FLAG_NAMES)}"
        )
    return dataclasses.replace(flags, **overrides) if overrides else flags
