"""Render the pictures of the arena page: ``docs/_static/arena.png`` and ``docs/_static/shapes.png``.

Run: ``python docs/render_arena.py`` (needs matplotlib). Everything is drawn by the arena's own tiny renderer.

* ``arena.png``: the truck crane between a magenta cone and a green pillar, seen over its right shoulder and from
  the side, next to what the robot senses: its 16×16 colour image and its depth channel (the paper's vision figure),
  in the ``reference`` arena of the paper's presets (white floor, the authors' robot and camera).
* ``shapes.png``: the five shapes in the paper's colours (paper Fig. 1B): red pillar, green pole, blue dumbbell,
  cyan cone, magenta hourglass.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from torchrl_cdd.envs.arena import Arena  # noqa: E402
from torchrl_cdd.language import COLOURS, SHAPES  # noqa: E402

OUT = Path(__file__).resolve().parent / "_static"
RED, GREEN, BLUE, CYAN, MAGENTA = range(5)
PILLAR, POLE, DUMBBELL, CONE, HOURGLASS = range(5)


def arena_figure(arena: Arena, path: Path) -> None:
    arena.reset([(MAGENTA, CONE), (GREEN, PILLAR)], [(6.5, 1.6), (7.5, -3.6)])
    arena.set_robot_pose(0.0, 0.0, 0.0, arm_yaw=0.15, arm_pitch=-0.35)
    shoulder = arena.render("shoulder", size=480)
    side = arena.render_from((3.0, -15.0, 6.5), (3.8, 0.0, 2.6), fov=40.0, size=480)
    vision = arena.vision()
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.4), gridspec_kw={"width_ratios": [1, 1, 1, 1]})
    panels = [
        (shoulder, "over the right shoulder", None),
        (side, "from the side", None),
        (vision[:3].transpose(1, 2, 0), "robot's vision: RGB (16×16)", None),
        (vision[3], "robot's vision: depth (per-image min-max)", "viridis"),
    ]
    for ax, (img, title, cmap) in zip(axes, panels, strict=True):
        ax.imshow(img, cmap=cmap, interpolation="nearest", vmin=0.0 if cmap else None, vmax=1.0 if cmap else None)
        ax.set_title(title, fontsize=12)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(
        "The arena: a truck-crane robot (2×2×2 body, two wheels, yaw + pitch arm with a paddle hand)", fontsize=13
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def shapes_figure(arena: Arena, path: Path) -> None:
    objects = [(RED, PILLAR), (GREEN, POLE), (BLUE, DUMBBELL), (CYAN, CONE), (MAGENTA, HOURGLASS)]
    xs = [-7.0, -3.5, 0.0, 3.5, 7.0]
    arena.reset(objects, [(x, 0.0) for x in xs])
    arena.set_robot_pose(0.0, -60.0, math.pi / 2)  # behind the camera, out of the picture
    img = arena.render_from((0.0, -21.0, 5.0), (0.0, 0.0, 2.2), fov=48.0, size=900)
    img = img[int(0.36 * img.shape[0]) : int(0.64 * img.shape[0])]
    fig, ax = plt.subplots(figsize=(9, 9 * img.shape[0] / img.shape[1] + 0.4))
    ax.imshow(img)
    ax.set_xticks([])
    ax.set_yticks([])
    labels = ", ".join(f"{COLOURS[c]} {SHAPES[s]}" for c, s in objects)
    ax.set_title(f"The five shapes (left to right): {labels}", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    arena = Arena()
    try:
        arena_figure(arena, OUT / "arena.png")
        shapes_figure(arena, OUT / "shapes.png")
    finally:
        arena.close()
    print(f"wrote {OUT / 'arena.png'} and {OUT / 'shapes.png'}")


if __name__ == "__main__":
    main()
