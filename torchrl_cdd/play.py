"""Watch a trained robot carry out a typed command: ``python -m torchrl_cdd.play``.

::

    python -m torchrl_cdd.play --pretrained --command "push left red cone"
    python -m torchrl_cdd.play --pretrained --split test --deterministic
    python -m torchrl_cdd.play --checkpoint outputs/smoke/seed0 --command "push left red cone"

``--pretrained`` plays the robot shipped in the package (:mod:`torchrl_cdd.pretrained`: a measured development
run's final weights), with no training; ``--checkpoint`` takes a checkpoint or weights file, or a run folder (its
``checkpoints/last.pt``, else its ``weights.pt``).

With ``--command``, one episode of the commanded goal is played and filmed (shoulder view, the agent's 16 × 16
view and its world model's one-step prediction side by side; :func:`~torchrl_cdd.playback.film.film_episode`),
written to ``--out`` (MP4 or GIF; default ``<run>/videos/play_<verb>_<colour>_<shape>.mp4`` beside the run it came
from, and ``play_<verb>_<colour>_<shape>.mp4`` in the current folder for ``--pretrained``), and the command prints
whether it succeeded, in how many steps, and what the robot heard.

With ``--split train|test|all``, every goal of that split of the checkpoint's vocabulary is played once and a
success table is printed. The episodes are the run's own full sweep at the checkpoint's epoch
(:func:`replay_split`: the evaluation's arenas and seeds, :meth:`~torchrl_cdd.trainers.evaluation.Evaluator.seed_sweep`,
and the sweep's order, the episodes before the asked ones played unreported), so where the run swept every goal at
that epoch (``eval.sweep_every``; 5,000 and 10,000 in the development runs), the table is the one its
``episodes.csv`` recorded, episode for episode, on the machine that trained it (another CPU model rounds the last
bits otherwise, and a few episodes may end otherwise). ``--video-dir`` also films each episode (filming changes
no outcome).

Errors (an unknown word, a command outside the checkpoint's vocabulary, a missing or foreign checkpoint, an output
that cannot be written) print one line naming the problem and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import torch
from torchrl.envs import TransformedEnv
from torchrl.modules.utils import get_env_transforms_from_module

from torchrl_cdd.arguments import seed_int
from torchrl_cdd.devices import device_argument
from torchrl_cdd.language import Goal, LanguageError, Split
from torchrl_cdd.playback.episode import run_episode
from torchrl_cdd.playback.film import EpisodeFilm, film_episode
from torchrl_cdd.playback.video_file import VideoError, check_video_path, write_video
from torchrl_cdd.pretrained import robot_weights
from torchrl_cdd.trainers.checkpoint import CheckpointError
from torchrl_cdd.trainers.trained_agent import LoadedAgent, load_agent

__all__ = ["main", "play_goal", "heard_words", "replay_split", "split_table"]


def heard_words(film: EpisodeFilm) -> list[str]:
    """The feedback voices heard during the episode, in order, silences left out and a voice repeated (with or
    without silence between) named once (frame 0, the reset, hears nothing the robot did)."""
    out: list[str] = []
    for text in film.heard[1:]:
        if text != "<silence>" and (not out or out[-1] != text):
            out.append(text)
    return out


def _goal_in_vocabulary(loaded: LoadedAgent, text: str) -> tuple[Goal, str]:
    goal = Goal.parse(text)  # LanguageError for an unknown word or a bad order
    try:
        split = loaded.vocabulary.split_of(goal)
    except LanguageError as err:
        words = loaded.vocabulary
        raise LanguageError(
            f"{goal.text!r} is outside the checkpoint's vocabulary {words.name!r} (its goals: "
            f"{len(words.goals('all'))}; `--split all` plays them all)"
        ) from err
    return goal, split


def play_goal(
    loaded: LoadedAgent,
    env: TransformedEnv,
    goal: Goal,
    *,
    deterministic: bool = False,
    size: int = 160,
    prediction: bool = True,
) -> EpisodeFilm:
    """Play and film one episode of ``goal`` in ``env`` (made by :func:`make_play_env`)."""
    film = film_episode(
        env,
        loaded.policy,
        goal=goal,
        deterministic=deterministic,
        max_steps=loaded.max_steps,
        world_model=loaded.world_model if prediction else None,
        size=size,
    )
    return film


def make_play_env(loaded: LoadedAgent, *, seed: int) -> TransformedEnv:
    """The checkpoint's task (every goal of its vocabulary) with the policy's primers."""
    return TransformedEnv(loaded.make_env(split="all", seed=seed), get_env_transforms_from_module(loaded.policy))


def _default_out(goal: Goal) -> Path:
    return Path("play_" + goal.text.replace(" ", "_") + ".mp4")


def run_folder_of(checkpoint: str | Path) -> Path:
    """The run folder a ``--checkpoint`` argument belongs to: the folder itself, or the folder that holds the
    checkpoint's ``checkpoints/`` (another file: its own folder)."""
    path = Path(checkpoint)
    if path.is_dir():
        return path
    return path.parent.parent if path.parent.name == "checkpoints" else path.parent


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m torchrl_cdd.play",
        description="Watch a trained robot carry out a typed command (or every goal of a split).",
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--checkpoint", help="a checkpoint or weights file, or a run folder (checkpoints/last.pt or weights.pt)"
    )
    source.add_argument(
        "--pretrained", action="store_true", help="the robot shipped in the package (torchrl_cdd.pretrained)"
    )
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--command", help='a three-word command, e.g. "push left red cone"')
    what.add_argument("--split", choices=("train", "test", "all"), help="play every goal of this split once")
    parser.add_argument(
        "--out", type=Path, help="the video file (.mp4 or .gif) of --command (default: <run>/videos/play_<goal>.mp4)"
    )
    parser.add_argument("--video-dir", type=Path, help="with --split: film every episode into this folder")
    parser.add_argument("--deterministic", action="store_true", help="tanh of the actor's mean instead of a sample")
    parser.add_argument(
        "--seed",
        type=seed_int,
        help="--command: the arena's and the policy's random seed (default 0); --split: the run seed whose sweep "
        "is replayed (default the checkpoint's run's)",
    )
    parser.add_argument("--size", type=int, default=160, help="each panel's side in pixels")
    parser.add_argument("--fps", type=float, default=5.0, help="video frames per second")
    parser.add_argument("--no-prediction", action="store_true", help="leave the world model's prediction out")
    parser.add_argument("--device", type=device_argument, default="cpu", help="'cpu', 'cuda' or 'cuda:N'")
    return parser


def _play_command(args: argparse.Namespace, loaded: LoadedAgent) -> int:
    goal, split = _goal_in_vocabulary(loaded, args.command)
    if args.out is None and args.pretrained:
        out = check_video_path(_default_out(goal))  # the shipped robot has no run folder: the current one
    elif args.out is None:
        videos = run_folder_of(args.checkpoint) / "videos"
        try:
            videos.mkdir(exist_ok=True)
        except OSError as err:
            raise VideoError(f"cannot create {str(videos)!r} for the video ({err.strerror}); give --out") from None
        out = check_video_path(videos / _default_out(goal))
    else:
        out = check_video_path(args.out)
    env = make_play_env(loaded, seed=0 if args.seed is None else args.seed)
    try:
        result = play_goal(
            loaded, env, goal, deterministic=args.deterministic, size=args.size, prediction=not args.no_prediction
        )
    finally:
        env.close()
    write_video(result.frames, out, fps=args.fps)
    outcome = f"success at step {result.success_step}" if result.success else "no success"
    print(f"{goal.text} ({split} goal): {outcome}, {result.steps} steps")
    print("heard: " + ("; ".join(heard_words(result)) or "nothing"))
    print(f"video: {out}")
    return 0


def replay_split(
    loaded: LoadedAgent,
    split: Split,
    *,
    deterministic: bool = False,
    seed: int | None = None,
    video_dir: Path | None = None,
    size: int = 160,
    prediction: bool = True,
    fps: float = 5.0,
) -> list[tuple[str, EpisodeFilm]]:
    """Every goal of ``split`` (``"all"``: the learned, then the unlearned) played once, as the run's full sweep at
    the checkpoint's epoch plays them (module docstring), each with its split; with ``video_dir``, each episode is
    also filmed there (with the world model's prediction unless ``prediction`` is false).

    The full sweep plays every learned goal, then every unlearned one, deterministically, then both again
    stochastically, each split's arena and the actions' noise drawn on from one seeding
    (:meth:`~torchrl_cdd.trainers.evaluation.Evaluator.seed_sweep`). The episodes before the asked ones are
    played too, unfilmed and unreported, so that the asked ones are the sweep's own."""
    asked = [(deterministic, name) for name in (("train", "test") if split == "all" else (split,))]
    order = [(mode, name) for mode in (True, False) for name in ("train", "test")]
    evaluator = loaded.evaluator(seed=seed)
    rows: list[tuple[str, EpisodeFilm]] = []
    try:
        evaluator.seed_sweep(loaded.epoch)
        for mode, name in order[: max(order.index(part) for part in asked) + 1]:
            for goal in loaded.vocabulary.goals(name):
                env = evaluator.envs[name]
                if (mode, name) not in asked:  # an earlier part of the sweep: played, not kept
                    run_episode(env, loaded.policy, goal=goal, deterministic=mode, max_steps=loaded.max_steps)
                    continue
                film = play_goal(
                    loaded, env, goal, deterministic=mode, size=size, prediction=video_dir is not None and prediction
                )
                rows.append((name, film))
                if video_dir is not None:
                    write_video(film.frames, video_dir / _default_out(goal).name, fps=fps)
    finally:
        evaluator.close()
    return rows


def _play_split(args: argparse.Namespace, loaded: LoadedAgent) -> int:
    if args.out is not None:
        raise VideoError("--out names the video of --command; with --split, use --video-dir")
    if args.video_dir is not None and not args.video_dir.is_dir():
        raise VideoError(f"--video-dir {str(args.video_dir)!r} is not an existing folder")
    rows = replay_split(
        loaded,
        args.split,
        deterministic=args.deterministic,
        seed=args.seed,
        video_dir=args.video_dir,
        size=args.size,
        prediction=not args.no_prediction,
        fps=args.fps,
    )
    seed = loaded.seed if args.seed is None else args.seed
    print(split_table(rows, seed=seed, epoch=loaded.epoch, deterministic=args.deterministic))
    return 0


def split_table(rows: Sequence[tuple[str, EpisodeFilm]], *, seed: int, epoch: int, deterministic: bool) -> str:
    """The success table of a played split: one line per goal, then each split's rate."""
    width = max(len(r.goal.text) for _, r in rows)
    mode = "deterministic" if deterministic else "stochastic"
    lines = [f"the {mode} sweep of run seed {seed} at epoch {epoch:,}", f"{'goal':<{width}}  split  success  steps"]
    lines += [f"{r.goal.text:<{width}}  {s:<5}  {'yes' if r.success else 'no':<7}  {r.steps:>5}" for s, r in rows]
    for split in ("train", "test"):
        part = [r for s, r in rows if s == split]
        if part:
            wins = sum(r.success for r in part)
            lines.append(f"{split}: {wins}/{len(part)} goals succeeded ({wins / len(part):.1%})")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.size < 32:
        print(f"error: --size must be at least 32, got {args.size}", file=sys.stderr)
        return 2
    if not args.fps > 0:
        print(f"error: --fps must be positive, got {args.fps}", file=sys.stderr)
        return 2
    if args.video_dir is not None and args.command is not None:
        print("error: --video-dir goes with --split; --command writes --out", file=sys.stderr)
        return 2
    try:
        torch.manual_seed(0 if args.seed is None else args.seed)
        path = robot_weights() if args.pretrained else args.checkpoint
        loaded = load_agent(path, device=args.device)
        return _play_command(args, loaded) if args.command is not None else _play_split(args, loaded)
    except (CheckpointError, LanguageError, VideoError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
