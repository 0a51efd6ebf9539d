"""``python -m torchrl_cdd.analysis``: see :mod:`torchrl_cdd.analysis.cli`."""

from torchrl_cdd.analysis.cli import main

raise SystemExit(main())
