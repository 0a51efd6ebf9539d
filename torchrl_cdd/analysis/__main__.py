"""``python -m torchrl_cdd.analysis``: see :mod:`torchrl_cdd.analysis.cli` (without the ``analysis`` extra it stops
with one line saying what to install: :mod:`torchrl_cdd.analysis._extra`)."""

from torchrl_cdd.analysis.cli import main

raise SystemExit(main())
