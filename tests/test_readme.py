"""The README's commands are ones that work: each ``make`` target exists, each Hydra override composes into a valid
training config, each ``python -m`` module exists and its arguments parse, each script it names is in the
repository. Nothing here trains; ``tests/test_training.py`` and ``tests/test_wheel.py`` run the commands."""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _commands() -> list[str]:
    """Every command line of the README: the lines of its ``bash`` blocks (comments dropped) and each inline
    ``make ...`` / ``python ...`` span."""
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", README, flags=re.S):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line and not line.startswith("#"):
                lines.append(line)
    lines += re.findall(r"`((?:make|python|\.venv/bin/python) [^`]+)`", README)
    return list(dict.fromkeys(lines))  # each once


COMMANDS = _commands()
MAKE_TARGETS = set(re.findall(r"^([a-z-]+):", (ROOT / "Makefile").read_text(), flags=re.M))


def _overrides(words: list[str]) -> list[str]:
    """Hydra's overrides of a training command, a sweep's first value standing for the sweep; ``hydra/...``
    groups are checked as files (they configure Hydra, not the run)."""
    out = []
    for word in words:
        if word == "-m":
            continue
        key, _, value = word.partition("=")
        if key.startswith("hydra/"):
            assert (ROOT / "torchrl_cdd" / "configs" / f"{key}/{value}.yaml").is_file(), word
            continue
        out.append(f"{key}={value.split(',')[0]}")
    return out


def _compose(overrides: list[str]) -> None:
    from hydra import compose, initialize_config_module

    from torchrl_cdd.train import validate

    with initialize_config_module(config_module="torchrl_cdd.configs", version_base="1.3"):
        validate(compose(config_name="config", overrides=overrides))


def test_the_readme_has_the_two_set_up_commands() -> None:
    assert "make train" in COMMANDS and "make test" in COMMANDS
    assert len(COMMANDS) >= 10  # the extraction finds the README's commands at all


@pytest.mark.parametrize("command", COMMANDS)
def test_each_readme_command_is_valid(command: str) -> None:
    words = shlex.split(command)
    program, args = words[0], words[1:]
    if program == "make":
        target = args[0]
        assert target in MAKE_TARGETS, f"{command}: the Makefile has no target {target!r}"
        for arg in args[1:]:
            name, _, value = arg.partition("=")
            assert name in {"ARGS", "TORCH_INDEX", "PYTHON_BASE"}, f"{command}: unknown make variable {name}"
            if name == "ARGS" and target in {"train", "smoke"}:
                preset = ["preset=smoke"] if target == "smoke" else []
                _compose(preset + _overrides(shlex.split(value)))
        return
    if program.endswith("tensorboard"):
        assert importlib.util.find_spec("tensorboard") is not None
        return
    assert program in {"python", ".venv/bin/python"}, command
    if args[0] == "-m":
        module, rest = args[1], args[2:]
        assert importlib.util.find_spec(module) is not None, f"{command}: no module {module}"
        if module == "torchrl_cdd.train":
            _compose(_overrides(rest))
        elif module == "torchrl_cdd.play":
            from torchrl_cdd.language import Goal
            from torchrl_cdd.play import _parser

            parsed = _parser().parse_args(rest)
            if parsed.command is not None:
                Goal.parse(parsed.command)  # a phrase of the vocabulary
        return
    assert (ROOT / args[0]).is_file(), f"{command}: no file {args[0]}"
