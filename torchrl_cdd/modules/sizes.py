"""The world model's sizes, in one place (paper Tables S2-S7; reference_code.rst §3.1-§3.3).

:class:`WorldModelSizes` is shared by :class:`~torchrl_cdd.modules.CDDWorldModel` (all of it),
:class:`~torchrl_cdd.modules.vrnn.VRNN` (the embeddings, latents, hidden and action sizes) and the SAC-GRU
baseline's recurrent encoders (the senses and their encoders; its own hidden size). The modality table
(:mod:`~torchrl_cdd.modules.modalities`) says which field is whose::

    >>> from torchrl_cdd.modules.modalities import PAPER_MODALITIES
    >>> sizes = WorldModelSizes(hidden_size=128)
    >>> [m.latent_size(sizes) for m in PAPER_MODALITIES]
    [128, 20, 4, 16, 256]
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["WorldModelSizes"]


@dataclass(frozen=True)
class WorldModelSizes:
    """Every size of the paper's world model; the defaults are the paper's (and the reference's).

    Attributes:
        vision_shape: the image (C, H, W): RGB-D 16 × 16.
        touch_size, proprioception_size, action_size: the touch sensors (16), the arm's joint angles and speeds
            (4) and the action (4).
        vision_embedding, touch_embedding, proprioception_embedding, voice_embedding, action_embedding: encoder
            output sizes e_m (128, 20, 4, 256, 8).
        vision_latent, touch_latent, proprioception_latent, feedback_latent, command_latent: latent sizes d_m
            (128, 20, 4, 256, 16).
        hidden_size: the GRU core's width h (256).
        voice_hidden: the voice encoders' and decoders' GRU width (64).
        token_embedding: the voice encoders' token embedding (8).
        vision_decoder_channels: channels of the vision decoder's 8 × 8 grid (64).
    """

    vision_shape: tuple[int, int, int] = (4, 16, 16)
    touch_size: int = 16
    proprioception_size: int = 4
    action_size: int = 4
    vision_embedding: int = 128
    touch_embedding: int = 20
    proprioception_embedding: int = 4
    voice_embedding: int = 256
    action_embedding: int = 8
    vision_latent: int = 128
    touch_latent: int = 20
    proprioception_latent: int = 4
    feedback_latent: int = 256
    command_latent: int = 16
    hidden_size: int = 256
    voice_hidden: int = 64
    token_embedding: int = 8
    vision_decoder_channels: int = 64

    def __post_init__(self) -> None:
        object.__setattr__(self, "vision_shape", tuple(self.vision_shape))
        if len(self.vision_shape) != 3:
            raise ValueError(f"WorldModelSizes: vision_shape must be (C, H, W), got {self.vision_shape!r}")
        for name, value in dataclasses.asdict(self).items():
            for v in value if name == "vision_shape" else (value,):
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ValueError(f"WorldModelSizes: {name} must be a positive int, got {value!r}")

    def replace(self, **sizes: int) -> WorldModelSizes:
        """A copy with some sizes changed (``sizes.replace(hidden_size=384)``)."""
        return dataclasses.replace(self, **sizes)
