"""Curiosity in your own TorchRL agent: KL curiosity + TorchRL's stock SACLoss on MountainCarContinuous-v0.

This script shows that :mod:`torchrl_cdd.losses.curiosity` is reusable outside the CDD agent. It brings its own
small world model, a one-latent Gaussian transition model trained by its own ELBO, and plugs the curiosity into
TorchRL's *stock* :class:`~torchrl.objectives.SACLoss` with one line, ``loss.set_keys(reward="total_reward")``.

* World model: prior p(z | o_t, a_t), posterior q(z | o_t, a_t, o_{t+1}), decoder p(o_{t+1} | z) (Gaussian, fixed
  σ). z has to carry o_{t+1}; where the prior already predicts it, q ≈ p and the KL is small, where the transition
  is new the KL is large. The information gain D_KL[q || p] is the paper's curiosity (Eq. 3-4).
* Curiosity: :class:`~torchrl_cdd.losses.KLCuriosityTransform` on the replay buffer. On every ``rb.sample()`` it
  runs the *current* world model on the batch and writes ``("next", "intrinsic_reward")`` = η·clamp(KL, 0, 1) and
  ``("next", "total_reward")`` = reward + intrinsic reward. The loss reads the latter.
* Baseline: the very same pipeline with η = 0 (so the random streams, budget and seed are the same).

It prints how much of the position × velocity plane each agent visited (fraction of grid cells), the highest
position reached and how often the goal (position ≥ 0.45) was reached, over the same number of env steps.

Run::

    python examples/curiosity_in_your_agent.py --steps 5000 --seeds 0 1

Measured with that command (2-core CPU): visited 34.7 % / 35.0 % (seed 0, without / with curiosity) and
21.3 % / 22.2 % (seed 1) of the 20 x 20 grid; max position +0.057 / +0.053 and -0.126 / -0.128; goal never
reached. At this budget the curiosity makes no measurable difference on MountainCar (docs: "Curiosity in your own
TorchRL agent", section 6, has the variants tried and why).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence

os.environ.setdefault("RL_WARNINGS", "0")

import torch  # noqa: E402
from tensordict import TensorDictBase  # noqa: E402
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictModuleBase  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer  # noqa: E402
from torchrl.envs import GymEnv, ObservationNorm, TransformedEnv  # noqa: E402
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator  # noqa: E402
from torchrl.objectives import SACLoss, SoftUpdate  # noqa: E402

from torchrl_cdd.losses import KLCuriosityTransform, gaussian_kl  # noqa: E402

ENV_NAME = "MountainCarContinuous-v0"
#: MountainCar's state box (gymnasium): position in [-1.2, 0.6], velocity in [-0.07, 0.07]; goal at 0.45.
POSITION_RANGE = (-1.2, 0.6)
VELOCITY_RANGE = (-0.07, 0.07)
GOAL_POSITION = 0.45
OBS = "observation_normalized"


# ============================================================================================ world model
class GaussianTransitionModel(TensorDictModuleBase):
    """A one-latent state-space model over (o_t, a_t, o_{t+1}): prior, posterior and decoder, all small MLPs.

    Writes ``("next", "prior", "state", "loc" | "scale")``, ``("next", "posterior", "state", "loc" | "scale")``
    (the keys ``KLCuriosity(source="gaussian")`` reads by default for modality ``"state"``), the posterior sample
    ``("next", "latent", "state")`` and the reconstruction ``("next", "prediction", "state")``.
    """

    def __init__(self, obs_dim: int = 2, action_dim: int = 1, latent_dim: int = 4, width: int = 64) -> None:
        super().__init__()
        self.latent_dim = latent_dim
        self.prior = MLP(in_features=obs_dim + action_dim, out_features=2 * latent_dim, num_cells=[width, width])
        self.posterior = MLP(
            in_features=2 * obs_dim + action_dim, out_features=2 * latent_dim, num_cells=[width, width]
        )
        self.decoder = MLP(in_features=latent_dim, out_features=obs_dim, num_cells=[width, width])
        self.in_keys = [OBS, "action", ("next", OBS)]
        self.out_keys = [
            ("next", kind, "state", param) for kind in ("prior", "posterior") for param in ("loc", "scale")
        ] + [("next", "latent", "state"), ("next", "prediction", "state")]

    @staticmethod
    def _gaussian(params: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, raw_scale = params.chunk(2, dim=-1)
        return loc, nn.functional.softplus(raw_scale) + 1e-3

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, action, next_obs = (tensordict.get(k) for k in self.in_keys)
        p_loc, p_scale = self._gaussian(self.prior(torch.cat([obs, action], -1)))
        q_loc, q_scale = self._gaussian(self.posterior(torch.cat([obs, action, next_obs], -1)))
        z = q_loc + q_scale * torch.randn_like(q_scale)
        for (kind, param), value in zip(
            [("prior", "loc"), ("prior", "scale"), ("posterior", "loc"), ("posterior", "scale")],
            (p_loc, p_scale, q_loc, q_scale),
            strict=True,
        ):
            tensordict.set(("next", kind, "state", param), value)
        tensordict.set(("next", "latent", "state"), z)
        tensordict.set(("next", "prediction", "state"), self.decoder(z))
        return tensordict


def elbo_loss(world_model: GaussianTransitionModel, batch: TensorDictBase, decoder_std: float = 0.05) -> torch.Tensor:
    """−ELBO per transition: Gaussian NLL of o_{t+1} (fixed σ) + KL(q || p), both summed over dimensions."""
    td = world_model(batch.select(*world_model.in_keys).clone(False))
    target = batch.get(("next", OBS))
    nll = (td.get(("next", "prediction", "state")) - target).pow(2).sum(-1) / (2 * decoder_std**2)
    kl = world_model.latent_dim * gaussian_kl(
        td.get(("next", "posterior", "state", "loc")),
        td.get(("next", "posterior", "state", "scale")),
        td.get(("next", "prior", "state", "loc")),
        td.get(("next", "prior", "state", "scale")),
    ).squeeze(-1)
    return (nll + kl).mean()


# ======================================================================================== agent pieces
def make_env(seed: int) -> TransformedEnv:
    """MountainCarContinuous with the observation rescaled to about [-1, 1] (the raw one is kept for the metrics)."""
    loc = torch.tensor([sum(POSITION_RANGE) / 2, 0.0])
    scale = torch.tensor([(POSITION_RANGE[1] - POSITION_RANGE[0]) / 2, VELOCITY_RANGE[1]])
    env = TransformedEnv(
        GymEnv(ENV_NAME),
        ObservationNorm(loc=loc, scale=scale, in_keys=["observation"], out_keys=[OBS], standard_normal=True),
    )
    env.set_seed(seed)
    return env


def make_actor_critic(env: TransformedEnv, width: int = 64) -> tuple[ProbabilisticActor, ValueOperator]:
    action_dim = env.action_spec.shape[-1]
    actor = ProbabilisticActor(
        TensorDictModule(
            nn.Sequential(
                MLP(in_features=2, out_features=2 * action_dim, num_cells=[width, width]), NormalParamExtractor()
            ),
            in_keys=[OBS],
            out_keys=["loc", "scale"],
        ),
        in_keys=["loc", "scale"],
        spec=env.action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
    )
    critic = ValueOperator(
        MLP(in_features=2 + action_dim, out_features=1, num_cells=[width, width]), in_keys=[OBS, "action"]
    )
    return actor, critic


# ============================================================================================= metrics
def exploration(observations: torch.Tensor, grid: int = 20) -> dict[str, float]:
    """Visited fraction of a ``grid`` × ``grid`` position × velocity plane, and the highest position reached."""
    position, velocity = observations[:, 0], observations[:, 1]
    pos_bin = (
        ((position - POSITION_RANGE[0]) / (POSITION_RANGE[1] - POSITION_RANGE[0]) * grid).long().clamp(0, grid - 1)
    )
    vel_bin = (
        ((velocity - VELOCITY_RANGE[0]) / (VELOCITY_RANGE[1] - VELOCITY_RANGE[0]) * grid).long().clamp(0, grid - 1)
    )
    visited = torch.zeros(grid, grid, dtype=torch.bool)
    visited[pos_bin, vel_bin] = True
    return {"visited_fraction": visited.float().mean().item(), "max_position": position.max().item()}


# ============================================================================================ training
def run(
    *,
    eta: float,
    steps: int,
    seed: int,
    frames_per_batch: int = 50,
    init_random_frames: int = 500,
    batch_size: int = 256,
    grid: int = 20,
    alpha_init: float = 1.0,
    gamma: float = 0.99,
    world_model_lr: float = 1e-3,
) -> dict[str, float]:
    """Train SAC (+ curiosity if ``eta > 0``) for ``steps`` env steps; return the exploration figures."""
    torch.manual_seed(seed)
    env = make_env(seed)
    actor, critic = make_actor_critic(env)
    world_model = GaussianTransitionModel()

    # TorchRL's stock SAC loss; the only change for curiosity is the reward key it reads.
    loss = SACLoss(actor, critic, loss_function="l2", alpha_init=alpha_init)
    loss.make_value_estimator(gamma=gamma)
    loss.set_keys(reward="total_reward")
    target_updater = SoftUpdate(loss, tau=0.005)

    curiosity = KLCuriosityTransform({"state": eta}, world_model=world_model, source="gaussian")
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(steps), batch_size=batch_size)
    buffer.append_transform(curiosity)

    sac_optimiser = torch.optim.Adam(loss.parameters(), lr=3e-4)
    world_model_optimiser = torch.optim.Adam(world_model.parameters(), lr=world_model_lr)
    collector = Collector(
        env,
        actor,
        frames_per_batch=frames_per_batch,
        total_frames=steps,
        init_random_frames=init_random_frames,
        auto_register_policy_transforms=False,
    )
    collector.set_seed(seed)

    observations, goals, bonus = [], 0, []
    for data in collector:
        data = data.reshape(-1)
        observations.append(data["next", "observation"])
        goals += int(data["next", "terminated"].sum())
        buffer.extend(data)
        if len(buffer) < init_random_frames:
            continue
        for _ in range(data.numel()):
            batch = buffer.sample()  # the curiosity transform has just written ("next", "total_reward")
            bonus.append(batch["next", "intrinsic_reward"].mean())
            world_model_optimiser.zero_grad()
            elbo_loss(world_model, batch).backward()
            world_model_optimiser.step()
            losses = loss(batch)
            sac_optimiser.zero_grad()
            (losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]).backward()
            sac_optimiser.step()
            target_updater.step()
        collector.update_policy_weights_()
    collector.shutdown()
    figures = exploration(torch.cat(observations), grid=grid)
    figures["goal_reached"] = goals
    figures["mean_intrinsic_reward"] = torch.stack(bonus).mean().item() if bonus else 0.0
    return figures


def main(argv: Sequence[str] | None = None) -> dict[str, list[dict[str, float]]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="env steps per run (same budget for both agents)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="one run per seed and agent")
    parser.add_argument("--eta", type=float, default=1.0, help="curiosity weight of the curious agent")
    parser.add_argument("--init-random-frames", type=int, default=500, help="uniform-random warm-up steps")
    parser.add_argument("--frames-per-batch", type=int, default=50, help="env steps per collector batch")
    parser.add_argument("--batch-size", type=int, default=256, help="replay sample size per update")
    parser.add_argument("--alpha-init", type=float, default=1.0, help="SAC's initial entropy temperature (learned)")
    parser.add_argument("--gamma", type=float, default=0.99, help="discount of the SAC value target")
    parser.add_argument("--world-model-lr", type=float, default=1e-3, help="Adam learning rate of the world model")
    parser.add_argument("--grid", type=int, default=20, help="cells per axis of the position x velocity grid")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.init_random_frames > args.steps:
        parser.error("--init-random-frames must not exceed --steps")

    results: dict[str, list[dict[str, float]]] = {"without curiosity": [], "with curiosity": []}
    for seed in args.seeds:
        for name, eta in (("without curiosity", 0.0), ("with curiosity", args.eta)):
            start = time.perf_counter()
            figures = run(
                eta=eta,
                steps=args.steps,
                seed=seed,
                frames_per_batch=args.frames_per_batch,
                init_random_frames=args.init_random_frames,
                batch_size=args.batch_size,
                grid=args.grid,
                alpha_init=args.alpha_init,
                gamma=args.gamma,
                world_model_lr=args.world_model_lr,
            )
            figures["seconds"] = time.perf_counter() - start
            results[name].append(figures)
            print(
                f"seed {seed} {name:>17} (eta={eta:g}): visited {100 * figures['visited_fraction']:5.1f}% of the "
                f"{args.grid}x{args.grid} position x velocity grid, max position {figures['max_position']:+.3f}, "
                f"goal reached {figures['goal_reached']}x, mean intrinsic reward {figures['mean_intrinsic_reward']:.3f}"
                f" ({figures['seconds']:.0f} s)",
                flush=True,
            )
    print(f"\n{ENV_NAME}, {args.steps} steps per run, seeds {args.seeds}:")
    for name, runs in results.items():
        visited = sum(r["visited_fraction"] for r in runs) / len(runs)
        max_pos = sum(r["max_position"] for r in runs) / len(runs)
        goals = sum(r["goal_reached"] for r in runs)
        print(f"  {name:>17}: mean visited {100 * visited:5.1f}%, mean max position {max_pos:+.3f}, goals {goals}")
    return results


if __name__ == "__main__":
    main()
