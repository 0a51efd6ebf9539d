"""Sphinx configuration for torchrl-cdd."""

from __future__ import annotations

import os
import sys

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
