"""The paper's agent as one object: the world model, the actor, the twin critics and the acting policy (Fig. 2)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from torchrl_cdd.modules.world_model import CDDWorldModel

__all__ = ["CDDAgent"]


@dataclass
class CDDAgent:
    """The world model, the actor, the critic template and the acting policy that shares their weights."""

    world_model: CDDWorldModel
    actor: nn.Module
    critics: tuple[nn.Module, ...]
    policy: nn.Module

    @property
    def critic(self) -> nn.Module:
        """The first critic (the functional template of the twin critics in the SAC loss)."""
        return self.critics[0]

    def to(self, device: torch.device | str) -> CDDAgent:
        for m in (self.world_model, self.actor, *self.critics, self.policy):
            m.to(device)
        return self
