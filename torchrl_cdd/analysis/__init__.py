"""Analyses of training runs: success curves, the U-shape score and Welch test, command-latent PCA, and figures.

* :mod:`~torchrl_cdd.analysis.curves` - ``episodes.csv`` loading and rolling success curves (per verb, learned
  vs unlearned, exception goals; median and 99% band across robots; the combined curve). reference_code.rst §4.8.
* :mod:`~torchrl_cdd.analysis.u_shape` - the U-shape score and the one-tailed Welch t-test. reference_code.rst §5.1.
* :mod:`~torchrl_cdd.analysis.pca` - PCA of the command latents and the TensorBoard embedding. reference_code.rst §5.2.
* :mod:`~torchrl_cdd.analysis.paired` - two presets compared over seeds, the seed as the unit (paired t and exact
  sign-flip tests; H1, curiosity against none).
* :mod:`~torchrl_cdd.analysis.verbs` - success by verb at the end of each run (the per-verb table).
* :mod:`~torchrl_cdd.analysis.figures` - the paper's figures, headless (PNG / SVG).
* :mod:`~torchrl_cdd.analysis.cli` - ``python -m torchrl_cdd.analysis figures | u-shape | pca | planning``.

They need the ``analysis`` extra (scipy, scikit-learn, matplotlib: ``pip install -e ".[analysis]"`` in a clone,
``pip install "<wheel>[analysis]"`` from a built wheel); without it, importing this package raises one
``ModuleNotFoundError`` that says so.
"""

import torchrl_cdd.analysis._extra  # noqa: F401  (first: checks that the analysis extra is installed)
from torchrl_cdd.analysis.curves import (
    EPISODE_COLUMNS,
    PHASES,
    Band,
    ConditionCurves,
    Episodes,
    Run,
    SuccessCurves,
    combine_train_test,
    condition_curves,
    epoch_axis,
    exception_curves,
    find_runs,
    load_conditions,
    load_run,
    load_runs,
    quantile_band,
    read_episodes,
    rolling_success,
    success_curves,
    write_episodes,
)
from torchrl_cdd.analysis.figures import (
    imagined_vision_error,
    load_planning_arrays,
    plot_command_pca,
    plot_condition_comparison,
    plot_exception_curves,
    plot_learned_vs_unlearned,
    plot_mental_planning,
    plot_success_curves,
    plot_u_scores,
    save_figure,
    save_planning_arrays,
)
from torchrl_cdd.analysis.pca import (
    ATTRIBUTE_PAIRS,
    ATTRIBUTES,
    CommandLatentPCA,
    CommandLatents,
    command_latent_pca,
    write_embedding,
)
from torchrl_cdd.analysis.u_shape import UShapeResult, WelchResult, smooth_and_normalise, u_shape_score, welch_test

__all__ = [
    "EPISODE_COLUMNS",
    "PHASES",
    "Band",
    "ConditionCurves",
    "Episodes",
    "Run",
    "SuccessCurves",
    "combine_train_test",
    "condition_curves",
    "epoch_axis",
    "exception_curves",
    "find_runs",
    "load_conditions",
    "load_run",
    "load_runs",
    "quantile_band",
    "read_episodes",
    "rolling_success",
    "success_curves",
    "write_episodes",
    "imagined_vision_error",
    "load_planning_arrays",
    "plot_command_pca",
    "plot_condition_comparison",
    "plot_exception_curves",
    "plot_learned_vs_unlearned",
    "plot_mental_planning",
    "plot_success_curves",
    "plot_u_scores",
    "save_figure",
    "save_planning_arrays",
    "ATTRIBUTE_PAIRS",
    "ATTRIBUTES",
    "CommandLatentPCA",
    "CommandLatents",
    "command_latent_pca",
    "write_embedding",
    "UShapeResult",
    "WelchResult",
    "smooth_and_normalise",
    "u_shape_score",
    "welch_test",
]
