"""The training loop: episode replay, checkpoints, an end-to-end smoke run, exact resume and config validation."""

from __future__ import annotations

import csv
import io
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml
from tensordict import TensorDict

from torchrl_cdd.fidelity import FIDELITY_FLAG_NAMES
from torchrl_cdd.trainers import CDDTrainingRun, CheckpointError, load_checkpoint, make_replay_buffer, save_checkpoint
from torchrl_cdd.trainers.metrics import TIMED_SECTIONS

ROOT = Path(__file__).resolve().parents[1]

SMALL = dict(
    vocabulary=1,
    batch_size=2,
    replay_capacity=8,
    test_every=3,
    rolling_window=10,
    sweep_every=4,
    sweep_max_goals=1,
    scalar_every=2,
    strip_every=0,
    progress_bar=False,
    keep_every=0,
)


def _episode(i: int, length: int) -> TensorDict:
    return TensorDict(
        {
            "x": torch.full((1, length, 2), float(i)),
            ("collector", "mask"): torch.ones(1, length, dtype=torch.bool),
            ("next", "x"): torch.full((1, length, 2), float(i)),
        },
        [1, length],
    )


# ---------------------------------------------------------------------------------------------------- replay
def test_replay_pads_keeps_last_episodes_and_samples_distinct() -> None:
    rb = make_replay_buffer(capacity=3, max_steps=5, batch_size=2, seed=0)
    rb.extend(_episode(0, 2))
    first = rb.sample()
    assert first.batch_size == torch.Size([1, 5])  # all of them while fewer than batch_size are stored
    assert first["collector", "mask"].sum().item() == 2  # padding is masked out
    for i in range(1, 5):
        rb.extend(_episode(i, 3))
    assert len(rb) == 3
    stored = sorted(rb[:]["x"][:, 0, 0].tolist())
    assert stored == [2.0, 3.0, 4.0]  # FIFO: the oldest episodes were dropped
    for _ in range(20):
        ids = rb.sample()["x"][:, 0, 0]
        assert ids.unique().numel() == ids.numel() == 2  # without replacement within a batch


def test_replay_sampling_is_seeded_and_checkpointable() -> None:
    def filled(seed: int):
        rb = make_replay_buffer(capacity=8, max_steps=4, batch_size=3, seed=seed)
        for i in range(8):
            rb.extend(_episode(i, 4))
        return rb

    a, b = filled(7), filled(7)
    assert torch.equal(a.sample()["x"], b.sample()["x"])
    state = a.state_dict()
    expected = a.sample()["x"]
    c = filled(99)
    c.load_state_dict(state)
    assert torch.equal(c.sample()["x"], expected)


def _rollout_like(lengths: list[int], steps: int = 6) -> TensorDict:
    """Padded episodes as a collector writes them: ("next", "obs") at step t is "obs" at step t+1."""
    n = len(lengths)
    frames = torch.randn(n, steps + 1, 3, 2)
    t = torch.arange(steps)
    mask = t < torch.tensor(lengths).unsqueeze(-1)
    pad = mask.view(n, steps, 1, 1)
    return TensorDict(
        {
            "obs": torch.where(pad, frames[:, :-1], 0.0),
            "action": torch.where(mask.unsqueeze(-1), torch.randn(n, steps, 2), 0.0),
            ("collector", "mask"): mask,
            ("next", "obs"): torch.where(pad, frames[:, 1:], 0.0),
            ("next", "reward"): torch.where(mask.unsqueeze(-1), torch.randn(n, steps, 1), 0.0),
            ("next", "action"): torch.randn(n, steps, 2),  # not a shifted copy: must be kept whole
        },
        [n, steps],
    )


def test_replay_checkpoint_keeps_only_stored_episodes_and_each_frame_once() -> None:
    from torchrl_cdd.trainers.replay import compact_episodes, expand_episodes

    episodes = _rollout_like([6, 2, 4, 1])
    plain = compact_episodes(episodes)
    assert plain["shifted"] == [["obs"]]  # ("next", "action") differs from the shifted actions: kept whole
    assert "obs" not in plain["episodes"]["data"]["next"]
    rebuilt = expand_episodes(plain)
    assert set(rebuilt.keys(True, True)) == set(episodes.keys(True, True))
    for key in episodes.keys(True, True):
        assert torch.equal(rebuilt.get(key), episodes.get(key)), key

    rb = make_replay_buffer(capacity=16, max_steps=6, batch_size=2, seed=0)
    rb.extend(episodes)
    state = rb.state_dict()
    stored = state["_storage"]["compact_episodes"]["episodes"]
    assert stored["batch_size"] == [4, 6]  # the 4 stored episodes, not the capacity of 16
    other = make_replay_buffer(capacity=16, max_steps=6, batch_size=2, seed=5)
    other.load_state_dict(state)
    assert len(other) == 4
    for key in episodes.keys(True, True):
        assert torch.equal(other[:].get(key), rb[:].get(key)), key
    assert torch.equal(other.sample()["obs"], rb.sample()["obs"])  # the sampler's generator is restored too

    def saved_bytes(buffer) -> int:
        out = io.BytesIO()
        torch.save(buffer.state_dict(), out)
        return out.getbuffer().nbytes

    roomy = make_replay_buffer(capacity=256, max_steps=6, batch_size=2, seed=0)
    roomy.extend(episodes)
    assert saved_bytes(roomy) == saved_bytes(rb)  # the capacity's unused part is not saved
    small = make_replay_buffer(capacity=2, max_steps=6, batch_size=2)
    with pytest.raises(ValueError, match="capacity"):
        small.load_state_dict(state)


def test_replay_rejects_overlong_and_unmasked_episodes() -> None:
    rb = make_replay_buffer(capacity=3, max_steps=4, batch_size=2)
    with pytest.raises(ValueError, match="more than max_steps"):
        rb.extend(_episode(0, 5))
    with pytest.raises(KeyError, match="mask"):
        rb.extend(TensorDict({"x": torch.zeros(1, 3)}, [1, 3]))


# ---------------------------------------------------------------------------------------------------- checkpoints
def test_checkpoint_round_trip_and_errors(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "c.pt", epoch=3, state={"w": torch.arange(3)}, fingerprint={"seed": 1})
    assert not list(tmp_path.glob("*.tmp"))  # the temporary file was renamed away
    loaded = load_checkpoint(path, fingerprint={"seed": 1})
    assert loaded["epoch"] == 3 and torch.equal(loaded["state"]["w"], torch.arange(3))
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(CheckpointError, match="seed: checkpoint has 1, this run has 2"):
        load_checkpoint(path, fingerprint={"seed": 2})
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(corrupt)
    other = tmp_path / "other.pt"
    torch.save({"weights": 1}, other)
    with pytest.raises(CheckpointError, match="not a torchrl-cdd checkpoint"):
        load_checkpoint(other)


class _RunsCode:
    """A pickle payload that would create a file when unpickled (the attack a shared checkpoint could carry)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_checkpoint_that_would_run_code_is_refused_without_running(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    crafted = tmp_path / "crafted.pt"
    payload = {"format": "torchrl-cdd-checkpoint", "version": 1, "epoch": 1, "fingerprint": {}, "state": {}}
    payload["state"]["x"] = _RunsCode(marker)
    torch.save(payload, crafted)
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(crafted)
    assert not marker.exists()
    # and the package's own checkpoints, random states and a held-back episode included, load safely
    run = CDDTrainingRun(tmp_path / "run", epochs=2, seed=0, checkpoint_every=2, **SMALL)
    run.train()
    state = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=True)["state"]
    assert state["replay"]["pending"] is not None and isinstance(state["rng"]["numpy"]["key"], torch.Tensor)


# ---------------------------------------------------------------------------------------------------- training
def _read(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _params(run: CDDTrainingRun) -> dict[str, torch.Tensor]:
    out = {f"wm.{k}": v.detach().clone() for k, v in run.agent.world_model.state_dict().items()}
    out.update({f"sac.{k}": v.detach().clone() for k, v in run.losses.sac.state_dict().items()})
    return out


def test_smoke_run_writes_results_events_and_checkpoint(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = CDDTrainingRun(tmp_path, epochs=6, seed=0, checkpoint_every=3, **SMALL)
    before = {k: v.clone() for k, v in run.agent.world_model.state_dict().items()}
    rates = run.train()
    assert run.counter.epoch == 6
    assert "train/success" in rates
    episodes = _read(tmp_path / "episodes.csv")
    phases = [r["phase"] for r in episodes]
    assert phases.count("train") == 6
    assert phases.count("test") == 3  # epochs 0, 3 and 6
    assert {"sweep_deterministic", "sweep_stochastic"} <= set(phases)
    # sweeps run exactly the goals asked for (here the first goal of each split), not sampled ones
    vocab = run.vocabulary
    expected = {(g.verb, g.colour, g.shape) for split in ("train", "test") for g in vocab.goals(split)[:1]}
    swept = {(int(r["verb"]), int(r["colour"]), int(r["shape"])) for r in episodes if r["phase"].startswith("sweep")}
    assert swept == expected
    assert all(r["split"] == "train" for r in episodes if r["phase"] == "train")
    assert all(r["split"] == "test" for r in episodes if r["phase"] == "test")
    tags = {r["tag"] for r in _read(tmp_path / "scalars.csv")}
    for tag in (
        "loss/qvalue",
        "loss/actor",
        "loss/alpha",
        "loss/complexity_vision",
        "loss/accuracy_touch",
        "curiosity/vision",
        "train/success",
        "train/alpha",
        "train/entropy",
        "train/q_value",
        "time/epoch_s",
        "time/steps_per_s",
    ):
        assert tag in tags, tag
    speeds = [float(r["value"]) for r in _read(tmp_path / "scalars.csv") if r["tag"] == "time/steps_per_s"]
    assert all(0 < v < 1e5 for v in speeds)
    events = EventAccumulator(str(next((tmp_path / "tb").rglob("events.out.tfevents*")).parent))
    events.Reload()
    assert {"loss/qvalue", "curiosity/touch", "train/success"} <= set(events.Tags()["scalars"])
    assert (tmp_path / "checkpoints" / "last.pt").exists()
    stored = run.replay[:]
    assert "embedding" not in stored and "hidden" not in stored  # the acting extras stay out
    assert ("next", "vision") in stored.keys(True)
    after = run.agent.world_model.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before if after[k].is_floating_point())


def test_the_trainer_keeps_no_per_epoch_history(tmp_path: Path) -> None:
    """Memory stays flat: TorchRL's Trainer would append every epoch's losses to a list for ever."""
    run = CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=0, **SMALL)
    run.train()
    assert sum(len(v) for v in run.trainer._log_dict.values()) == 0


def test_resume_continues_exactly(tmp_path: Path) -> None:
    straight = CDDTrainingRun(tmp_path / "straight", epochs=4, seed=3, checkpoint_every=0, **SMALL)
    straight.train()
    first = CDDTrainingRun(tmp_path / "resumed", epochs=2, seed=3, checkpoint_every=2, **SMALL)
    first.train()
    resumed = CDDTrainingRun(tmp_path / "resumed", epochs=4, seed=3, checkpoint_every=2, **SMALL)
    assert resumed.counter.epoch == 2
    resumed.train()
    a, b = _params(straight), _params(resumed)
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k

    def rows(p: Path) -> list[tuple[str, ...]]:
        return [
            (r["epoch"], r["phase"], r["verb"], r["colour"], r["shape"], r["success"])
            for r in _read(p / "episodes.csv")
        ]

    assert rows(tmp_path / "straight") == rows(tmp_path / "resumed")


def test_resume_rejects_a_mismatched_checkpoint(tmp_path: Path) -> None:
    CDDTrainingRun(tmp_path, epochs=2, seed=0, checkpoint_every=2, **SMALL).train()
    with pytest.raises(CheckpointError, match="seed"):
        CDDTrainingRun(tmp_path, epochs=4, seed=1, checkpoint_every=2, **SMALL)


def _train_cli(*overrides: str, cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "examples" / "train_cdd.py"), *overrides, f"hydra.run.dir={cwd}"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("optim.lr=-1", "optim.lr"),
        ("loss.curiosity=lots", "loss.curiosity"),
        ("replay.batch_size=0", "replay.batch_size"),
        ("env.vocabulary=7", "env.vocabulary"),
        ("loss.alpha_init=0", "loss.alpha_init"),
        ("fidelity=paper", "fidelity"),
        ("optim.lr=inf", "optim.lr"),
        ("loss.dkl_max=inf", "loss.dkl_max"),
        ("loss.alpha_init=inf", "loss.alpha_init"),
        ("optim.weight_decay=inf", "optim.weight_decay"),
        ("loss.action_prior_coef=inf", "loss.action_prior_coef"),
        ("loss.target_entropy_per_dim=nan", "loss.target_entropy_per_dim"),
    ],
)
def test_bad_config_value_is_rejected_naming_it(tmp_path: Path, override: str, message: str) -> None:
    proc = _train_cli("preset=smoke", override, cwd=tmp_path / "run")
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()  # a refused launch leaves no folder behind


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("optim.lrr=3", "error: unknown config key optim.lrr; the keys of optim are: lr, alpha_lr, weight_decay"),
        ("preset=nope", "error: unknown preset 'nope'; the options of preset are: baseline_sac_gru"),
        ("hydra/launcher=nosuch", "error: unknown hydra/launcher 'nosuch'; the options of hydra/launcher are: basic, "),
        ("+epoch=3", "error: unknown config key(s) epoch (did you mean epochs?)"),
        ("optim.lr=abc", "error: config value optim.lr='abc' is invalid: expected float"),
    ],
)
def test_a_command_line_hydra_cannot_compose_is_one_line_and_exit_2(
    tmp_path: Path, override: str, message: str
) -> None:
    proc = _train_cli(override, cwd=tmp_path / "run")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith(message)
    assert "HYDRA_FULL_ERROR" not in proc.stderr and not (tmp_path / "run").exists()


@pytest.mark.parametrize("signum", [signal.SIGTERM, pytest.param(signal.SIGHUP, marks=pytest.mark.slow)])
def test_stop_signal_checkpoints_exits_non_zero_and_resumes(tmp_path: Path, signum: int) -> None:
    """SIGTERM (kill, SLURM preemption) and SIGHUP stop a run like Ctrl-C: a checkpoint after the current epoch,
    then exit code 128 + signal; the same command resumes from that epoch, and a finished run says so."""
    args = [sys.executable, str(ROOT / "examples" / "train_cdd.py"), "preset=smoke", "epochs=400"]
    args += ["logger.progress_bar=false", "eval.sweep_every=0", "checkpoint.every=0", f"hydra.run.dir={tmp_path}"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    episodes = tmp_path / "episodes.csv"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and (not episodes.exists() or len(episodes.read_text().splitlines()) < 4):
        time.sleep(0.2)
    sent = time.monotonic()
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    # within 10 s on an idle 2-core machine (docs/training.rst); the bound here only catches a hang on a busy one
    assert time.monotonic() - sent < 60, "the run took over 60 s to stop"
    assert proc.returncode == 128 + signum, err[-2000:]
    assert f"interrupted by {signal.Signals(signum).name}" in err
    stopped = load_checkpoint(tmp_path / "checkpoints" / "last.pt")["state"]["epoch"]
    assert 1 <= stopped < 400
    assert max(int(r["epoch"]) for r in _read(episodes) if r["phase"] == "train") == stopped
    resumed = _train_cli("preset=smoke", f"epochs={stopped + 2}", "logger.progress_bar=false", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert f"resuming from epoch {stopped} of {stopped + 2}" in resumed.stdout
    again = _train_cli("preset=smoke", f"epochs={stopped + 2}", cwd=tmp_path)
    assert again.returncode == 0 and "already complete" in again.stdout


def test_train_cli_smoke_preset(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "RL_LOGGING_LEVEL"}
    proc = _train_cli(
        "preset=smoke", "epochs=4", "logger.progress_bar=false", "eval.sweep_every=0",
        "fidelity_flags.done_at_time_limit=false", cwd=tmp_path, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "[torchrl][INFO]" not in proc.stdout + proc.stderr  # TorchRL's INFO lines are off in the script
    # the run records every fidelity flag as resolved: the reference's, but for the one set on the command line
    recorded = yaml.safe_load((tmp_path / "config.yaml").read_text())["fidelity_flags"]
    assert recorded == {**dict.fromkeys(FIDELITY_FLAG_NAMES, True), "done_at_time_limit": False}
    fingerprint = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)["fingerprint"]
    assert fingerprint["fidelity"] == "reference" and fingerprint["fidelity_flags"] == {"done_at_time_limit": False}
    assert len([r for r in _read(tmp_path / "episodes.csv") if r["phase"] == "train"]) == 4
    log = (tmp_path / "train_cdd.log").read_text()  # the run's own lines, with their times
    assert f"run folder: {tmp_path}" in log and "rolling success rates: " in log


@pytest.mark.parametrize("preset", ["fast", "fast_no_curiosity"])
def test_the_fast_presets_run_20_epochs_relabelling_and_stepping_sac_eight_times(tmp_path: Path, preset: str) -> None:
    """A 20-epoch run of each fast preset (docs: Developing faster), end to end through the CLI."""
    proc = _train_cli(f"preset={preset}", "epochs=20", "logger.progress_bar=false", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    config = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert config["fidelity"] == "improved" and config["replay"]["hindsight"] == 1.0
    assert config["loss"]["sac_updates"] == 8
    assert config["loss"]["curiosity"] == ("all" if preset == "fast" else "none")
    rows = _read(tmp_path / "episodes.csv")
    assert len([r for r in rows if r["phase"] == "train"]) == 20
    state = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)["state"]
    assert state["stepper"]["updates"] == 20  # improved timing: an update on every epoch, 8 SAC steps each
    assert state["stepper"]["optimizers"]["critic"]["state"][0]["step"].item() == 160


def test_alpha_starts_where_the_reference_entropy_weight_starts() -> None:
    from torchrl_cdd.trainers import make_agent, make_losses

    losses = make_losses(make_agent())
    # the reference: alpha = 1 on a log-prob averaged over the 4 action dims == alpha = 1/4 on the summed log-prob
    assert torch.isclose(losses.sac.log_alpha.exp(), torch.tensor(0.25))
    assert losses.sac.target_entropy.item() == pytest.approx(-6.0)


def test_make_adam_is_the_papers_adam_and_checks_its_arguments() -> None:
    from torchrl_cdd.optimization import make_adam

    torch.manual_seed(0)
    fused = [torch.randn(5, 3, requires_grad=True), torch.randn(7, requires_grad=True)]
    plain = [p.detach().clone().requires_grad_() for p in fused]
    opt_fused = make_adam(fused)
    opt_plain = torch.optim.Adam(plain, lr=3e-4, weight_decay=1e-5, foreach=False)
    assert opt_fused.defaults["lr"] == 3e-4 and opt_fused.defaults["weight_decay"] == 1e-5
    for _ in range(20):
        grads = [torch.randn_like(p) for p in fused]
        for ps, opt in ((fused, opt_fused), (plain, opt_plain)):
            for p, g in zip(ps, grads, strict=True):
                p.grad = g.clone()
            opt.step()
    for a, b in zip(fused, plain, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)
        assert not torch.equal(a, torch.zeros_like(a))
    with pytest.raises(ValueError, match="lr must be positive"):
        make_adam(fused, lr=0)
    with pytest.raises(ValueError, match="weight_decay"):
        make_adam(fused, weight_decay=-1)
    with pytest.raises(ValueError, match="no parameters"):
        make_adam([])


# ---------------------------------------------------------------------------------------------------- run folder
def test_a_run_folder_has_one_owner_and_a_stale_lock_is_taken_over(tmp_path: Path) -> None:
    import json
    import socket

    from torchrl_cdd.trainers.run_folder import RunFolderError, RunFolderLock

    holder = RunFolderLock(tmp_path)
    holder.acquire()
    with pytest.raises(RunFolderError, match=rf"in use by pid {os.getpid()} on {socket.gethostname()}"):
        CDDTrainingRun(tmp_path, epochs=2, seed=0, **SMALL)
    holder.release()
    # a lock left by a process that is gone (same host) is taken over
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (tmp_path / ".lock").write_text(json.dumps({"pid": int(dead.stdout), "host": socket.gethostname(), "started": "x"}))
    run = CDDTrainingRun(tmp_path, epochs=1, seed=0, **SMALL)
    assert json.loads((tmp_path / ".lock").read_text())["pid"] == os.getpid()
    run.train()
    assert not (tmp_path / ".lock").exists()  # released at the end


def test_a_fresh_start_never_overwrites_results(tmp_path: Path) -> None:
    from torchrl_cdd.trainers.run_folder import RunFolderError

    CDDTrainingRun(tmp_path, epochs=2, seed=0, checkpoint_every=0, **SMALL).train()
    (tmp_path / "checkpoints" / "last.pt").unlink()  # a completed run whose checkpoint was deleted: weights.pt stays
    rows = (tmp_path / "episodes.csv").read_text()
    with pytest.raises(RunFolderError, match=r"already holds results .*with a completed run's weights\.pt"):
        CDDTrainingRun(tmp_path, epochs=2, seed=0, **SMALL)
    assert (tmp_path / "episodes.csv").read_text() == rows  # nothing appended
    run = CDDTrainingRun(tmp_path, epochs=2, seed=0, overwrite=True, **SMALL)
    run.train()
    (aside,) = (tmp_path / "previous").iterdir()
    assert (aside / "episodes.csv").read_text() == rows  # moved aside, not deleted
    assert len(_read(tmp_path / "episodes.csv")) == len(_read(aside / "episodes.csv"))  # a new run, not appended
    # resume=never on a folder with a checkpoint is refused in the same way
    with pytest.raises(RunFolderError, match="with a checkpoint"):
        CDDTrainingRun(tmp_path, epochs=2, seed=0, resume="never", **SMALL)


def test_a_launch_stopped_before_its_first_checkpoint_restarts_afresh_with_the_same_command(
    tmp_path: Path, capsys
) -> None:
    """Its partial rows are replaced (not appended to), with one line; the run then equals an uninterrupted one."""
    straight = tmp_path / "straight"
    CDDTrainingRun(straight, epochs=3, seed=1, checkpoint_every=0, **SMALL).train()
    killed = tmp_path / "killed"
    CDDTrainingRun(killed, epochs=3, seed=1, checkpoint_every=0, **SMALL).train()
    for name in ("checkpoints", "weights.pt"):  # what a launch killed before its first checkpoint never wrote
        path = killed / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    (killed / "config.yaml").write_text("partial: true\n")
    capsys.readouterr()
    CDDTrainingRun(killed, epochs=3, seed=1, checkpoint_every=0, **SMALL).train()
    assert "partial results of a launch stopped before its first checkpoint" in capsys.readouterr().out
    assert (killed / "episodes.csv").read_text() == (straight / "episodes.csv").read_text()
    assert not (killed / "config.yaml").exists() and not (killed / "previous").exists()
    assert [r["start_epoch"] for r in _read(killed / "launches.csv")] == ["0", "0"]  # both launches recorded


def test_settings_that_would_be_changed_quietly_are_refused(tmp_path: Path) -> None:
    settings = {**SMALL, "batch_size": 9, "replay_capacity": 8}
    with pytest.raises(ValueError, match="batch_size=9 exceeds replay_capacity=8"):
        CDDTrainingRun(tmp_path / "a", epochs=2, **settings)
    with pytest.raises(ValueError, match="keep_every=15 must be a multiple of checkpoint_every=10"):
        CDDTrainingRun(tmp_path / "b", epochs=2, **{**SMALL, "keep_every": 15}, checkpoint_every=10)


def test_a_failed_checkpoint_write_names_the_file_and_keeps_the_last_one(tmp_path: Path, monkeypatch) -> None:
    path = save_checkpoint(tmp_path / "last.pt", epoch=1, state={"w": torch.zeros(2)}, fingerprint={})

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(CheckpointError, match=r"last\.pt.*No space left on device; the checkpoints already there"):
        save_checkpoint(path, epoch=2, state={"w": torch.ones(2)}, fingerprint={})
    monkeypatch.undo()
    assert load_checkpoint(path)["epoch"] == 1 and not list(tmp_path.glob("*.tmp"))


def test_resume_with_another_thread_count_warns(tmp_path: Path) -> None:
    threads = torch.get_num_threads()
    CDDTrainingRun(tmp_path, epochs=1, seed=0, checkpoint_every=1, **SMALL).train()
    torch.set_num_threads(threads + 1)
    try:
        with pytest.warns(UserWarning, match=f"written with {threads} torch threads"):
            CDDTrainingRun(tmp_path, epochs=2, seed=0, **SMALL).close()
    finally:
        torch.set_num_threads(threads)


def test_a_non_finite_update_stops_the_run_naming_it_and_keeps_the_good_checkpoint(tmp_path: Path) -> None:
    from torchrl_cdd.optimization import NonFiniteError

    run = CDDTrainingRun(tmp_path, epochs=8, seed=0, checkpoint_every=1, lr=1e30, **SMALL)
    with pytest.raises(NonFiniteError, match=r"update \d+: .*(is nan|is inf|NaN or infinity)"):
        run.train()
    run.close()
    saved = load_checkpoint(tmp_path / "checkpoints" / "last.pt")["state"]
    assert 1 <= saved["epoch"] < 8
    params = [v for k, v in saved["world_model"].items() if v.is_floating_point()]
    assert all(bool(torch.isfinite(v).all()) for v in params)  # never a non-finite model on disk


def test_bad_values_in_an_updates_batch_are_named_by_one_check_before_it() -> None:
    from _episodes import padded_episodes

    from torchrl_cdd import keys
    from torchrl_cdd.language import NUM_TOKENS
    from torchrl_cdd.trainers import CDDOptimizationStepper, make_agent, make_losses, make_optimizers

    agent = make_agent()
    losses = make_losses(agent)
    stepper = CDDOptimizationStepper(losses, make_optimizers(losses))
    batch = padded_episodes()
    batch.get(("next", keys.TOUCH))[0, 0, 0] = float("nan")
    batch.get(keys.COMMAND)[1, 0, 0] = NUM_TOKENS
    # one check of the batch before the update (the modules skip theirs inside it) names every bad entry
    with pytest.raises(ValueError, match=r"\('next', 'touch'\) \(NaN or inf\), 'command' \(a token id outside"):
        stepper.update(batch)
    assert stepper.updates == 0  # nothing was stepped


def test_resume_refuses_changed_settings_naming_them_and_applies_the_changeable(tmp_path: Path) -> None:
    CDDTrainingRun(tmp_path, epochs=2, seed=0, checkpoint_every=2, **SMALL).train()
    with pytest.raises(
        CheckpointError,
        match=r"loss.gamma: checkpoint has 0.9, this run has 0.8; optim.lr: checkpoint has 0.0003, this run has 0.001"
        r".*start this one afresh with checkpoint.resume=never checkpoint.overwrite=true",
    ):
        CDDTrainingRun(tmp_path, epochs=4, seed=0, lr=1e-3, gamma=0.8, **SMALL)
    run = CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=2, **{**SMALL, "scalar_every": 1})
    assert run.epoch.clocks.log.every == 1  # a changeable setting is applied
    run.train()
    launches = _read(tmp_path / "launches.csv")
    assert [(r["start_epoch"], r["epochs"]) for r in launches] == [("0", "2"), ("2", "4")]
    # the way out the message names works: the old results move aside and the run starts afresh
    fresh = CDDTrainingRun(tmp_path, epochs=1, seed=0, lr=1e-3, gamma=0.8, resume="never", overwrite=True, **SMALL)
    assert fresh.counter.epoch == 0 and list((tmp_path / "previous").iterdir())
    fresh.close()


def test_tensorboard_has_no_duplicate_steps_after_a_resume(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    settings = {**SMALL, "scalar_every": 1, "keep_every": 2}
    CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=2, **settings).train()
    # an interrupted launch had logged epochs 3-4 past the checkpoint of epoch 2; the resume re-runs them
    resumed = CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=2, resume=str(
        tmp_path / "checkpoints" / "epoch_2.pt"), **settings)  # fmt: skip
    resumed.train()
    events = EventAccumulator(str(tmp_path / "tb"))
    events.Reload()
    steps = [e.step for e in events.Scalars("loss/qvalue")]
    assert sorted(steps) == sorted(set(steps)) and max(steps) == 4


def test_resume_with_two_envs_continues_exactly(tmp_path: Path) -> None:
    """Every worker's random state is saved and restored: 2 + resume + 2 epochs equal 4 straight (2 envs)."""
    two = dict(SMALL, num_envs=2, test_every=0, sweep_every=0)
    straight = CDDTrainingRun(tmp_path / "straight", epochs=4, seed=3, checkpoint_every=0, **two)
    straight.train()
    CDDTrainingRun(tmp_path / "resumed", epochs=2, seed=3, checkpoint_every=2, **two).train()
    resumed = CDDTrainingRun(tmp_path / "resumed", epochs=4, seed=3, checkpoint_every=2, **two)
    assert resumed.counter.epoch == 2
    resumed.train()
    a, b = _params(straight), _params(resumed)
    for k in a:
        assert torch.equal(a[k], b[k]), k

    def goals(p: Path) -> list[tuple[str, ...]]:
        return [(r["epoch"], r["verb"], r["colour"], r["shape"], r["success"]) for r in _read(p / "episodes.csv")]

    straight_goals = goals(tmp_path / "straight")
    assert len(straight_goals) == 8  # two whole episodes per epoch
    assert straight_goals == goals(tmp_path / "resumed")
    # the two workers draw their own goals (not one stream twice)
    assert [g[1:4] for g in straight_goals[0::2]] != [g[1:4] for g in straight_goals[1::2]]


def test_a_run_folder_that_cannot_be_written_is_named(tmp_path: Path, capsys) -> None:
    """The run's log file is the first thing a launch writes: its handler names the folder and exits with 2."""
    import logging.config

    from hydra import compose, initialize_config_dir

    from torchrl_cdd.trainers.run_folder import RunLogFileHandler

    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")  # a file where the run folder should be: no user can create a file inside it
    with pytest.raises(SystemExit) as exit_info:
        logging.config.dictConfig(
            {
                "version": 1,
                "handlers": {
                    "file": {
                        "class": f"{RunLogFileHandler.__module__}.RunLogFileHandler",
                        "filename": str(blocker / "train_cdd.log"),
                    }
                },
            }
        )
    assert exit_info.value.code == 2
    assert f"cannot write to the run folder {str(blocker)!r}" in capsys.readouterr().err
    import importlib.util

    spec = importlib.util.spec_from_file_location("train_cdd", ROOT / "examples" / "train_cdd.py")
    spec.loader.exec_module(importlib.util.module_from_spec(spec))  # registers the config schema
    with initialize_config_dir(config_dir=str(ROOT / "torchrl_cdd" / "configs"), version_base="1.3"):
        cfg = compose(config_name="config", return_hydra_config=True)
    assert cfg.hydra.job_logging.handlers.file["class"] == "torchrl_cdd.trainers.run_folder.RunLogFileHandler"


def test_a_stop_during_a_sweep_checkpoints_at_once_and_the_resumed_run_evaluates_that_epoch(
    tmp_path: Path, monkeypatch
) -> None:
    """A full sweep takes about a minute: a stop request ends it after the current episode, its effects rolled
    back; the resumed run evaluates that epoch first and equals the uninterrupted run, rows included."""
    import torchrl_cdd.trainers.evaluation as evaluation

    settings = dict(SMALL, test_every=2, sweep_every=2, sweep_max_goals=1, epochs=4, seed=4)
    straight = CDDTrainingRun(tmp_path / "straight", checkpoint_every=0, **settings)
    straight.train()

    interrupted = CDDTrainingRun(tmp_path / "resumed", checkpoint_every=0, **settings)
    real_run_episode = evaluation.run_episode
    calls = {"sweep": 0}

    def stop_in_the_sweep(env, policy, **kwargs):
        if "goal" in kwargs:  # a sweep's episode
            calls["sweep"] += 1
            if calls["sweep"] == 2:
                interrupted.request_stop(signal.SIGTERM)
        return real_run_episode(env, policy, **kwargs)

    monkeypatch.setattr(evaluation, "run_episode", stop_in_the_sweep)
    interrupted.train()
    monkeypatch.setattr(evaluation, "run_episode", real_run_episode)
    assert interrupted.counter.epoch == 2 and calls["sweep"] == 2
    assert load_checkpoint(tmp_path / "resumed" / "checkpoints" / "last.pt")["state"]["evaluation"]["pending"] == 2
    assert not [r for r in _read(tmp_path / "resumed" / "episodes.csv") if r["epoch"] == "2" and r["phase"] != "train"]

    resumed = CDDTrainingRun(tmp_path / "resumed", checkpoint_every=0, **settings)
    assert not resumed.complete
    resumed.train()
    a, b = _params(straight), _params(resumed)
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert _read(tmp_path / "straight" / "episodes.csv") == _read(tmp_path / "resumed" / "episodes.csv")
    straight_scalars = [(r["epoch"], r["tag"], r["value"]) for r in _read(tmp_path / "straight" / "scalars.csv")]
    resumed_scalars = [(r["epoch"], r["tag"], r["value"]) for r in _read(tmp_path / "resumed" / "scalars.csv")]
    assert [s for s in straight_scalars if not s[1].startswith("time/")] == [
        s for s in resumed_scalars if not s[1].startswith("time/")
    ]


def test_each_sweep_is_logged_once(tmp_path: Path) -> None:
    """The sweep's rates reach scalars.csv (and TensorBoard) at the flush after the sweep, not at every flush."""
    CDDTrainingRun(tmp_path, epochs=8, seed=0, checkpoint_every=0, **{**SMALL, "logger": None}).train()
    sweep_epochs = sorted(
        {int(r["epoch"]) for r in _read(tmp_path / "scalars.csv") if r["tag"].startswith("eval/sweep_")}
    )
    flush_epochs = sorted({int(r["epoch"]) for r in _read(tmp_path / "scalars.csv")})
    assert flush_epochs == [2, 4, 6, 8] and sweep_epochs == [4, 8]


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_a_run_trains_evaluates_and_resumes_on_cuda(tmp_path: Path) -> None:
    """``device="cuda"``: the collector hands episodes to the GPU, the replay and every update live there, the
    evaluation acts there, and a checkpoint resumes."""
    run = CDDTrainingRun(tmp_path, epochs=3, seed=0, checkpoint_every=3, device="cuda", **SMALL)
    run.train()
    assert run.replay.sample().device.type == "cuda"
    assert all(p.is_cuda for p in run.agent.world_model.parameters())
    resumed = CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=4, device="cuda", **SMALL)
    assert resumed.counter.epoch == 3
    resumed.train()
    assert resumed.counter.epoch == 4


def test_a_relaunch_of_a_complete_run_leaves_no_second_event_file(tmp_path: Path) -> None:
    """Relaunching a finished run does nothing, and writes nothing: no new TensorBoard event file holding only its
    session marker beside the run's own."""
    CDDTrainingRun(tmp_path, epochs=2, seed=0, checkpoint_every=0, **SMALL).train()
    before = sorted(p.name for p in (tmp_path / "tb").rglob("events.out.tfevents*"))
    again = CDDTrainingRun(tmp_path, epochs=2, seed=0, checkpoint_every=0, **SMALL)
    assert again.complete and again.logger is None
    again.train()
    assert sorted(p.name for p in (tmp_path / "tb").rglob("events.out.tfevents*")) == before and len(before) == 1


def test_the_dashboard_opens_on_a_layout_whose_every_chart_has_its_scalars(tmp_path: Path) -> None:
    """A fresh run writes TensorBoard's Custom Scalars layout (success, free energy, exploration, critics) into its
    own event file, and each of the layout's tag patterns matches a scalar the run logged: no empty chart."""
    import re

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.custom_scalar import layout_pb2

    from torchrl_cdd.trainers.tensorboard import DASHBOARD_LAYOUT

    CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=0, **{**SMALL, "test_every": 2}).train()
    events = EventAccumulator(str(next((tmp_path / "tb").rglob("events.out.tfevents*")).parent))
    events.Reload()
    (config,) = events.Tensors("custom_scalars__config__")  # PyTorch's writer stores the layout as a tensor
    layout = layout_pb2.Layout.FromString(config.tensor_proto.string_val[0])
    written = {c.title: {chart.title: list(chart.multiline.tag) for chart in c.chart} for c in layout.category}
    assert written == DASHBOARD_LAYOUT
    scalars = events.Tags()["scalars"]
    for category, charts in DASHBOARD_LAYOUT.items():
        for chart, patterns in charts.items():
            for pattern in patterns:
                if pattern == r"eval/sweep_deterministic/unlearned$":  # logged at a sweep's epoch, none here
                    continue
                assert any(re.match(pattern, tag) for tag in scalars), (category, chart, pattern)


def test_the_time_sections_of_a_flush_cover_the_same_epochs_as_its_epoch_time(tmp_path: Path) -> None:
    """Every ``time/*`` of a flush is a mean over the same epochs (those since the previous flush): the sections,
    each timed inside that window, add up to no more than ``time/epoch_s``, even at a flush whose window holds a
    long sweep (when the epoch time lagged one window, the sweep's seconds were in the sections but not in it)."""
    settings = {**SMALL, "sweep_every": 2, "sweep_max_goals": 6, "test_every": 0, "logger": None}
    CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=0, **settings).train()
    by_epoch: dict[int, dict[str, float]] = {}
    for r in _read(tmp_path / "scalars.csv"):
        if r["tag"].startswith("time/"):
            by_epoch.setdefault(int(r["epoch"]), {})[r["tag"]] = float(r["value"])
    assert sorted(by_epoch) == [2, 4]
    for epoch, times in by_epoch.items():
        sections = sum(times[f"time/{name}_s"] for name in TIMED_SECTIONS)
        assert times["time/evaluation_s"] > 0, epoch  # the sweep at the flush's own epoch is in its window
        assert sections <= times["time/epoch_s"] * (1 + 1e-9), (epoch, sections, times["time/epoch_s"])


def test_progress_is_plain_lines_where_stderr_is_not_a_terminal(capsys) -> None:
    """No carriage-return bar in a log file: a line at most every PROGRESS_LINE_SECONDS, and one at the last epoch."""
    from torchrl_cdd.trainers.progress import Progress

    class _Stats:
        def summary(self) -> dict[str, float]:
            return {"train/success": 0.25}

    progress = Progress(5, _Stats(), progress_bar=True)
    progress.setup(0)  # pytest's captured stderr is not a terminal
    try:
        for epoch in range(1, 6):
            progress.show(epoch)
    finally:
        progress.shutdown()
    err = capsys.readouterr().err
    assert "\r" not in err
    assert err.splitlines() == [err.splitlines()[0]] and err.startswith("epoch 5/5: ")
    assert "train=0.25" in err


def test_check_finite_passes_finite_state_and_names_a_non_finite_term_or_parameter() -> None:
    from tensordict import TensorDict

    from torchrl_cdd.optimization import DelayedActorStepper, NonFiniteError

    nets = {name: torch.nn.Linear(3, 2) for name in ("critic", "actor", "alpha")}
    stepper = DelayedActorStepper({n: torch.optim.Adam(m.parameters()) for n, m in nets.items()})
    metrics = TensorDict({"loss_actor": torch.tensor(0.5), "steps": torch.tensor(3)}, [])
    stepper.check_finite(metrics)  # all finite: no error
    with pytest.raises(NonFiniteError, match="loss_qvalue is inf"):
        stepper.check_finite(metrics.update({"loss_qvalue": torch.tensor(float("inf"))}))
    with torch.no_grad():
        nets["actor"].weight[1, 2] = float("nan")
    with pytest.raises(NonFiniteError, match=r"a parameter of the 'actor' optimiser \(shape \(2, 3\)\)"):
        stepper.check_finite(TensorDict({"loss_actor": torch.tensor(0.5)}, []))


def test_check_finite_reads_one_value_back_per_device(monkeypatch) -> None:
    """D3: one host read-back for every loss term and parameter together (on CUDA each read is a sync), not one per
    tensor; counted through ``Tensor.__bool__``, the read the check makes."""
    from tensordict import TensorDict

    from torchrl_cdd.optimization import DelayedActorStepper

    nets = {name: torch.nn.Sequential(torch.nn.Linear(3, 8), torch.nn.Linear(8, 2)) for name in ("critic", "actor")}
    nets["alpha"] = torch.nn.Linear(1, 1)
    stepper = DelayedActorStepper({n: torch.optim.Adam(m.parameters()) for n, m in nets.items()})
    metrics = TensorDict({f"loss_{i}": torch.tensor(float(i)) for i in range(5)}, [])
    reads = []
    original = torch.Tensor.__bool__

    def counting(self: torch.Tensor) -> bool:
        reads.append(self.shape)
        return original(self)

    monkeypatch.setattr(torch.Tensor, "__bool__", counting)
    stepper.check_finite(metrics)
    assert len(reads) == 1  # 5 loss terms and 10 parameter tensors: one read


@pytest.mark.parametrize("store_after_update", [False, True])
def test_the_replay_hook_stores_episodes_where_they_were_collected(monkeypatch, store_after_update: bool) -> None:
    """D2: the episodes reach the replay as collected (on CUDA: on the device, where the replay lives), not through a
    host copy; the Trainer's later ops get the host copy. Counted through a stub of ``TensorDict.cpu``."""
    from tensordict import TensorDict

    from torchrl_cdd.trainers.replay import EpisodeReplayTrainer

    stored: list[TensorDict] = []
    copies: list[TensorDict] = []

    class Replay:
        def extend(self, batch: TensorDict) -> None:
            stored.append(batch)

    original = TensorDict.cpu

    def counted_cpu(self: TensorDict) -> TensorDict:
        copies.append(original(self))
        return copies[-1]

    monkeypatch.setattr(TensorDict, "cpu", counted_cpu)
    hook = EpisodeReplayTrainer.__new__(EpisodeReplayTrainer)  # the op alone, around a stub replay
    hook.replay_buffer, hook.store_after_update, hook.pending = Replay(), store_after_update, None
    episodes = [TensorDict({"x": torch.full((1, 3), float(i))}, [1, 3]) for i in range(3)]
    for episode in episodes:
        out = hook.extend(episode)
        assert torch.equal(out["x"], episode["x"])  # the Trainer's later ops get this epoch's episodes
    assert len(copies) == 3  # one host copy per epoch, for the later ops
    assert not any(s is c for s in stored for c in copies)  # none of them is what was stored
    if store_after_update:
        assert [float(s["x"][0, 0]) for s in stored] == [0.0, 1.0]  # each epoch's after the next update
    else:
        assert all(s is e for s, e in zip(stored, episodes, strict=True))  # stored as collected
