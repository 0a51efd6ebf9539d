"""Hindsight from the feedback voice: replay an episode as if it had been commanded what the robot did.

The feedback voice names, at every step, the action in progress on an object (paper "Definitions of actions";
:func:`~torchrl_cdd.envs.rules.feedback_goal`). A verb is *completed* once it has been in progress for its duration
(:attr:`~torchrl_cdd.envs.rules.RuleThresholds.durations`: watch 6 steps, be near 5, the others 3), and the win
test passes for the object whose one completed verb is the goal's (:func:`~torchrl_cdd.envs.rules.judge`). So an
episode whose feedback names the same phrase g for that many consecutive steps is an episode that would have been
won at that step had the command been g.

:class:`FeedbackHindsight` is a TorchRL :class:`~torchrl.envs.transforms.Transform` for the episode replay
(``replay.append_transform``): it relabels each sampled episode that did not win but whose feedback completed a
*learned* goal (the vocabulary's training split; an unlearned goal is never relabelled to, so the generalisation
test stays a test of what was never rewarded), with probability ``probability``:

* the command voice (``command`` and ``("next", "command")``) becomes g at every step;
* the episode ends at the completing step k: the reward there is the win reward 10·0.99^(k-1)
  (reference_code.rst §1.12, :func:`~torchrl_cdd.envs.rules.win_reward`), ``done``, ``terminated`` and ``success``
  are set, and the steps after it become padding (zeros, mask False), as for an episode that ended there.

Everything else (vision, touch, proprioception, feedback, actions) is what the robot saw and did: without
exceptions none of it depends on the command, so the relabelled episode is one the arena could have produced. With
an exception map the feedback is rewritten by the command (:func:`~torchrl_cdd.envs.rules.rewrite_feedback`), so
the transform refuses one.

TorchRL's :class:`~torchrl.data.HERReplayBuffer` relabels single transitions of a flat storage with achieved goal
*states*; the world model here needs whole episodes from h = 0, and the goal is a phrase whose completion ends the
episode early, so the relabelling is done per episode.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs.transforms import Transform

from torchrl_cdd import keys
from torchrl_cdd.envs.rules import RuleThresholds, win_reward
from torchrl_cdd.language import (
    COLOUR_TOKEN_OFFSET,
    COLOURS,
    SHAPE_TOKEN_OFFSET,
    SHAPES,
    VERB_TOKEN_OFFSET,
    VERBS,
    ExceptionMap,
    Vocabulary,
)

__all__ = ["FeedbackHindsight", "completed_feedback"]


def completed_feedback(
    feedback: torch.Tensor, mask: torch.Tensor, durations: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where the feedback voice completes a phrase: ``(completed, run)`` for ``[B, T, 3]`` feedback tokens.

    ``run[b, t]`` counts the consecutive valid steps up to t whose feedback is the same non-silent phrase, and
    ``completed[b, t]`` is true where that count has reached the duration of the phrase's verb (``durations``,
    indexed by verb index): the rules' counter for that object and verb is then at least its duration
    (:func:`~torchrl_cdd.envs.rules.update_durations`), and no other verb of the object is in progress.
    """
    if feedback.dim() != 3 or feedback.shape[-1] != 3:
        raise ValueError(f"feedback must be [B, T, 3] token ids, got shape {tuple(feedback.shape)}")
    speaking = (feedback[..., 0] >= VERB_TOKEN_OFFSET) & mask
    same = torch.zeros_like(speaking)
    same[:, 1:] = (feedback[:, 1:] == feedback[:, :-1]).all(-1) & speaking[:, 1:] & speaking[:, :-1]
    run = torch.zeros(speaking.shape, dtype=torch.long, device=feedback.device)
    run[:, 0] = speaking[:, 0].long()
    for t in range(1, speaking.shape[1]):
        run[:, t] = torch.where(same[:, t], run[:, t - 1] + 1, speaking[:, t].long())
    verb = (feedback[..., 0] - VERB_TOKEN_OFFSET).clamp(0, len(VERBS) - 1)
    return speaking & (run >= durations.to(feedback.device)[verb]), run


class FeedbackHindsight(Transform):
    """Relabel sampled episodes with the learned goal their feedback voice completed (module docstring).

    Args:
        vocabulary: the run's vocabulary; only its training goals are relabelled to.
        probability: the chance that an eligible episode (not won, with a completed learned goal other than its
            command) is relabelled, drawn per episode with torch's global generator (seeded by the run and saved
            in its checkpoints).
        exceptions: the run's exception map; a non-empty one is refused (its feedback depends on the command).
        thresholds: the verbs' durations (default: the paper's).

    Examples:
        >>> from torchrl_cdd.language import vocabulary
        >>> hindsight = FeedbackHindsight(vocabulary(3), probability=0.5)
        >>> hindsight.probability
        0.5
    """

    def __init__(
        self,
        vocabulary: Vocabulary,
        *,
        probability: float,
        exceptions: ExceptionMap | None = None,
        thresholds: RuleThresholds | None = None,
    ) -> None:
        if isinstance(probability, bool) or not isinstance(probability, (int, float)) or not 0 <= probability <= 1:
            raise ValueError(f"probability must be a number in [0, 1], got {probability!r}")
        if exceptions is not None and exceptions.goals:
            raise ValueError(
                f"hindsight relabelling needs a run without exceptions (got the exception map {exceptions.name!r}): "
                "there the feedback voice depends on the command"
            )
        super().__init__()
        self.probability = float(probability)
        thresholds = thresholds if thresholds is not None else RuleThresholds()
        self.register_buffer("durations", torch.tensor(thresholds.durations, dtype=torch.long))
        learned = torch.zeros(len(VERBS), len(COLOURS), len(SHAPES), dtype=torch.bool)
        for goal in vocabulary.goals("train"):
            learned[goal.verb, goal.colour, goal.shape] = True
        self.register_buffer("learned", learned)
        steps = torch.arange(64)
        self.register_buffer("win_rewards", torch.tensor([win_reward(int(k) + 1) for k in steps]))

    def relabel_targets(self, episodes: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """``(eligible, step)``: which ``[B, T]`` episodes could be relabelled, and the step of their first
        completed learned goal other than the command (0 where not eligible)."""
        feedback = episodes.get(("next", keys.FEEDBACK))
        mask = episodes.get(keys.MASK)
        completed, _ = completed_feedback(feedback, mask, self.durations)
        verb = (feedback[..., 0] - VERB_TOKEN_OFFSET).clamp(0, len(VERBS) - 1)
        colour = (feedback[..., 1] - COLOUR_TOKEN_OFFSET).clamp(0, len(COLOURS) - 1)
        shape = (feedback[..., 2] - SHAPE_TOKEN_OFFSET).clamp(0, len(SHAPES) - 1)
        other = (feedback != episodes.get(keys.COMMAND)).any(-1)
        target = completed & self.learned[verb, colour, shape] & other
        won = (episodes.get(("next", keys.SUCCESS)).squeeze(-1) & mask).any(-1)
        eligible = target.any(-1) & ~won
        step = torch.where(eligible, target.float().argmax(-1), torch.zeros_like(eligible, dtype=torch.long))
        return eligible, step

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The sampled ``[B, T]`` episodes, some relabelled (see the class docstring)."""
        if tensordict.batch_dims != 2:
            raise ValueError(f"FeedbackHindsight expects [B, T] episodes, got batch size {tuple(tensordict.shape)}")
        if self.probability == 0:
            return tensordict
        eligible, step = self.relabel_targets(tensordict)
        chosen = eligible & (torch.rand(eligible.shape, device=eligible.device) < self.probability)
        if not chosen.any():
            return tensordict
        return relabel_episodes(tensordict, chosen, step, self.win_rewards)


def relabel_episodes(
    episodes: TensorDictBase, chosen: torch.Tensor, step: torch.Tensor, win_rewards: torch.Tensor
) -> TensorDictBase:
    """``episodes`` with each chosen episode b ending at ``step[b]`` and commanded what its feedback said there."""
    steps = episodes.shape[1]
    t = torch.arange(steps, device=chosen.device)
    keep = ~chosen.unsqueeze(-1) | (t <= step.unsqueeze(-1))  # [B, T]: False on the chosen episodes' new padding
    at_end = chosen.unsqueeze(-1) & (t == step.unsqueeze(-1))
    phrase = episodes.get(("next", keys.FEEDBACK)).gather(1, step.view(-1, 1, 1).expand(-1, 1, 3))  # [B, 1, 3]

    def truncate(value: torch.Tensor) -> torch.Tensor:
        shape = keep.shape + (1,) * (value.dim() - 2)
        return torch.where(keep.view(shape), value, torch.zeros((), dtype=value.dtype, device=value.device))

    out = episodes.apply(truncate)
    command = torch.where(chosen.view(-1, 1, 1) & keep.unsqueeze(-1), phrase, out.get(keys.COMMAND))
    out.set(keys.COMMAND, command)
    out.set(("next", keys.COMMAND), command.clone())
    reward = out.get(("next", keys.REWARD))
    win = win_rewards.to(reward.device, reward.dtype)[step.clamp(max=win_rewards.numel() - 1)]
    out.set(("next", keys.REWARD), torch.where(at_end.unsqueeze(-1), win.view(-1, 1, 1).expand_as(reward), reward))
    for key in (keys.DONE, keys.TERMINATED, keys.SUCCESS):
        value = out.get(("next", key))
        out.set(("next", key), value | at_end.unsqueeze(-1))
    truncated = out.get(("next", keys.TRUNCATED), None)
    if truncated is not None:
        out.set(("next", keys.TRUNCATED), truncated & ~at_end.unsqueeze(-1))
    return out
