"""The typed training config, the recipes' registry and the checkpointer's rotation."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from torchrl_cdd.trainers import RECIPES, Checkpointer, CheckpointError, ConfigError, TrainConfig, load_checkpoint
from torchrl_cdd.trainers.config import ARCHITECTURES, GROUPS, RESUME_FIXED

ROOT = Path(__file__).resolve().parents[1]


def test_defaults_are_the_papers_run_and_every_value_has_a_check() -> None:
    config = TrainConfig()
    config.validate()
    assert (config.epochs, config.env.vocabulary, config.loss.curiosity, config.fidelity) == (
        60_000,
        3,
        "all",
        "reference",
    )
    assert (config.replay.capacity, config.replay.batch_size, config.optim.lr, config.loss.gamma) == (
        256,
        32,
        3e-4,
        0.9,
    )
    for group in (TrainConfig, *GROUPS.values()):
        for f in dataclasses.fields(group):
            if f.name not in GROUPS:
                assert callable(f.metadata["check"][0]), f"{group.__name__}.{f.name} has no check"
    assert set(ARCHITECTURES) == set(RECIPES)


def test_the_defaults_match_the_hydra_config_files() -> None:
    """The schema and torchrl_cdd/configs cannot drift apart: every group file's values equal the dataclass's."""
    import yaml

    defaults = TrainConfig().to_dict()
    for name in GROUPS:
        values = yaml.safe_load((ROOT / "torchrl_cdd" / "configs" / name / "default.yaml").read_text())
        assert values == defaults[name], name


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"lr": -1}, r"config value optim\.lr=-1 is invalid: expected a positive finite number"),
        ({"lr": float("inf")}, r"optim\.lr=inf"),
        ({"gamma": 1.5}, r"loss\.gamma=1\.5 is invalid: expected a number in \[0, 1\]"),
        ({"vocabulary": 7}, r"env\.vocabulary=7"),
        ({"verbs": ["jump"]}, r"env\.verbs"),
        ({"verbs": ["watch", "WATCH"]}, r"env\.verbs"),
        ({"fidelity": "paper"}, r"fidelity='paper'"),
        ({"device": "gpu"}, r"device='gpu'"),
        ({"precision": "fp16"}, r"optim\.precision='fp16'"),
        ({"compile_policy": "yes"}, r"collector\.compile_policy='yes'"),
        ({"logger": "wandb"}, r"logger\.backend='wandb' is invalid: expected tensorboard, csv or none"),
        ({"epochs": True}, r"epochs=True"),
        ({"batch_size": 9, "replay_capacity": 8}, r"batch_size=9 exceeds replay_capacity=8"),
        ({"keep_every": 15, "checkpoint_every": 10}, r"keep_every=15 must be a multiple of checkpoint_every=10"),
        ({"architecture": "sac_gru"}, r"curiosity='none'"),
    ],
)
def test_a_bad_value_is_refused_naming_its_key(settings: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        TrainConfig().replace(**settings)


def test_short_names_reach_every_value_and_unknown_ones_are_refused() -> None:
    names = TrainConfig.short_names()
    assert names["checkpoint_every"] == ("checkpoint", "every") and names["replay_capacity"] == ("replay", "capacity")
    assert names["logger"] == ("logger", "backend") and names["lr"] == ("optim", "lr")
    assert len(set(names.values())) == len(names)  # one short name per value
    config = TrainConfig().replace(epochs=4, checkpoint_every=0, lr=1e-3)
    assert (config.epochs, config.checkpoint.every, config.optim.lr) == (4, 0, 1e-3)
    assert TrainConfig().checkpoint.every == 1000  # replace copies; the original is untouched
    with pytest.raises(TypeError, match="unknown setting.*lrr"):
        TrainConfig().replace(lrr=1e-3)


def test_from_mapping_reads_a_composed_config_and_ignores_hydra_keys() -> None:
    config = TrainConfig.from_mapping(
        {"epochs": 7, "hydra": {"run": {}}, "optim": {"lr": 1e-3}, "env": {"verbs": None}}
    )
    assert (config.epochs, config.optim.lr, config.optim.weight_decay) == (7, 1e-3, 1e-5)
    with pytest.raises(ConfigError, match=r"optim\.weight_decay=-1"):
        TrainConfig.from_mapping({"optim": {"weight_decay": -1}})
    with pytest.raises(ConfigError, match=r"unknown config key\(s\) optim\.lrr \(did you mean optim\.lr\?\)"):
        TrainConfig.from_mapping({"optim": {"lrr": 1e-3}})


def test_a_top_level_key_outside_the_schema_is_refused_by_name() -> None:
    """Hydra's ``+epoch=3`` adds a key its schema lacks: refused (with the close key), not silently ignored while
    the run goes on for its preset's epochs."""
    from torchrl_cdd.train import check_overrides

    with pytest.raises(ConfigError, match=r"^unknown config key\(s\) epoch \(did you mean epochs\?\)$"):
        TrainConfig.from_mapping({"epoch": 3})
    assert check_overrides(["preset=smoke", "+epoch=3"]) == "unknown config key(s) epoch (did you mean epochs?)"
    assert check_overrides(["+foo=1"]) == "unknown config key(s) foo"
    assert check_overrides(["preset=smoke", "epochs=3"]) is None


def test_the_fingerprint_holds_every_setting_a_resume_cannot_change() -> None:
    fingerprint = TrainConfig().fingerprint(hidden_size=256)
    assert {key.split(".")[-1] for key in RESUME_FIXED} <= set(fingerprint)
    assert fingerprint["vocabulary"] == "set3" and fingerprint["replay_capacity"] == 256
    restricted = TrainConfig().replace(verbs=["watch", "be near"]).fingerprint(hidden_size=256)
    assert restricted["vocabulary"] != fingerprint["vocabulary"] and restricted["verbs"] == ["be near", "watch"]


def test_the_checkpointer_keeps_the_previous_checkpoint_and_verifies_settings(tmp_path: Path) -> None:
    checkpointer = Checkpointer(tmp_path, {"seed": 0}, keep_every=4, defaults={"architecture": "cdd"})
    assert checkpointer.find("auto") is None and checkpointer.find("never") is None
    for epoch in (2, 4):
        checkpointer.save(epoch, {"w": torch.full((2,), float(epoch))})
    assert load_checkpoint(checkpointer.last_path)["epoch"] == 4
    assert load_checkpoint(checkpointer.previous_path)["epoch"] == 2  # the one last.pt replaced
    assert load_checkpoint(tmp_path / "epoch_4.pt")["epoch"] == 4 and not (tmp_path / "epoch_2.pt").exists()
    assert torch.equal(checkpointer.find("auto")["state"]["w"], torch.full((2,), 4.0))
    with pytest.raises(CheckpointError, match="seed: checkpoint has 0, this run has 1"):
        Checkpointer(tmp_path, {"seed": 1}).find("auto")
    # checkpoints that predate an entry take its default
    with pytest.raises(CheckpointError, match="architecture: checkpoint has 'cdd', this run has 'sac_gru'"):
        Checkpointer(tmp_path, {"seed": 0, "architecture": "sac_gru"}, defaults={"architecture": "cdd"}).find("auto")


def test_the_hyperparameters_hold_the_fidelity_flags_in_one_entry() -> None:
    """TensorBoard's HParams tab gets one fidelity column: the mode, then each flag set otherwise than the mode."""
    plain = TrainConfig().hparams()
    assert plain["fidelity_flags"] == "reference"
    assert not [k for k in plain if k.startswith("fidelity_flags.")]
    changed = TrainConfig.from_mapping({"fidelity": "improved", "fidelity_flags": {"zbuffer_depth": True}}).hparams()
    assert changed["fidelity_flags"] == "improved; zbuffer_depth=true"
    # setting a flag to the mode's own value changes nothing
    same = TrainConfig.from_mapping({"fidelity_flags": {"zbuffer_depth": True}}).hparams()
    assert same["fidelity_flags"] == "reference"
