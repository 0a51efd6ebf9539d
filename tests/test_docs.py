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
    """The first column of the tag table in docs/training.rst, each ``<name>`` a placeholder for one path part."""
    text = (ROOT / "docs" / "training.rst").read_text()
    table = text[text.index(".. list-table::", text.index("Dashboards")) :]
    table = table[: table.index("Besides the scalars")]
    names = re.findall(r"^   \* - ``([^`]+)``", table, flags=re.MULTILINE)
    assert names, "no tag table found in docs/training.rst"
    return {
        n: re.compile("^" + re.sub(r"<[a-z]+>", "[^/]+", re.escape(n).replace(r"\<", "<").replace(r"\>", ">")) + "$")
        for n in names
    }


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
