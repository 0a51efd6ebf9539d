"""Train the curiosity-driven developmental agent of Tinker, Doya & Tani: the repository's training script.

A thin caller of :mod:`torchrl_cdd.train` (the same command as ``python -m torchrl_cdd.train`` and the
``cdd-train`` console script, with the same Hydra overrides; the configs live in ``torchrl_cdd/configs``)::

    python examples/train_cdd.py                          # Experiment 1, all curiosity (the paper's default)
    python examples/train_cdd.py preset=exp1_no_curiosity seed=3
    python examples/train_cdd.py preset=fast seed=1 threads=1
    python examples/train_cdd.py preset=smoke

Runs land in ``outputs/<experiment>/seed<seed>/``; running the same command again resumes. See
``docs/reproducing.rst`` for every experiment of the paper.
"""

from __future__ import annotations

from torchrl_cdd.train import ConfigError, main, run, validate

__all__ = ["ConfigError", "validate", "main"]

if __name__ == "__main__":
    run()
