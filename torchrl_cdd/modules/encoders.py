"""One encoder per modality, plus the action encoder (paper Tables S2, S4, S5, S7; reference_code.rst §3.1).

Every encoder takes ``[*batch, *feature]`` (any number of batch dimensions, merged internally so that BatchNorm
sees one flat batch) and returns ``[*batch, out_features]``. Inputs are validated at the boundary: a wrong shape,
dtype, a NaN or an out-of-range token gives a one-line error naming the modality.

Default sizes are the reference's (reference_code.rst §3): vision 1024 → 128, touch 16 → 20, proprioception 4 → 4,
voices 3 tokens → 256, action 4 → 8. Dropout is 0.001 where the reference has it (as
:class:`~torchrl_cdd.modules._utils.SparseDropout`, the same distribution as ``nn.Dropout`` with far fewer random
draws).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from torchrl_cdd import keys
from torchrl_cdd.language import NUM_TOKENS, VOICE_LENGTH
from torchrl_cdd.modules._utils import (
    SparseDropout,
    check_features,
    check_finite,
    flatten_batch,
    run_gru,
    xavier_init_,
)
from torchrl_cdd.tensor_ops import can_read_values, value_checks_on

__all__ = [
    "VisionEncoder",
    "TouchEncoder",
    "ProprioceptionEncoder",
    "VectorEncoder",
    "VoiceEncoder",
    "ActionEncoder",
    "DROPOUT",
]

#: The reference's dropout probability (reference_code.rst §3, ``dropout``).
DROPOUT = 0.001


class VisionEncoder(nn.Module):
    """enc_v: scale the image to [−1, 1], flatten, Linear → PReLU → Dropout (Table S2; reference_code.rst §3.1).

    The reference's "CNN" stage is empty (quirk #13), so vision goes through one Linear layer on raw pixels.

    Args:
        image_shape: the channel-first image shape (C, H, W); RGB + depth, 16 × 16 by default.
        out_features: the embedding size e_v.
        dropout: dropout probability after the PReLU.
        name: the input's name in error messages.
    """

    def __init__(
        self,
        *,
        image_shape: Sequence[int] = (4, 16, 16),
        out_features: int = 128,
        dropout: float = DROPOUT,
        name: str = keys.VISION,
    ) -> None:
        super().__init__()
        self.image_shape = tuple(image_shape)
        self.out_features = out_features
        self.name = name
        in_features = 1
        for s in self.image_shape:
            in_features *= s
        self.net = nn.Sequential(nn.Linear(in_features, out_features), nn.PReLU(), SparseDropout(dropout))
        xavier_init_(self)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        check_features(self.name, image, self.image_shape, kind="float")
        check_finite(self.name, image)
        x, batch = flatten_batch(image, len(self.image_shape))
        x = x.flatten(1) * 2.0 - 1.0
        return self.net(x).reshape(*batch, self.out_features)


class VectorEncoder(nn.Module):
    """Linear → BatchNorm1d → PReLU on a flat vector (touch and proprioception, Tables S4/S5; any flat sense).

    Args:
        in_features: the sense's size.
        out_features: the embedding size e_m.
        name: the input's name in error messages.
    """

    def __init__(self, *, in_features: int, out_features: int, name: str) -> None:
        super().__init__()
        self.in_features = in_features
        self.out_features = out_features
        self.name = name
        self.net = nn.Sequential(nn.Linear(in_features, out_features), nn.BatchNorm1d(out_features), nn.PReLU())
        xavier_init_(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        check_features(self.name, x, (self.in_features,), kind="float")
        check_finite(self.name, x)
        flat, batch = flatten_batch(x, 1)
        return self.net(flat).reshape(*batch, self.out_features)


class TouchEncoder(VectorEncoder):
    """enc_ta: Linear 16 → 20, BatchNorm1d, PReLU (Table S4; reference_code.rst §3.1)."""

    def __init__(self, *, in_features: int = 16, out_features: int = 20, name: str = keys.TOUCH) -> None:
        super().__init__(in_features=in_features, out_features=out_features, name=name)


class ProprioceptionEncoder(VectorEncoder):
    """enc_p: Linear 4 → 4, BatchNorm1d, PReLU (Table S5; reference_code.rst §3.1)."""

    def __init__(self, *, in_features: int = 4, out_features: int = 4, name: str = keys.PROPRIOCEPTION) -> None:
        super().__init__(in_features=in_features, out_features=out_features, name=name)


class VoiceEncoder(nn.Module):
    """enc_cw / enc_fw: a small RNN over the voice's token ids (Table S7; reference_code.rst §3.1).

    Embedding(18, 8) → PReLU → Dropout → Linear 8 → 64 → PReLU → GRU(64) over the tokens (final state) → PReLU →
    Linear 64 → 256. The command and the feedback voice each get their own instance. The GRU is a
    :class:`~torch.nn.GRUCell` unrolled over the 3 tokens (same parameters as a one-layer ``nn.GRU``; it keeps
    ``torch.compile`` from breaking the graph on ``nn.GRU``).

    The reference takes one-hot rows and their argmax; here the env already gives int64 token ids ``[*, 3]``.

    Args:
        num_tokens: vocabulary size (18: silence + 6 verbs + 6 colours + 5 shapes, paper Table S8).
        sequence_length: tokens per utterance (3).
        embedding_dim: token embedding size (``char_encode_size`` 8).
        hidden_size: per-token Linear and GRU width (``hidden_size`` 64).
        out_features: the embedding size e_voice (256).
        dropout: dropout probability after the embedding's PReLU.
        name: the input's name in error messages.
    """

    def __init__(
        self,
        *,
        num_tokens: int = NUM_TOKENS,
        sequence_length: int = VOICE_LENGTH,
        embedding_dim: int = 8,
        hidden_size: int = 64,
        out_features: int = 256,
        dropout: float = DROPOUT,
        name: str = keys.COMMAND,
    ) -> None:
        super().__init__()
        self.num_tokens = num_tokens
        self.sequence_length = sequence_length
        self.out_features = out_features
        self.name = name
        self.embedding = nn.Embedding(num_tokens, embedding_dim)
        self.token_net = nn.Sequential(
            nn.PReLU(), SparseDropout(dropout), nn.Linear(embedding_dim, hidden_size), nn.PReLU()
        )
        self.gru = nn.GRUCell(hidden_size, hidden_size)
        self.head = nn.Sequential(nn.PReLU(), nn.Linear(hidden_size, out_features))
        xavier_init_(self)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        check_features(self.name, tokens, (self.sequence_length,), kind="int")
        if (
            value_checks_on()
            and can_read_values(tokens)
            and tokens.numel()
            and (bool((tokens < 0).any()) or bool((tokens >= self.num_tokens).any()))
        ):
            raise ValueError(
                f"{self.name}: token ids must lie in [0, {self.num_tokens - 1}], got min {int(tokens.min())} "
                f"and max {int(tokens.max())}"
            )
        flat, batch = flatten_batch(tokens, 1)
        x = self.token_net(self.embedding(flat))
        last = run_gru(self.gru, x)[:, -1]
        return self.head(last).reshape(*batch, self.out_features)


class ActionEncoder(nn.Module):
    """enc_a ("Wheels_Joints_IN"): Linear 4 → 8, PReLU (reference_code.rst §3.1).

    Args:
        in_features: action size (left wheel, right wheel, arm yaw speed, arm pitch speed).
        out_features: the embedding size.
        name: the input's name in error messages.
    """

    def __init__(self, *, in_features: int = 4, out_features: int = 8, name: str = keys.ACTION) -> None:
        super().__init__()
        self.in_features = in_features
        self.out_features = out_features
        self.name = name
        self.net = nn.Sequential(nn.Linear(in_features, out_features), nn.PReLU())
        xavier_init_(self)

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        check_features(self.name, action, (self.in_features,), kind="float")
        return self.net(action)
