"""The scalar tags a training run writes and what each one means: the dashboard's chart descriptions
(:class:`~torchrl_cdd.trainers.tensorboard.ResumableTensorboardLogger` writes each with its tag's first value) and
the tag table of docs/training.rst, "Dashboards" (drawn from :data:`TAGS` when the docs are built).

A tag is a ``/``-separated path; in :data:`TAGS` a ``<name>`` part stands for one path part (``<modality>`` is
``vision``, ``touch``, ``proprioception``, ``command`` or ``feedback``; ``<verb>`` a verb of the run's vocabulary
with ``_`` for spaces; ``<mode>`` ``deterministic`` or ``stochastic``; ``<split>`` ``learned`` or ``unlearned``).
The descriptions are Markdown (TensorBoard renders them so), code in single backquotes.
"""

from __future__ import annotations

import re
from functools import cache

__all__ = ["TAGS", "tag_description", "tag_pattern"]

#: ``(tag, description)`` for every scalar tag a run can write, in the docs' order.
TAGS: tuple[tuple[str, str], ...] = (
    ("train/success", "rolling success rate of all training episodes (window `eval.rolling_window`)"),
    ("train/learned", "rolling success rate of the training episodes on learned goals (window `eval.rolling_window`)"),
    ("train/learned/<verb>", "rolling success rate of the training episodes on learned goals of one verb"),
    ("train/exception", "rolling success rate of the training episodes on the exception goals (Experiment 3 only)"),
    ("eval/unlearned", "rolling success of the periodic generalisation test on unlearned goals"),
    ("eval/unlearned/<verb>", "rolling success of the generalisation test on unlearned goals of one verb"),
    ("eval/sweep_<mode>/<split>", "success of the last full sweep (logged once per sweep, at the log flush after it)"),
    ("eval/sweep_<mode>/<split>/<verb>", "success of the last full sweep on the goals of one verb"),
    (
        "curiosity/<modality>",
        "the intrinsic reward's term η_m·clamp(KL_m) (paper Eq. 3) of each modality whose η_m is not 0, batch "
        "mean (the command voice's η is 0 in every condition, paper Table S9, so it has no chart)",
    ),
    ("train/intrinsic_reward", "the intrinsic reward per valid step: the sum of the `curiosity/<modality>` terms"),
    ("train/kl_<modality>", "the KL of each modality's latent, before the β weight"),
    ("train/nll_<modality>", "the negative log-likelihood of each modality, before the υ weight"),
    ("train/free_energy", "the world model's loss, Σ_m β_m·KL_m + υ_m·NLL_m (paper Eq. 1)"),
    (
        "loss/complexity_<modality>",
        "β_m·KL_m, the free energy's complexity term per modality, as the optimiser saw it: logged only with "
        "the reference's padding dilution (`fidelity=reference`), which divides it by the batch's padded "
        "frames too; with `fidelity=improved` it is `train/kl_<modality>` times β_m (paper Table S9), so it "
        "has no chart",
    ),
    (
        "loss/accuracy_<modality>",
        "υ_m·NLL_m, the free energy's accuracy term per modality, as the optimiser saw it: logged only with "
        "the reference's padding dilution, as `loss/complexity_<modality>` is",
    ),
    ("loss/qvalue", "the critics' loss"),
    ("loss/actor", "the actor's loss"),
    ("loss/alpha", "the entropy temperature's loss"),
    ("train/alpha", "α, the entropy temperature: the weight of the policy's entropy in the reward"),
    ("train/alpha_log_prob", "the mean log π that α's loss saw"),
    ("train/entropy", "the mean entropy −log π of the policy's actions"),
    ("train/q_value", "the mean min-Q of the policy's actions"),
    (
        "train/q_action_spread",
        "the critics' spread over actions: at each valid step of the batch's first four episodes, the "
        "standard deviation of min-Q over the 16 actions whose components are ±0.5, averaged (near 0: the "
        "critics cannot tell the actor which way to move)",
    ),
    (
        "train/extrinsic_reward",
        "the batch's reward per valid step (the wins, hindsight's relabelled ones included), beside "
        "`train/intrinsic_reward`",
    ),
    (
        "train/batch_wins",
        "the fraction of the batch's episodes that end in a win: the replay's contents as the update sees them",
    ),
    ("time/epoch_s", "seconds per epoch (wall time), over the epochs since the previous flush"),
    ("time/steps_per_s", "training environment steps per second of wall time, updates included"),
    ("time/collect_s", "seconds per epoch collecting the training episode (environment and acting policy)"),
    ("time/replay_s", "seconds per epoch storing the episode and sampling the batch"),
    ("time/update_s", "seconds per epoch in the update (world model, curiosity, SAC, optimisers)"),
    (
        "time/evaluation_s",
        "seconds per epoch in evaluation (generalisation tests, sweeps, the behaviour video), averaged over "
        "the epochs since the last flush",
    ),
    ("time/logging_s", "seconds per epoch recording episodes and writing logs"),
    ("time/checkpoint_s", "seconds per epoch writing checkpoints"),
)


def tag_pattern(tag: str) -> re.Pattern[str]:
    """The regular expression of a :data:`TAGS` entry: each ``<name>`` part matches one path part."""
    parts = re.split(r"(<[a-z]+>)", tag)
    return re.compile("^" + "".join("[^/]+" if re.fullmatch(r"<[a-z]+>", p) else re.escape(p) for p in parts) + "$")


@cache
def tag_description(tag: str) -> str | None:
    """The description of a written tag (the first :data:`TAGS` entry it matches), or None for a tag not there."""
    return next((text for name, text in TAGS if tag_pattern(name).match(tag)), None)
