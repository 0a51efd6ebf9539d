"""Watching the robot: filmed episodes, video files, ``python -m torchrl_cdd.play`` and the dashboard's video."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from torchrl.modules.utils import get_env_transforms_from_module

from torchrl_cdd import keys
from torchrl_cdd.envs.scripted import OracleController
from torchrl_cdd.language import Goal
from torchrl_cdd.play import heard_words, main
from torchrl_cdd.playback.film import PANEL_GAP, film_episode, film_strip
from torchrl_cdd.playback.video_file import VideoError, check_video_path, write_video
from torchrl_cdd.trainers import CDDTrainingRun, make_agent, make_env

GREEN = np.array([20, 150, 40])


class OraclePolicy:
    """The scripted oracle as a policy (it reads the arena's privileged state), so that episodes succeed."""

    def __init__(self, env) -> None:
        self.oracle = OracleController(env.base_env)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        return td.set(keys.ACTION, torch.as_tensor(self.oracle.act(), dtype=torch.float32))


@pytest.fixture(scope="module")
def agent():
    torch.manual_seed(0)
    return make_agent(hidden_size=32)


@pytest.fixture()
def env(agent):
    e = TransformedEnv(make_env(vocabulary=1, seed=0), get_env_transforms_from_module(agent.policy))
    yield e
    e.close()


def _is_green(pixel: np.ndarray) -> bool:
    return bool(np.abs(pixel.astype(int) - GREEN).max() < 10)


# ------------------------------------------------------------------------------------------------ the film
def test_a_successful_episode_is_filmed_with_its_success_marked(env) -> None:
    goal = Goal.parse("watch red pole")
    film = film_episode(env, OraclePolicy(env), goal=goal, size=64)
    assert film.success and film.goal == goal
    assert film.frames.dtype == np.uint8 and film.frames.ndim == 4
    assert len(film.frames) == film.steps + 1 == len(film.heard)
    assert film.success_step == film.steps  # a win ends the episode on the step that scores it
    assert not _is_green(film.frames[film.success_step - 1, 0, 0])
    assert _is_green(film.frames[film.success_step, 0, 0])  # the green border from the scoring step on
    assert film.video.shape == (1, film.steps + 1, 3, *film.frames.shape[1:3])
    assert film.rollout.batch_size[-1] == film.steps
    # the oracle is near the goal object at the end: the feedback voice names what it did
    assert "watch red pole" in heard_words(film)


def test_the_prediction_panel_is_the_world_models_prediction(env, agent) -> None:
    plain = film_episode(env, agent.policy, size=48, max_steps=3)
    with_prediction = film_episode(env, agent.policy, size=48, max_steps=3, world_model=agent.world_model.eval())
    # one more 48-pixel panel to the right, PANEL_GAP white pixels after the one before it
    assert with_prediction.frames.shape[2] == plain.frames.shape[2] + PANEL_GAP + 48
    gap = with_prediction.frames[:, 30:60, -52 - PANEL_GAP : -52]
    assert (gap == 255).all()  # the panels do not touch
    panel = with_prediction.frames[:, :, -52:-4]
    # frame 0 has no prediction yet (a grey box), the later frames have one that differs from frame to frame
    assert not np.array_equal(panel[1], panel[0])
    assert not np.array_equal(panel[1], panel[2])


def test_film_strip_lays_frames_out_in_rows(env) -> None:
    film = film_episode(env, OraclePolicy(env), goal=Goal.parse("watch red pole"), size=40)
    strip = film_strip(film, per_row=4)
    h, w = film.frames.shape[1:3]
    assert strip.shape == (h * -(-len(film.frames) // 4), 4 * w, 3)
    assert np.array_equal(strip[:h, :w], film.frames[0])
    with pytest.raises(ValueError, match="per_row"):
        film_strip(film, per_row=0)
    with pytest.raises(ValueError, match="size"):
        film_episode(env, OraclePolicy(env), size=8)


# ------------------------------------------------------------------------------------------------ video files
def _frames(n: int = 5) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.integers(0, 255, (n, 33, 47, 3), dtype=np.uint8)  # odd sides: the MP4 writer pads them


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_write_video_round_trip(tmp_path: Path, suffix: str) -> None:
    import imageio.v3 as iio

    path = write_video(_frames(), tmp_path / f"clip{suffix}", fps=4)
    back = iio.imread(path)
    assert back.shape[0] == 5
    if suffix == ".gif":
        assert Image.open(path).n_frames == 5


def test_write_video_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="uint8"):
        write_video(_frames().astype(np.float32), tmp_path / "a.gif")
    with pytest.raises(ValueError, match="empty"):
        write_video(_frames(0), tmp_path / "a.gif")
    with pytest.raises(ValueError, match="fps"):
        write_video(_frames(), tmp_path / "a.gif", fps=0)
    with pytest.raises(VideoError, match=r"\.gif or \.mp4"):
        check_video_path(tmp_path / "a.avi")
    with pytest.raises(VideoError, match="does not exist"):
        check_video_path(tmp_path / "missing" / "a.mp4")
    (tmp_path / "clip.mp4").mkdir()
    with pytest.raises(VideoError, match="is a folder"):
        check_video_path(tmp_path / "clip.mp4")
    (tmp_path / "clip.mp4").rmdir()
    assert not list(tmp_path.iterdir())  # the checks leave nothing behind


# ------------------------------------------------------------------------------------------------ play
@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> Path:
    """A two-epoch run on vocabulary set 1 with its checkpoint."""
    path = tmp_path_factory.mktemp("play") / "run"
    from test_training import SMALL

    run = CDDTrainingRun(path, epochs=2, seed=0, checkpoint_every=2, hidden_size=32, **SMALL)
    run.train()
    return path


def test_play_a_command_writes_its_video_and_reports(smoke_run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "push.gif"
    assert main(["--checkpoint", str(smoke_run), "--command", "push left red pillar", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    first = printed.splitlines()[0]
    assert first.startswith("push left red pillar (test goal): ")
    steps = int(first.rsplit(", ", 1)[1].split()[0])
    assert 1 <= steps <= 30
    assert "heard: " in printed and f"video: {out}" in printed
    # one frame per step and one for the reset
    assert Image.open(out).n_frames == steps + 1


def test_play_writes_its_video_beside_the_run_by_default(smoke_run: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)  # not into the current folder
    checkpoint = smoke_run / "checkpoints" / "last.pt"
    assert main(["--checkpoint", str(checkpoint), "--command", "push left red pillar", "--size", "32"]) == 0
    video = smoke_run / "videos" / "play_push_left_red_pillar.mp4"
    assert video.stat().st_size > 0 and f"video: {video}" in capsys.readouterr().out
    assert not list(tmp_path.iterdir())


def test_play_a_split_prints_a_success_table(smoke_run: Path, capsys) -> None:
    from torchrl_cdd.language import vocabulary

    assert main(["--checkpoint", str(smoke_run / "checkpoints" / "last.pt"), "--split", "train"]) == 0
    lines = capsys.readouterr().out.splitlines()
    goals = vocabulary(1).goals("train")
    assert lines[0] == "the stochastic sweep of run seed 0 at epoch 2"  # the run's own sweep at its epoch
    assert lines[1].split() == ["goal", "split", "success", "steps"]
    assert [line.split("  ")[0].strip() for line in lines[2 : 2 + len(goals)]] == [g.text for g in goals]
    assert lines[-1].startswith("train: ") and lines[-1].endswith("%)") and f"/{len(goals)} goals" in lines[-1]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--command", "push left purple cone"], "unknown colour 'purple'"),
        (["--command", "be near red pillar"], "outside the checkpoint's vocabulary 'set1'"),
        (["--command", "push left red pillar", "--out", "{tmp}/missing/x.mp4"], "does not exist"),
        (["--command", "push left red pillar", "--out", "{tmp}/x.avi"], ".gif or .mp4"),
        (["--split", "test", "--out", "{tmp}/x.mp4"], "--video-dir"),
    ],
)
def test_play_errors_name_the_problem(smoke_run: Path, tmp_path: Path, capsys, argv, message) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(["--checkpoint", str(smoke_run), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err


def test_play_refuses_a_missing_or_corrupt_checkpoint(tmp_path: Path, capsys) -> None:
    assert main(["--checkpoint", str(tmp_path / "none.pt"), "--command", "watch red pole"]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["--checkpoint", str(bad), "--command", "watch red pole"]) == 2
    assert "error: " in capsys.readouterr().err
    readme = tmp_path / "README.md"
    readme.write_text("# a text file\n")
    assert main(["--checkpoint", str(readme), "--command", "watch red pole"]) == 2
    err = capsys.readouterr().err
    assert "is not a checkpoint (not a file that torch.save wrote)" in err and "code" not in err


def test_human_render_mode_needs_a_display(monkeypatch) -> None:
    from torchrl_cdd.envs.gym import CDDGymEnv

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    with pytest.raises(RuntimeError, match="needs a display"):
        CDDGymEnv(render_mode="human")
    with pytest.raises(ValueError, match="render_mode"):
        CDDGymEnv(render_mode="window")


# ------------------------------------------------------------------------------------------------ dashboards
def _event_accumulator(run_dir: Path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(run_dir / "tb"), size_guidance={"images": 0, "tensors": 0, "scalars": 0})
    ea.Reload()
    return ea


def test_a_run_logs_a_video_numeric_hparams_and_split_timings(tmp_path: Path) -> None:
    from tensorboard.plugins.hparams import plugin_data_pb2
    from test_training import SMALL

    from torchrl_cdd.trainers import TrainConfig

    config = TrainConfig().replace(epochs=2, seed=0, checkpoint_every=2, hidden_size=32, **{**SMALL, "strip_every": 2})
    CDDTrainingRun(tmp_path, config, hparams=config.flat()).train()
    # one event file in the run's own folder: no timestamped hparams sub-run
    assert [p.is_file() for p in (tmp_path / "tb").iterdir()] == [True]
    ea = _event_accumulator(tmp_path)
    video = ea.Images("behaviour/video")
    assert [v.step for v in video] == [2]
    gif = tmp_path / "video.gif"
    gif.write_bytes(video[0].encoded_image_string)
    frames = Image.open(gif).n_frames
    assert 2 <= frames <= 31  # one per step of the filmed episode and one for the reset
    hparams, metrics = {}, []
    for content in ea.PluginTagToContent("hparams").values():
        data = plugin_data_pb2.HParamsPluginData.FromString(content)
        if data.HasField("session_start_info"):
            hparams = dict(data.session_start_info.hparams)
        if data.HasField("experiment"):
            metrics = [m.name.tag for m in data.experiment.metric_infos]
    assert hparams["agent.hidden_size"].number_value == 32
    assert hparams["loss.gamma"].number_value == pytest.approx(0.9)
    assert hparams["fidelity"].string_value == "reference"
    # a boolean stays a boolean (torch's writer makes it the number 0 or 1)
    assert hparams["logger.progress_bar"].WhichOneof("kind") == "bool_value"
    assert hparams["logger.progress_bar"].bool_value is False
    # a setting left to its default (None) has an empty cell, not the text "None" in a column of numbers
    assert config.flat()["loss.td_lambda"] is None and "loss.td_lambda" not in hparams
    assert all(v.WhichOneof("kind") != "string_value" or v.string_value != "None" for v in hparams.values())
    assert metrics == ["train/success", "train/learned", "eval/unlearned"]
    scalars = set(ea.Tags()["scalars"])
    assert {"train/success", "train/learned"} <= scalars  # the metrics have values in the same run
    sections = {t: ea.Scalars(t)[-1].value for t in scalars if t.startswith("time/") and t != "time/steps_per_s"}
    assert set(sections) == {f"time/{s}_s" for s in ("epoch", "collect", "replay", "update", "evaluation")} | {
        "time/logging_s",
        "time/checkpoint_s",
    }
    assert sections["time/collect_s"] > 0 and sections["time/update_s"] > 0
    assert all(v >= 0 for v in sections.values())
    # no constant chart: the command voice's η is 0, and the actor-delay flag is gone
    assert "curiosity/command" not in scalars and "train/actor_updated" not in scalars
    assert "curiosity/vision" in scalars


def test_the_dashboard_video_is_a_looping_gif_with_its_frame_time(tmp_path: Path) -> None:
    """The behaviour film reaches TensorBoard as a GIF that shows each frame 1 / BEHAVIOUR_FPS s and loops (torch's
    add_video, through moviepy, wrote none: browsers played it at their own speed)."""
    from test_training import SMALL

    from torchrl_cdd.trainers.assembly import BEHAVIOUR_FPS

    CDDTrainingRun(
        tmp_path, epochs=2, seed=0, checkpoint_every=0, hidden_size=32, **{**SMALL, "strip_every": 2}
    ).train()
    ea = _event_accumulator(tmp_path)
    assert ea.Tags()["images"] == ["behaviour/video"]
    gif = Image.open(io.BytesIO(ea.Images("behaviour/video")[0].encoded_image_string))
    assert gif.format == "GIF" and gif.n_frames >= 2
    assert gif.info["duration"] == 1000 / BEHAVIOUR_FPS and gif.info["loop"] == 0


def test_the_csv_logger_backend(tmp_path: Path) -> None:
    from test_training import SMALL

    CDDTrainingRun(
        tmp_path, epochs=2, seed=0, checkpoint_every=0, hidden_size=32, logger="csv", **{**SMALL, "strip_every": 2}
    ).train()
    scalars = tmp_path / "csv" / "scalars"
    assert (scalars / "train" / "success.csv").read_text().splitlines()[-1].startswith("2,")
    assert list((tmp_path / "csv" / "videos").iterdir())  # the behaviour video, as TorchRL's CSV logger keeps it
    assert not (tmp_path / "tb").exists()
