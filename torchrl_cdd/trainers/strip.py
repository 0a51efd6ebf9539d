"""A behaviour image strip of one episode: the agent's own view and the over-the-shoulder view per step, with the
command and the feedback voice written on each frame (for TensorBoard's image tab and for figures)."""

from __future__ import annotations

import numpy as np
import torch
from PIL import Image, ImageDraw
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from torchrl_cdd import keys
from torchrl_cdd.language import Goal, tokens_to_text

__all__ = ["behaviour_strip"]


def _frame(agent_view: np.ndarray, shoulder: np.ndarray, lines: list[str], size: int) -> np.ndarray:
    tile = Image.new("RGB", (size, 2 * size + 36), (255, 255, 255))
    tile.paste(Image.fromarray(agent_view).resize((size, size), Image.NEAREST), (0, 0))
    tile.paste(Image.fromarray(shoulder).resize((size, size), Image.BILINEAR), (0, size))
    draw = ImageDraw.Draw(tile)
    for i, line in enumerate(lines):
        draw.text((2, 2 * size + 2 + 11 * i), line, fill=(0, 0, 0))
    return np.asarray(tile)


@torch.no_grad()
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
    """Run one episode and return an ``(H, W, 3)`` uint8 grid of frames, ``per_row`` steps per row.

    ``env`` is a :class:`~torchrl.envs.TransformedEnv` over a :class:`~torchrl_cdd.envs.CDDEnv` that carries the
    policy's primers. Each frame shows the agent's camera (top), the shoulder view (bottom), the step, the command and
    the feedback heard at that step.
    """
    base = env.base_env if hasattr(env, "base_env") else env
    td = env.reset() if goal is None else env.reset(goal=goal)
    command = tokens_to_text(td.get(keys.COMMAND).tolist())
    frames = []
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(mode):
        for t in range(max_steps + 1):
            feedback = tokens_to_text(td.get(keys.FEEDBACK).tolist())
            frames.append(
                _frame(
                    base.render("agent", size),
                    base.render("shoulder", size),
                    [f"t={t} {command}", f"heard: {feedback}"],
                    size,
                )
            )
            if t == max_steps or bool(td.get(keys.DONE, torch.zeros(1, dtype=torch.bool)).any()):
                break
            td = policy(td)
            td = step_mdp(env.step(td), keep_other=True)
    rows = []
    blank = np.full_like(frames[0], 255)
    for i in range(0, len(frames), per_row):
        row = frames[i : i + per_row]
        row += [blank] * (per_row - len(row)) if len(frames) > per_row else []
        rows.append(np.concatenate(row, axis=1))
    return np.concatenate(rows, axis=0)
