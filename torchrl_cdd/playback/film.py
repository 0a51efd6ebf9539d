"""Film one episode: per step, the over-the-shoulder view, what the agent sees, optionally what its world model
predicted it would see, and a caption with the step, the command, the feedback heard and a success mark.

:func:`film_episode` plays the episode (with :func:`~torchrl_cdd.playback.episode.run_episode`, so it is the
same episode an evaluation plays) and renders each frame as it goes; :class:`EpisodeFilm` holds the frames as an
``(F, H, W, 3)`` uint8 array, ready for :func:`~torchrl_cdd.playback.video_file.write_video`, TensorBoard's
``log_video`` or a strip (:func:`film_strip`; :func:`behaviour_strip` plays and lays out one episode, for
TensorBoard's image tab where it cannot show videos, and for figures).

Frame ``t`` shows the world after ``t`` steps (frame 0 is the reset). The agent's view is the vision observation
itself (16 × 16 RGB, its depth channel left out), upscaled without smoothing; the prediction panel at frame
``t + 1`` is the world model's vision prediction from (h_t, a_t) (``("prediction", "vision")``, docs/keys.rst),
made by one pass of the world model over the finished episode. From the step a success is scored on, the frame gets
a green border and the caption says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
from PIL import Image, ImageDraw, ImageFont
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from torchrl_cdd import keys
from torchrl_cdd.language import Goal, tokens_to_text
from torchrl_cdd.playback.episode import run_episode

__all__ = ["EpisodeFilm", "film_episode", "film_strip", "behaviour_strip", "FONT_SIZE", "PANEL_GAP"]

#: caption font size in pixels: legible at TensorBoard's default image size
FONT_SIZE = 14
_SUCCESS_GREEN = (20, 150, 40)
_BORDER = 4
#: white pixels between two panels, so that the shoulder view, the agent's view and the prediction read apart
PANEL_GAP = 8


@lru_cache(maxsize=4)
def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1 with FreeType: a scalable font
    except (TypeError, OSError):  # older Pillow or no FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _wrap(draw: ImageDraw.ImageDraw, text: str, font: ImageFont.ImageFont, width: int) -> list[str]:
    """``text`` broken at spaces into lines no wider than ``width`` pixels (a single long word stays whole)."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and draw.textlength(f"{lines[-1]} {word}", font=font) <= width:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines or [""]


def _vision_rgb(vision: torch.Tensor) -> np.ndarray:
    """A (4, H, W) vision tensor in [0, 1] as an (H, W, 3) uint8 picture of its colour channels."""
    rgb = vision[:3].detach().float().clamp(0, 1).permute(1, 2, 0).cpu().numpy()
    return (rgb * 255 + 0.5).astype(np.uint8)


def _compose(
    panels: list[tuple[str, np.ndarray | None]], caption: list[str], *, size: int, success: bool
) -> np.ndarray:
    """Panels side by side, :data:`PANEL_GAP` pixels apart, each titled above, the caption below; a green border
    when ``success``."""
    font = _font(FONT_SIZE)
    line = FONT_SIZE + 4
    width = size * len(panels) + PANEL_GAP * (len(panels) - 1)
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    lines = [wrapped for text in caption for wrapped in _wrap(probe, text, font, width - 2 * _BORDER - 4)]
    height = line + size + len(lines) * line + 2 * _BORDER
    frame = Image.new("RGB", (width + 2 * _BORDER, height), (255, 255, 255))
    draw = ImageDraw.Draw(frame)
    if success:
        draw.rectangle([0, 0, frame.width - 1, frame.height - 1], outline=_SUCCESS_GREEN, width=_BORDER)
    for i, (title, picture) in enumerate(panels):
        x = _BORDER + i * (size + PANEL_GAP)
        draw.text((x + 2, _BORDER), title, fill=(60, 60, 60), font=font)
        if picture is None:
            draw.rectangle([x + 1, _BORDER + line, x + size - 2, _BORDER + line + size - 1], fill=(225, 225, 225))
        else:
            resample = Image.NEAREST if picture.shape[0] < size else Image.BILINEAR
            frame.paste(Image.fromarray(picture).resize((size, size), resample), (x, _BORDER + line))
    y = _BORDER + line + size
    for i, text in enumerate(lines):
        colour = _SUCCESS_GREEN if success and text.startswith("SUCCESS") else (0, 0, 0)
        draw.text((_BORDER + 2, y + 2 + i * line), text, fill=colour, font=font)
    return np.asarray(frame)


@dataclass(frozen=True)
class EpisodeFilm:
    """One filmed episode.

    Attributes:
        goal: the commanded goal.
        frames: ``(steps + 1, H, W, 3)`` uint8, frame ``t`` after ``t`` steps.
        heard: the feedback voice of each frame, as text ("" for silence).
        success: whether the episode scored a success; ``success_step`` is the first step that did (frame index).
        steps: the episode's length.
        rollout: the episode's ``[steps]`` tensordict (as :func:`~torchrl.envs.EnvBase.rollout` returns it).
    """

    goal: Goal
    frames: np.ndarray
    heard: tuple[str, ...]
    success: bool
    success_step: int | None
    steps: int
    rollout: TensorDictBase

    @property
    def video(self) -> torch.Tensor:
        """The frames as a ``(1, F, 3, H, W)`` uint8 tensor, the layout of TorchRL's ``Logger.log_video``."""
        return torch.from_numpy(np.ascontiguousarray(self.frames)).permute(0, 3, 1, 2).unsqueeze(0)


def _predicted_vision(world_model: TensorDictModuleBase, rollout: TensorDictBase) -> torch.Tensor:
    """The world model's vision prediction of each next frame, ``[steps, 4, 16, 16]``, from one pass over the
    episode (its ``[1, steps]`` batch). The world model draws its latents from a fork of the global torch
    generator, so filming an episode leaves the stream the next episode's actions draw from as playing it would."""
    batch = rollout.unsqueeze(0).clone()
    batch.set(keys.MASK, torch.ones(batch.batch_size, dtype=torch.bool, device=batch.device))
    devices = [batch.device] if batch.device is not None and batch.device.type == "cuda" else []
    with torch.no_grad(), torch.random.fork_rng(devices=devices):
        return world_model(batch).get(keys.prediction(keys.VISION))[0]


@torch.no_grad()
def film_episode(
    env: EnvBase,
    policy: TensorDictModuleBase,
    *,
    goal: Goal | None = None,
    deterministic: bool = False,
    max_steps: int = 30,
    world_model: TensorDictModuleBase | None = None,
    size: int = 160,
) -> EpisodeFilm:
    """Play one episode of ``policy`` on ``goal`` (sampled when ``None``) and film it.

    ``env`` is a :class:`~torchrl.envs.TransformedEnv` over a :class:`~torchrl_cdd.envs.CDDEnv` that carries the
    policy's primers (as :class:`~torchrl_cdd.trainers.Evaluator` builds them). With ``world_model`` (the agent's
    :class:`~torchrl_cdd.modules.CDDWorldModel`), a third panel shows its one-step vision prediction. ``size`` is
    each panel's side in pixels.
    """
    if size < 32:
        raise ValueError(f"size must be at least 32 pixels, got {size}")
    base = env.base_env if hasattr(env, "base_env") else env
    shoulder: list[np.ndarray] = []

    def grab(*_: object) -> None:  # after the reset, then after every step (EnvBase.rollout's callback)
        shoulder.append(base.render("shoulder", size))

    outcome = run_episode(env, policy, goal=goal, deterministic=deterministic, max_steps=max_steps, callback=grab)
    rollout = outcome.rollout
    vision = torch.cat([rollout.get(keys.VISION)[:1], rollout.get(("next", keys.VISION))])
    feedback = torch.cat([rollout.get(keys.FEEDBACK)[:1], rollout.get(("next", keys.FEEDBACK))])
    scored = rollout.get(("next", keys.SUCCESS)).reshape(-1).nonzero()
    success_step = int(scored[0]) + 1 if len(scored) else None
    predicted = None if world_model is None else _predicted_vision(world_model, rollout)
    command = outcome.goal.text
    heard, frames = [], []
    for t in range(outcome.steps + 1):
        heard.append(tokens_to_text(feedback[t].tolist()))
        panels: list[tuple[str, np.ndarray | None]] = [
            ("shoulder view", shoulder[t]),
            ("agent's view", _vision_rgb(vision[t])),
        ]
        if predicted is not None:
            panels.append(("predicted", None if t == 0 else _vision_rgb(predicted[t - 1])))
        done = success_step is not None and t >= success_step
        caption = [f"step {t}/{max_steps}: {command}", f"heard: {heard[-1] or '(silence)'}"]
        if done:
            caption.append(f"SUCCESS at step {success_step}")
        frames.append(_compose(panels, caption, size=size, success=done))
    # the caption can wrap to a different number of lines from frame to frame: pad every frame to the tallest
    height = max(f.shape[0] for f in frames)
    frames = [np.pad(f, ((0, height - f.shape[0]), (0, 0), (0, 0)), constant_values=255) for f in frames]
    return EpisodeFilm(
        goal=outcome.goal,
        frames=np.stack(frames),
        heard=tuple(heard),
        success=outcome.success,
        success_step=success_step,
        steps=outcome.steps,
        rollout=rollout,
    )


def film_strip(film: EpisodeFilm, *, per_row: int = 10) -> np.ndarray:
    """The film's frames as one ``(H, W, 3)`` uint8 grid, ``per_row`` frames per row (white padding)."""
    if per_row < 1:
        raise ValueError(f"per_row must be positive, got {per_row}")
    frames = list(film.frames)
    blank = np.full_like(frames[0], 255)
    rows = []
    for i in range(0, len(frames), per_row):
        row = frames[i : i + per_row]
        row += [blank] * (per_row - len(row)) if len(frames) > per_row else []
        rows.append(np.concatenate(row, axis=1))
    return np.concatenate(rows, axis=0)


def behaviour_strip(
    env: EnvBase,
    policy: TensorDictModuleBase,
    *,
    goal: Goal | None = None,
    max_steps: int = 30,
    size: int = 128,
    per_row: int = 10,
    deterministic: bool = False,
) -> np.ndarray:
    """Play one episode and return an ``(H, W, 3)`` uint8 grid of its frames (:func:`film_episode`, then
    :func:`film_strip`), ``per_row`` steps per row."""
    film = film_episode(env, policy, goal=goal, max_steps=max_steps, size=size, deterministic=deterministic)
    return film_strip(film, per_row=per_row)
