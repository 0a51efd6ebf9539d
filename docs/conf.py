"""Sphinx configuration for torchrl-cdd."""

from __future__ import annotations

import os
import sys

from sphinx.application import Sphinx

sys.path.insert(0, os.path.abspath(".."))

project = "torchrl-cdd"
author = "torchrl-cdd developers"
release = "0.1.0"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.mathjax",
    # MathJax 3 copied into the build (_static/mathjax), so formulas render offline
    "sphinx-mathjax-offline",
]

# Links to torch, tensordict, TorchRL and gymnasium need their inventories (objects.inv) from the web at build time;
# ``CDD_INTERSPHINX=1 make docs`` turns them on where the web is reachable. Off by default, so that an offline
# build passes with -W (a failed inventory download is a warning).
if os.environ.get("CDD_INTERSPHINX") == "1":
    extensions.append("sphinx.ext.intersphinx")
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "torch": ("https://docs.pytorch.org/docs/stable", None),
        "tensordict": ("https://docs.pytorch.org/tensordict/stable", None),
        "torchrl": ("https://docs.pytorch.org/rl/stable", None),
        "gymnasium": ("https://gymnasium.farama.org", None),
    }
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "description"
napoleon_google_docstring = True
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_static_path = ["_static"]


def _write_tag_table(app: Sphinx) -> None:
    """docs/_generated/tag_table.inc: the tag table of training.rst, "Dashboards", from the package's own list
    (:data:`torchrl_cdd.trainers.tags.TAGS`, whose descriptions the dashboard's charts carry too)."""
    import re
    from pathlib import Path

    from torchrl_cdd.trainers.tags import TAGS

    lines = [".. list-table::", "   :header-rows: 1", "   :widths: 40 60", "", "   * - Tag", "     - What"]
    for tag, text in TAGS:
        lines += [f"   * - ``{tag}``", "     - " + re.sub(r"`([^`]+)`", r"``\1``", text)]
    out = Path(__file__).parent / "_generated" / "tag_table.inc"
    out.parent.mkdir(exist_ok=True)
    text = "\n".join(lines) + "\n"
    if not out.exists() or out.read_text() != text:
        out.write_text(text)


def setup(app: Sphinx) -> None:
    app.connect("builder-inited", _write_tag_table)
