"""The documentation matches the code: Sphinx builds it with no warnings (``-W``; slow, about a minute, run by
``make test-all``), and the tag table of docs/training.rst is the set of tags a run writes."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_docs_build_without_warnings(tmp_path: Path) -> None:
    pytest.importorskip("sphinx", reason="the docs extra (pip install -e '.[docs]') is not installed")
    out = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(ROOT / "docs"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stderr[-4000:]


def _documented_tag_patterns() -> dict[str, re.Pattern[str]]:
    """The tags of the package's list (:data:`~torchrl_cdd.trainers.tags.TAGS`), which docs/training.rst includes
    as its tag table; each ``<name>`` a placeholder for one path part."""
    from torchrl_cdd.trainers.tags import TAGS, tag_pattern

    text = (ROOT / "docs" / "training.rst").read_text()
    assert ".. include:: _generated/tag_table.inc" in text[text.index("Dashboards") :]
    return {name: tag_pattern(name) for name, _ in TAGS}


def test_the_documented_tags_are_the_tags_a_run_writes(tmp_path: Path) -> None:
    """Every scalar tag of a short run (with a sweep and a generalisation test) is in the docs' table, and every row
    of the table but the Experiment 3 one is written."""
    import csv

    from test_training import SMALL

    from torchrl_cdd.trainers import CDDTrainingRun

    # test_training's small run, with a generalisation test and a sweep inside its 4 epochs
    run = CDDTrainingRun(tmp_path, epochs=4, seed=0, checkpoint_every=2, **{**SMALL, "test_every": 2, "sweep_every": 2})
    run.train()
    with (tmp_path / "scalars.csv").open() as f:
        written = {row["tag"] for row in csv.DictReader(f)}
    patterns = _documented_tag_patterns()
    undocumented = sorted(t for t in written if not any(p.match(t) for p in patterns.values()))
    assert not undocumented, f"tags written but not in docs/training.rst: {undocumented}"
    unwritten = sorted(n for n, p in patterns.items() if not any(p.match(t) for t in written))
    assert unwritten == ["train/exception"], f"documented tags no run wrote: {unwritten}"
    # each chart carries its tag's description (TensorBoard keeps a tag's first metadata)
    from tensorboard.backend.event_processing.plugin_event_accumulator import EventAccumulator

    from torchrl_cdd.trainers.tags import tag_description

    events = EventAccumulator(str(tmp_path / "tb"))
    events.Reload()
    described = {tag: events.SummaryMetadata(tag).summary_description for tag in written}
    assert all(described[tag] == tag_description(tag) for tag in written), described
    assert described["train/alpha"].startswith("α, the entropy temperature")
