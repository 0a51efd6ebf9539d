"""One decoder per modality: the prediction of o_{t+1} from (h_t, enc(a_t)) (paper Tables S2-S7; reference_code.rst §3.3).

Every decoder takes ``[*batch, in_features]`` with ``in_features = hidden + action embedding`` (256 + 8 = 264) and
returns ``[*batch, *observation_shape]``:

* vision (4, 16, 16) in [0, 1]; touch (16,) and proprioception (4,) in [0, 1] (``(tanh(x) + 1) / 2``);
* each voice: logits (3, 18), one row per token position.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from torchrl_cdd.language import NUM_TOKENS, VOICE_LENGTH
from torchrl_cdd.modules._utils import SparseDropout, flatten_batch, run_gru, xavier_init_
from torchrl_cdd.modules.encoders import DROPOUT

__all__ = ["VisionDecoder", "TouchDecoder", "ProprioceptionDecoder", "VectorDecoder", "VoiceDecoder"]

_DECODER_INPUT = 256 + 8


def _unit_interval(x: torch.Tensor) -> torch.Tensor:
    """(tanh(x) + 1) / 2: the reference's squashing of vision, touch and proprioception predictions into [0, 1]."""
    return (torch.tanh(x) + 1.0) * 0.5


class VisionDecoder(nn.Module):
    """dec_v: Linear → (64, 8, 8) → BatchNorm2d → PReLU → Dropout → Conv 3×3 (reflect) → PixelShuffle(2) → [0, 1].

    Paper Table S2, reference_code.rst §3.3. With the defaults the conv maps 64 → 16 channels on the 8 × 8 grid and the
    pixel shuffle rearranges them into the (4, 16, 16) RGB-D image.

    The Linear's outputs are read as an (8, 8, 64) grid, channels last, and viewed as (64, 8, 8) without a copy: the
    BatchNorm and the convolution then run on channels-last memory, which is faster on CPU. This only relabels the
    Linear's output units (same function class, same i.i.d. initialisation) relative to a (64, 8, 8) reshape.

    Args:
        in_features: decoder input size (h_t + enc(a_t)).
        image_shape: the predicted image (C, H, W).
        channels: feature channels on the coarse grid.
        upscale: the pixel-shuffle factor; the coarse grid is (H / upscale, W / upscale).
        kernel_size: the conv kernel (odd; "same" reflect padding).
        dropout: dropout probability after the PReLU.
    """

    def __init__(
        self,
        *,
        in_features: int = _DECODER_INPUT,
        image_shape: Sequence[int] = (4, 16, 16),
        channels: int = 64,
        upscale: int = 2,
        kernel_size: int = 3,
        dropout: float = DROPOUT,
    ) -> None:
        super().__init__()
        c, h, w = image_shape
        if h % upscale or w % upscale:
            raise ValueError(f"image size {(h, w)} is not divisible by the pixel-shuffle factor {upscale}")
        self.image_shape = (c, h, w)
        self.grid = (channels, h // upscale, w // upscale)
        self.linear = nn.Linear(in_features, channels * self.grid[1] * self.grid[2])
        self.features = nn.Sequential(nn.BatchNorm2d(channels), nn.PReLU(), SparseDropout(dropout))
        self.conv = nn.Conv2d(
            channels, c * upscale * upscale, kernel_size, padding=kernel_size // 2, padding_mode="reflect"
        )
        self.shuffle = nn.PixelShuffle(upscale)
        xavier_init_(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        flat, batch = flatten_batch(x, 1)
        c, h, w = self.grid
        grid = self.features(self.linear(flat).view(-1, h, w, c).permute(0, 3, 1, 2))
        image = self.shuffle(self.conv(grid))
        return _unit_interval(image).reshape(*batch, *self.image_shape)


class VectorDecoder(nn.Module):
    """Linear → (tanh + 1) / 2 (touch and proprioception, Tables S4/S5; reference_code.rst §3.3; any flat sense).

    Args:
        in_features: decoder input size (h_t + enc(a_t)).
        out_features: the sense's size.
    """

    def __init__(self, *, in_features: int, out_features: int) -> None:
        super().__init__()
        self.linear = nn.Linear(in_features, out_features)
        xavier_init_(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _unit_interval(self.linear(x))


class TouchDecoder(VectorDecoder):
    """dec_ta: Linear 264 → 16, (tanh + 1) / 2 (Table S4; reference_code.rst §3.3)."""

    def __init__(self, *, in_features: int = _DECODER_INPUT, out_features: int = 16) -> None:
        super().__init__(in_features=in_features, out_features=out_features)


class ProprioceptionDecoder(VectorDecoder):
    """dec_p: Linear 264 → 4, (tanh + 1) / 2 (Table S5; reference_code.rst §3.3)."""

    def __init__(self, *, in_features: int = _DECODER_INPUT, out_features: int = 4) -> None:
        super().__init__(in_features=in_features, out_features=out_features)


class VoiceDecoder(nn.Module):
    """dec_cw / dec_fw: Linear → BatchNorm1d → PReLU → Dropout → (3, 64) → GRU(64) → Linear 18 logits per token.

    Paper Table S7, reference_code.rst §3.3 (the reference's unused softmax "std" head is left out). The GRU starts from a
    zero state and is a :class:`~torch.nn.GRUCell` unrolled over the tokens (same parameters as ``nn.GRU``).

    Args:
        in_features: decoder input size (h_t + enc(a_t)).
        sequence_length: tokens per utterance (3).
        hidden_size: GRU width per token (64).
        num_tokens: logits per token (18).
        dropout: dropout probability after the PReLU.
    """

    def __init__(
        self,
        *,
        in_features: int = _DECODER_INPUT,
        sequence_length: int = VOICE_LENGTH,
        hidden_size: int = 64,
        num_tokens: int = NUM_TOKENS,
        dropout: float = DROPOUT,
    ) -> None:
        super().__init__()
        self.sequence_length = sequence_length
        self.hidden_size = hidden_size
        self.num_tokens = num_tokens
        width = sequence_length * hidden_size
        self.linear = nn.Sequential(
            nn.Linear(in_features, width), nn.BatchNorm1d(width), nn.PReLU(), SparseDropout(dropout)
        )
        self.gru = nn.GRUCell(hidden_size, hidden_size)
        self.logits = nn.Linear(hidden_size, num_tokens)
        xavier_init_(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        flat, batch = flatten_batch(x, 1)
        seq = self.linear(flat).view(-1, self.sequence_length, self.hidden_size)
        out = run_gru(self.gru, seq)
        return self.logits(out).reshape(*batch, self.sequence_length, self.num_tokens)
