"""Why does (or doesn't) the actor move? Probe a learning-check run's last checkpoint.

On one replay batch of 32 episodes sampled from the checkpoint's replay buffer, with the checkpoint's networks:

* the critics' min-Q on the winning transitions against the other valid ones;
* how much Q varies over 64 uniformly random actions in the same state (the signal the actor can follow);
* the norms of the gradients of Q and of α·log π on the actor's parameters, for reparameterised actions
  a ~ π(· | h_t) (the two terms of the actor loss, reference_code.rst §4.5), and the cosine between them (positive: they
  pull against each other in the loss α·log π − Q);
* what the robot did in the replay's episodes (the last 256 training episodes): the fraction of steps on which a
  touch sensor fired, and of steps whose feedback voice names each verb in progress (reference_code.rst §1.11) or is
  silent, and the fraction of episodes on which the *goal* object was touched.

The run directory is copied first, so the probe never writes to it. Pass the settings the run was trained with:

    python benchmarks/learning_probe.py outputs/lc_paper --verbs "be near"
    python benchmarks/learning_probe.py outputs/lc_alpha --verbs "be near" --alpha-init 0.02
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import torch
from _cli import nonnegative_int
from learning_check import learning_check_vocabulary
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives.sac import compute_rsample_log_prob

from torchrl_cdd import keys
from torchrl_cdd.language import SILENCE, VERB_TOKEN_OFFSET, VERBS
from torchrl_cdd.trainers import CDDTrainingRun


def _norm(grads: tuple[torch.Tensor | None, ...]) -> float:
    return float(torch.sqrt(sum((g**2).sum() for g in grads if g is not None)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a learning-check run directory (with checkpoints/last.pt)")
    parser.add_argument("--verbs", nargs="+", default=None)
    parser.add_argument("--alpha-init", type=float, default=None)
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="the run's seed")
    parser.add_argument("--curiosity", choices=("all", "sensory_motor", "none"), default="all")
    parser.add_argument("--states", type=nonnegative_int, default=200, help="states probed for the action spread")
    args = parser.parse_args()
    checkpoint = args.run / "checkpoints" / "last.pt"
    if not checkpoint.exists():
        parser.error(f"no checkpoint at {str(checkpoint)!r}")
    torch.set_num_threads(1)

    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(args.run / "checkpoints", Path(tmp) / "checkpoints")
        run = CDDTrainingRun(
            tmp,
            epochs=10**9,
            seed=args.seed,
            vocabulary=learning_check_vocabulary(args.verbs),
            alpha_init=args.alpha_init,
            curiosity=args.curiosity,
            sweep_every=0,
            strip_every=0,
            progress_bar=False,
            logger=None,
        )
        torch.manual_seed(0)
        loss = run.losses.sac
        batch = run.replay.sample()
        with torch.no_grad():
            run.losses.free_energy(batch)
        mask = batch[keys.MASK]
        critic, critic_params = loss.qvalue_network, loss.qvalue_network_params

        def min_q(td):
            values = []
            for i in range(critic_params.shape[0]):
                with critic_params[i].to_module(critic):
                    values.append(critic(td.clone())["state_action_value"].squeeze(-1))
            return torch.stack(values).min(0)[0]

        with torch.no_grad():
            q = min_q(batch.select(keys.HIDDEN, keys.ACTION))
        win = (batch["next", keys.REWARD].squeeze(-1) > 0) & mask
        print(f"checkpoint epoch {run.counter.epoch}, alpha {float(loss.log_alpha.detach().exp()):.4f}")
        print(
            f"valid transitions {int(mask.sum())}, winning {int(win.sum())}; min-Q at the wins "
            f"{q[win].mean():.2f}, elsewhere {q[mask & ~win].mean():.2f}"
        )

        states = batch[mask][: args.states].select(keys.HIDDEN)
        with torch.no_grad():
            grid = states.expand(64, states.shape[0]).clone()
            grid[keys.ACTION] = torch.rand(64, states.shape[0], 4) * 2 - 1
            q_actions = min_q(grid)
        spread = (q_actions.max(0)[0] - q_actions.min(0)[0]).mean()
        print(f"Q over 64 random actions per state ({states.shape[0]} states): mean max-min {spread:.3f}")

        stored = run.replay[:]
        valid = stored[keys.MASK]
        touching = (stored["next", keys.TOUCH].amax(-1) > 0.01) & valid
        heard = stored["next", keys.FEEDBACK][..., 0][valid]
        profile = {"silence": float((heard == SILENCE).float().mean())}
        for i, verb in enumerate(VERBS):
            share = float((heard == VERB_TOKEN_OFFSET + i).float().mean())
            if share > 0:
                profile[verb] = share
        print(
            f"replay ({stored.shape[0]} episodes, {int(valid.sum())} steps): touching on "
            f"{float(touching.sum() / valid.sum()):.3f} of the steps, in {float(touching.any(-1).float().mean()):.3f} "
            "of the episodes; feedback heard: " + ", ".join(f"{k} {v:.3f}" for k, v in profile.items())
        )

        actor = loss.actor_network
        td = states.clone()
        with set_exploration_type(ExplorationType.RANDOM), loss.actor_network_params.to_module(actor):
            action, log_prob = compute_rsample_log_prob(actor.get_dist(td))
            td[keys.ACTION] = action
            q_policy = min_q(td)
            params = [p for p in actor.parameters() if p.requires_grad]
            grad_q = torch.autograd.grad(q_policy.mean(), params, retain_graph=True, allow_unused=True)
            grad_h = torch.autograd.grad((loss._alpha * log_prob).mean(), params, allow_unused=True)
        dot = sum(float((a * b).sum()) for a, b in zip(grad_q, grad_h, strict=True) if a is not None and b is not None)
        nq, nh = _norm(grad_q), _norm(grad_h)
        print(
            f"actor-parameter gradients: |grad Q| {nq:.3f}, |grad alpha*log pi| {nh:.3f} (ratio {nq / nh:.2f}), "
            f"cosine {dot / (nq * nh):.2f}; policy entropy {float(-log_prob.detach().mean()):.2f}"
        )


if __name__ == "__main__":
    main()
