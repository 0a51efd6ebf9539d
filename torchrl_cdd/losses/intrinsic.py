"""The curiosity protocol: what the SAC loss and the optimisation stepper need of a curiosity, and nothing more.

A curiosity is a module that, called on a batch of transitions, writes its intrinsic reward r^int (paper Eq. 3; the
Q target of Eq. 4 adds it to the task's reward) under :attr:`Curiosity.intrinsic_reward_key`, detached and shaped
like the reward, and, for the dashboards, one term per name of :attr:`Curiosity.terms` under
:meth:`Curiosity.term_key`. :class:`~torchrl_cdd.losses.CuriositySACLoss` reads the reward key (or runs the module
first, given one), and :class:`~torchrl_cdd.trainers.CDDOptimizationStepper` runs it between the world model's
step and the SAC's and logs its terms as ``curiosity/<name>``; neither knows which curiosity it is.
:class:`~torchrl_cdd.losses.KLCuriosity` (the paper's: the η-weighted KL per modality, paper Table S9) is one; a
curiosity of one's own is any module with these four members (docs: losses, "A curiosity of your own").
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from tensordict import TensorDictBase
from tensordict.utils import NestedKey

__all__ = ["Curiosity"]


@runtime_checkable
class Curiosity(Protocol):
    """A module that writes an intrinsic reward under a documented key (see the module docstring)."""

    #: where the detached r^int goes, shaped like the reward (``("next", "intrinsic_reward")`` by default)
    intrinsic_reward_key: NestedKey
    #: what it reads, for the loss's ``in_keys`` (TorchRL's convention)
    in_keys: list[NestedKey]

    @property
    def terms(self) -> tuple[str, ...]:
        """The names of the terms it writes for the dashboards (the KL curiosity: each modality with η > 0)."""
        ...

    def term_key(self, name: str) -> NestedKey:
        """The key of term ``name``."""
        ...

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase: ...
