"""The robot's action and its one check, shared by the arena and the episode engine.

An action is four speeds in [-1, 1]: [left wheel, right wheel, arm yaw, arm pitch] (paper "Methods"; :doc:`/arena`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ACTION_SIZE", "validate_action"]

ACTION_SIZE = 4  # [left wheel, right wheel, arm yaw speed, arm pitch speed]


def validate_action(
    action: ArrayLike, *, clip: bool = False, tolerance: float = 0.0, dtype: type[np.floating] = np.float32
) -> np.ndarray:
    """Check an action and return it as ``dtype`` ``(4,)``.

    Raises:
        ValueError: the action is not a real floating-point array of shape (4,), holds NaN or inf, or (unless
            ``clip``) lies outside [-1, 1] by more than ``tolerance``. Values within the tolerance, and with
            ``clip=True`` any out-of-range value, are clipped to [-1, 1].
    """
    if hasattr(action, "detach"):  # a torch tensor, possibly on an accelerator
        action = action.detach().cpu().numpy()
    a = np.asarray(action)
    if a.dtype.kind != "f":
        raise ValueError(f"action must be a floating-point array, got dtype {a.dtype}")
    if a.shape != (ACTION_SIZE,):
        raise ValueError(f"action must have shape ({ACTION_SIZE},), got {tuple(a.shape)}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise ValueError(
            f"action holds non-finite values (NaN or inf) at indices {np.flatnonzero(bad).tolist()}: {a.tolist()}"
        )
    outside = np.abs(a) > 1.0 + tolerance
    if not clip and outside.any():
        raise ValueError(
            f"action {a.tolist()} is outside [-1, 1] (indices {np.flatnonzero(outside).tolist()}); "
            "pass clip_actions=True to clip instead"
        )
    return np.clip(a, -1.0, 1.0).astype(dtype)
