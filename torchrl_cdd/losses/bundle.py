"""The losses of one update as one object: free energy (Eq. 1), curiosity (Eq. 3), SAC (Eq. 4) and the critics'
target updater."""

from __future__ import annotations

from dataclasses import dataclass

from torchrl.objectives import SoftUpdate

from torchrl_cdd.losses.free_energy import FreeEnergyLoss
from torchrl_cdd.losses.intrinsic import Curiosity
from torchrl_cdd.losses.sac import CuriositySACLoss

__all__ = ["CDDLosses"]


@dataclass
class CDDLosses:
    """The three loss modules of one update and the critics' target updater."""

    free_energy: FreeEnergyLoss
    #: any :class:`~torchrl_cdd.losses.Curiosity` (the paper's: :class:`~torchrl_cdd.losses.KLCuriosity`)
    curiosity: Curiosity
    sac: CuriositySACLoss
    target_updater: SoftUpdate
