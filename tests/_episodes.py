"""Synthetic padded episode batches, as the replay holds them, shared by the update tests."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from torchrl_cdd import keys


def padded_episodes(lengths: tuple[int, ...] = (5, 3, 4), steps: int = 5, seed: int = 1) -> TensorDict:
    """A padded [B, T] batch of whole episodes as the replay holds them (zeros and mask False after the end)."""
    g = torch.Generator().manual_seed(seed)
    b = len(lengths)
    mask = torch.arange(steps).expand(b, steps) < torch.tensor(lengths).unsqueeze(1)

    def observations() -> dict[str, torch.Tensor]:
        return {
            keys.VISION: torch.rand(b, steps, 4, 16, 16, generator=g),
            keys.TOUCH: torch.rand(b, steps, 16, generator=g),
            keys.PROPRIOCEPTION: torch.rand(b, steps, 4, generator=g),
            keys.COMMAND: torch.randint(0, 18, (b, steps, 3), generator=g),
            keys.FEEDBACK: torch.randint(0, 18, (b, steps, 3), generator=g),
        }

    action = torch.rand(b, steps, 4, generator=g) * 2 - 1
    last = mask & ~torch.cat([mask[:, 1:], torch.zeros(b, 1, dtype=torch.bool)], dim=1)
    is_init = torch.zeros(b, steps, 1, dtype=torch.bool)
    is_init[:, 0] = True
    td = TensorDict(
        {
            **observations(),
            keys.ACTION: action,
            keys.PREV_ACTION: torch.cat([torch.zeros(b, 1, 4), action[:, :-1]], dim=1),
            keys.IS_INIT: is_init,
            keys.MASK: mask,
            "next": {
                **observations(),
                keys.REWARD: torch.rand(b, steps, 1, generator=g),
                keys.DONE: last.unsqueeze(-1),
                keys.TERMINATED: last.unsqueeze(-1),
                keys.TRUNCATED: torch.zeros(b, steps, 1, dtype=torch.bool),
            },
        },
        [b, steps],
    )
    return torch.where(mask, td, torch.zeros_like(td)).set(keys.MASK, mask)  # padding is zero, as in the replay
