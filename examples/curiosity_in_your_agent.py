"""Curiosity in your own TorchRL agent: KL curiosity + TorchRL's stock SACLoss on MountainCarContinuous-v0.

This script shows that :mod:`torchrl_cdd.losses.curiosity` is reusable outside the CDD agent. One pipeline (TorchRL's
``GymEnv``, ``Collector``, replay buffer, *stock* :class:`~torchrl.objectives.SACLoss` and ``SoftUpdate``) runs with
one of three exploration bonuses:

* ``sac``: none; the loss reads the task's ``reward``.
* ``kl``: the paper's curiosity (Eq. 3-4), the information gain D_KL[q || p] of a small one-latent world model
  (:class:`~torchrl_cdd.modules.GaussianTransitionModel`, trained by
  :class:`~torchrl_cdd.losses.TransitionELBOLoss`). :class:`~torchrl_cdd.losses.KLCuriosityTransform` sits on the
  replay buffer: on every ``rb.sample()`` it runs the *current* world model and writes
  ``("next", "total_reward")`` = reward + bonus, with the bonus normalised by its running standard deviation.
* ``kl_fourier``: the same curiosity, with the world model's prior fed random Fourier features of (o_t, a_t)
  (``GaussianTransitionModel(fourier_features=128)``). A smooth prior extrapolates MountainCar's smooth dynamics
  into states it has never seen, so the plain KL hardly rises there; this one does not extrapolate.
* ``kl_fourier_state``: the same, with the features computed from o_t alone and a_t appended as it is
  (``fourier_action=False``): the model then generalises across actions, so an action rarely taken in a familiar
  state is not novel. On MountainCar it flags new states far less online and does worse (docs: the tutorial).
* ``disagreement``: the same transform and reward keys fed by another novelty signal, the variance of an ensemble of
  five next-observation predictors (:class:`~torchrl_cdd.modules.TransitionEnsemble`, trained by
  :class:`~torchrl_cdd.losses.TransitionEnsembleLoss`): the members agree where transitions have been seen and
  disagree elsewhere, whether or not the dynamics are smooth.
* ``rnd``: TorchRL's own ``RNDTransform`` (in the environment) and ``RNDLoss``, with the same normalisation and
  coefficient.

The bonus agents' loss reads the sum with one line, ``loss.set_keys(reward="total_reward")``. Each run reports how
much of the position × velocity plane it visited, the highest position, and when it first reached the goal
(position >= 0.45, which ends the episode). ``benchmarks/curiosity_exploration.py`` runs it over seeds.

Run::

    python examples/curiosity_in_your_agent.py --agents sac kl --steps 5000 --seeds 0
"""

from __future__ import annotations

import argparse
import inspect
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence

os.environ.setdefault("RL_WARNINGS", "0")
os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")  # TorchRL's INFO lines (the replay's storage) off

import torch  # noqa: E402
from tensordict import TensorDictBase  # noqa: E402
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer  # noqa: E402
from torchrl.envs import GymEnv, InitTracker, ObservationNorm, TransformedEnv  # noqa: E402
from torchrl.envs.transforms import RNDTransform, Transform  # noqa: E402
from torchrl.modules import (  # noqa: E402
    MLP,
    OrnsteinUhlenbeckProcessModule,
    ProbabilisticActor,
    TanhNormal,
    ValueOperator,
)
from torchrl.objectives import SACLoss, SoftUpdate  # noqa: E402
from torchrl.objectives.rnd import RNDLoss  # noqa: E402

from torchrl_cdd.losses import (  # noqa: E402
    KLCuriosityTransform,
    TransitionELBOLoss,
    TransitionEnsembleLoss,
)
from torchrl_cdd.modules import GaussianTransitionModel, TransitionEnsemble  # noqa: E402

ENV_NAME = "MountainCarContinuous-v0"
#: MountainCar's state box (gymnasium): position in [-1.2, 0.6], velocity in [-0.07, 0.07]; goal at 0.45.
POSITION_RANGE = (-1.2, 0.6)
VELOCITY_RANGE = (-0.07, 0.07)
GOAL_POSITION = 0.45
OBS = "observation_normalized"
AGENTS = ("sac", "kl", "kl_fourier", "kl_fourier_state", "disagreement", "rnd")
#: The agents whose bonus comes from a world model through ``KLCuriosityTransform``.
WORLD_MODEL_AGENTS = ("kl", "kl_fourier", "kl_fourier_state", "disagreement")


# ======================================================================================== agent pieces
def make_env(seed: int, *transforms: Transform) -> TransformedEnv:
    """MountainCarContinuous with the observation rescaled to [-1, 1] (the raw one is kept for the metrics)."""
    loc = torch.tensor([sum(POSITION_RANGE) / 2, 0.0])
    scale = torch.tensor([(POSITION_RANGE[1] - POSITION_RANGE[0]) / 2, VELOCITY_RANGE[1]])
    env = TransformedEnv(
        GymEnv(ENV_NAME),
        ObservationNorm(loc=loc, scale=scale, in_keys=["observation"], out_keys=[OBS], standard_normal=True),
    )
    for transform in transforms:
        env.append_transform(transform)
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


def correlated_noise(env: TransformedEnv, std: float, steps: float) -> OrnsteinUhlenbeckProcessModule:
    """TorchRL's Ornstein-Uhlenbeck exploration noise, added to the policy's action while collecting.

    With ``dt = 1`` the noise is the AR(1) process n_{t+1} = (1 - θ) n_t + σ ε_t, θ = 1 / ``steps``; σ is chosen so
    that its stationary standard deviation is ``std`` (σ² = std² · (2θ - θ²)), and its correlation decays by e in
    ``steps`` env steps. It restarts from 0 at every episode's first step (the env's ``InitTracker``), is not
    annealed, and the noisy action is projected onto the action's bounds ([-1, 1]), as the module does.
    """
    if not std > 0 or not steps >= 1:
        raise ValueError(f"correlated noise needs std > 0 and steps >= 1, got std={std}, steps={steps}")
    theta = 1.0 / steps
    return OrnsteinUhlenbeckProcessModule(
        spec=env.action_spec,
        eps_init=1.0,
        eps_end=1.0,
        theta=theta,
        sigma=std * (2 * theta - theta**2) ** 0.5,
        dt=1.0,
    )


class AddBonus(Transform):
    """Replay-buffer transform: ``("next", "total_reward")`` = reward + ``coefficient`` · a stored bonus.

    ``RNDTransform`` writes its (normalised) bonus at collection time but no summed reward; this adds it.
    """

    def __init__(self, bonus_key: str = "intrinsic_reward", coefficient: float = 1.0) -> None:
        super().__init__(in_keys=[("next", bonus_key)], out_keys=[("next", "total_reward")])
        self.coefficient = coefficient

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        bonus = tensordict.get(self.in_keys[0])
        tensordict.set(self.out_keys[0], tensordict.get(("next", "reward")) + self.coefficient * bonus)
        return tensordict


# ============================================================================================= metrics
class Coverage:
    """The visited cells of a ``grid`` × ``grid`` position × velocity plane, accumulated over batches."""

    def __init__(self, grid: int = 20) -> None:
        self.grid = grid
        self.visited = torch.zeros(grid, grid, dtype=torch.bool)

    def _bins(self, values: torch.Tensor, low: float, high: float) -> torch.Tensor:
        return ((values - low) / (high - low) * self.grid).long().clamp(0, self.grid - 1)

    def update(self, observations: torch.Tensor) -> float:
        """Mark the cells of ``observations`` (``[N, 2]``, raw position and velocity); return the visited fraction."""
        self.visited[
            self._bins(observations[:, 0], *POSITION_RANGE), self._bins(observations[:, 1], *VELOCITY_RANGE)
        ] = True
        return self.fraction

    @property
    def fraction(self) -> float:
        return self.visited.float().mean().item()


# ============================================================================================ training
def check_settings(
    *,
    steps: int,
    init_random_frames: int,
    updates_per_step: float,
    gamma: float,
    normalize_decay: float,
    alpha_init: float,
    target_entropy: float | str,
    action_noise: float,
    noise_steps: float,
    coefficient: float,
) -> None:
    """Raise a ``ValueError`` that names the first setting of :func:`run` out of its range (NaN included)."""
    inf = float("inf")
    checks = (
        ("steps", steps, isinstance(steps, int) and steps > 0, "an int > 0"),
        (
            "init_random_frames",
            init_random_frames,
            isinstance(init_random_frames, int) and 0 < init_random_frames <= steps,
            "an int in [1, steps]",
        ),
        ("updates_per_step", updates_per_step, 0 < updates_per_step < inf, "a finite number > 0"),
        ("gamma", gamma, 0 < gamma <= 1, "in (0, 1]"),
        ("normalize_decay", normalize_decay, 0 < normalize_decay <= 1, "in (0, 1]"),
        ("alpha_init", alpha_init, 0 < alpha_init < inf, "a finite number > 0"),
        (
            "target_entropy",
            target_entropy,
            target_entropy == "auto" or (isinstance(target_entropy, float | int) and math.isfinite(target_entropy)),
            'a finite number or "auto"',
        ),
        ("action_noise", action_noise, 0 <= action_noise < inf, "a finite number >= 0 (0: none)"),
        ("noise_steps", noise_steps, 1 <= noise_steps < inf, "a finite number >= 1"),
        ("coefficient", coefficient, 0 <= coefficient < inf, "a finite number >= 0"),
    )
    for name, value, ok, expected in checks:
        if not ok:
            raise ValueError(f"{name} must be {expected}, got {value!r}")


def check_cli_settings(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """:func:`check_settings` on a CLI's parsed ``args`` (``target_entropy=None``: "auto"); a bad value exits
    through ``parser.error`` with the flag's name."""
    names = inspect.signature(check_settings).parameters
    settings = {name: getattr(args, name) for name in names}
    if settings["target_entropy"] is None:
        settings["target_entropy"] = "auto"
    try:
        check_settings(**settings)
    except ValueError as error:
        name, _, rest = str(error).partition(" ")
        parser.error(f"--{name.replace('_', '-')} {rest}")


def run(
    *,
    agent: str,
    steps: int,
    seed: int,
    coefficient: float = 1.0,
    normalize_decay: float = 1.0,
    frames_per_batch: int = 50,
    updates_per_step: float = 1.0,
    init_random_frames: int = 1000,
    batch_size: int = 256,
    grid: int = 20,
    alpha_init: float = 1.0,
    gamma: float = 0.99,
    target_entropy: float | str = "auto",
    action_noise: float = 0.0,
    noise_steps: float = 25.0,
    world_model_lr: float = 1e-3,
    record_every: int = 1000,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict:
    """Train SAC with ``agent``'s bonus (one of :data:`AGENTS`; ``"sac"``: none) for ``steps`` env steps.

    Returns the exploration record: visited fraction and max position (final and every ``record_every`` steps), the
    step of the first goal (``None`` if never), the number of goals, the mean raw and scaled bonus of the sampled
    batches, SAC's target entropy and its final temperature α; once updates have begun, each curve point also holds
    α and SAC's estimate of the policy's entropy (the mean of -log π over the last ``record_every`` steps' updates).
    ``alpha_init`` is SACLoss's initial temperature (TorchRL's default, 1). ``target_entropy`` is SACLoss's
    (``"auto"``: minus the action's dimension, i.e. -1 here). ``action_noise > 0`` adds :func:`correlated_noise`
    (stationary sd ``action_noise``, correlation time ``noise_steps`` env steps) to the actions collected, for every
    agent alike. ``progress``, if given, is called with each curve point (every ``record_every`` steps) and the
    goals so far. ``should_stop``, if given, is asked after every collected batch; when it answers true the run
    raises ``KeyboardInterrupt`` there, between two batches (the CLI's Ctrl-C), with its collector shut down.
    """
    if agent not in AGENTS:
        raise ValueError(f"agent must be one of {AGENTS}, got {agent!r}.")
    check_settings(
        steps=steps,
        init_random_frames=init_random_frames,
        updates_per_step=updates_per_step,
        gamma=gamma,
        normalize_decay=normalize_decay,
        alpha_init=alpha_init,
        target_entropy=target_entropy,
        action_noise=action_noise,
        noise_steps=noise_steps,
        coefficient=coefficient,
    )
    torch.manual_seed(seed)
    rnd = None
    if agent == "rnd":
        target, predictor = (MLP(in_features=2, out_features=32, num_cells=[64, 64]) for _ in range(2))
        rnd = RNDTransform(target, predictor, in_keys=[OBS])
    env = make_env(seed, *([rnd] if rnd is not None else []), *([InitTracker()] if action_noise > 0 else []))
    if rnd is not None:
        # TransformedEnv puts every transform it is given in eval mode, and RNDTransform updates its running
        # statistics in training mode only: without this, its normalize_reward / normalize_obs never take effect.
        env.train()
    actor, critic = make_actor_critic(env)

    # TorchRL's stock SAC loss; the only change a bonus needs is the reward key it reads.
    loss = SACLoss(actor, critic, loss_function="l2", alpha_init=alpha_init, target_entropy=target_entropy)
    loss.make_value_estimator(gamma=gamma)
    if agent != "sac":
        loss.set_keys(reward="total_reward")
    target_updater = SoftUpdate(loss, tau=0.005)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(steps), batch_size=batch_size)
    optimisers = [torch.optim.Adam(loss.parameters(), lr=3e-4)]

    bonus_loss: torch.nn.Module | None = None
    if agent in ("kl", "kl_fourier", "kl_fourier_state"):
        world_model = GaussianTransitionModel(
            2,
            env.action_spec.shape[-1],
            observation_key=OBS,
            fourier_features=0 if agent == "kl" else 128,
            fourier_action=agent != "kl_fourier_state",
        )
        kl_curiosity = KLCuriosityTransform(
            {"state": 1.0},
            world_model=world_model,
            source="gaussian",
            normalize=True,
            normalize_decay=normalize_decay,
            coefficient=coefficient,
        )
        bonus_loss = TransitionELBOLoss(world_model)
    elif agent == "disagreement":
        world_model = TransitionEnsemble(2, env.action_spec.shape[-1], observation_key=OBS)
        # The same transform, reading the ensemble's variance where the KL would be; no clamp on the raw signal.
        kl_curiosity = KLCuriosityTransform(
            {"state": 1.0},
            world_model=world_model,
            kl_keys={"state": world_model.disagreement_key},
            dkl_max=None,
            normalize=True,
            normalize_decay=normalize_decay,
            coefficient=coefficient,
        )
        bonus_loss = TransitionEnsembleLoss(world_model)
    if agent in WORLD_MODEL_AGENTS:
        buffer.append_transform(kl_curiosity)
        optimisers.append(torch.optim.Adam(world_model.parameters(), lr=world_model_lr))
    if agent == "rnd":
        buffer.append_transform(AddBonus(coefficient=coefficient))
        optimisers.append(torch.optim.Adam(rnd.predictor_network.parameters(), lr=world_model_lr))

    policy = (
        actor if action_noise == 0 else TensorDictSequential(actor, correlated_noise(env, action_noise, noise_steps))
    )
    collector = Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=steps,
        init_random_frames=init_random_frames,
        auto_register_policy_transforms=False,
    )
    collector.set_seed(seed)

    coverage = Coverage(grid)
    record: dict = {"agent": agent, "seed": seed, "steps": steps, "first_goal_step": None, "goals": 0}
    curve: list[dict[str, float]] = []
    raw_bonus, scaled_bonus, fresh_kl, entropy = [], [], [], []
    window = max(1, round(record_every * updates_per_step))  # the updates between two curve points
    seen, max_position = 0, float("-inf")
    try:
        for data in collector:
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt
            data = data.reshape(-1)
            observations = data["next", "observation"]
            terminated = data["next", "terminated"].reshape(-1)
            if record["first_goal_step"] is None and terminated.any():
                record["first_goal_step"] = seen + int(terminated.nonzero()[0]) + 1
            record["goals"] += int(terminated.sum())
            seen += data.numel()
            max_position = max(max_position, observations[:, 0].max().item())
            coverage.update(observations)
            if agent in WORLD_MODEL_AGENTS and len(buffer) >= init_random_frames:
                fresh_kl.append(novelty(kl_curiosity, data).mean())  # before the model has trained on this batch
            if seen % record_every < frames_per_batch:
                point = {"step": seen, "visited_fraction": coverage.fraction, "max_position": max_position}
                if fresh_kl and raw_bonus:
                    # The raw KL of the newest transitions against that of replayed ones: > 1 means it flags novelty.
                    point["fresh_kl"] = torch.stack(fresh_kl[-record_every // frames_per_batch :]).mean().item()
                    point["replay_kl"] = torch.stack(raw_bonus[-window:]).mean().item()
                if entropy:
                    # SAC's temperature now, and its estimate of the policy's entropy over the window's updates.
                    point["alpha"] = loss.log_alpha.exp().item()
                    point["entropy"] = torch.stack(entropy[-window:]).mean().item()
                curve.append(point)
                if progress is not None:
                    progress({**point, "goals": record["goals"]})
            buffer.extend(data)
            if len(buffer) < init_random_frames:
                continue
            if agent == "rnd" and bonus_loss is None:  # RNDTransform makes its observation statistics on its first step
                bonus_loss = RNDLoss(rnd.predictor_network, rnd.target_network, obs_rms=rnd.obs_rms)
                bonus_loss.set_keys(observation=("next", OBS))
            for _ in range(max(1, round(updates_per_step * data.numel()))):
                batch = buffer.sample()  # a bonus transform has just written ("next", "total_reward")
                if agent in WORLD_MODEL_AGENTS:
                    raw_bonus.append(batch["next", "curiosity", "state"].mean())
                if agent != "sac":
                    scaled_bonus.append((batch["next", "total_reward"] - batch["next", "reward"]).mean())
                losses = loss(batch)
                entropy.append(losses["entropy"])
                total = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]
                if bonus_loss is not None:
                    total = total + sum(bonus_loss(batch).values())
                for optimiser in optimisers:
                    optimiser.zero_grad()
                total.backward()
                for optimiser in optimisers:
                    optimiser.step()
                target_updater.step()
            collector.update_policy_weights_()
    finally:  # also on Ctrl-C: the collector's environments close
        collector.shutdown()
    statistics = kl_curiosity.curiosity.reward_rms if agent in WORLD_MODEL_AGENTS else getattr(rnd, "reward_rms", None)
    record.update(
        bonus_statistics_count=statistics.count.item() if statistics is not None else 0.0,
        visited_fraction=coverage.fraction,
        max_position=max_position,
        curve=curve,
        mean_raw_bonus=torch.stack(raw_bonus).mean().item() if raw_bonus else 0.0,
        mean_scaled_bonus=torch.stack(scaled_bonus).mean().item() if scaled_bonus else 0.0,
        target_entropy=loss.target_entropy.item(),
        final_alpha=loss.log_alpha.exp().item(),
    )
    return record


@torch.no_grad()
def novelty(transform: KLCuriosityTransform, data: TensorDictBase) -> torch.Tensor:
    """The raw novelty signal of each transition in ``data`` (no training, no clamp): ``transform``'s world model
    run on a copy, and the signal its curiosity reads (a :class:`GaussianTransitionModel`'s dim-averaged
    D_KL[q || p], or a :class:`TransitionEnsemble`'s variance across members)."""
    world_model = transform.world_model
    return transform.curiosity.kl(world_model(data.select(*world_model.in_keys).copy()), "state")


def describe(record: dict, grid: int = 20) -> str:
    """One line per run: coverage, max position, first goal."""
    first = record["first_goal_step"]
    goal = f"first goal at step {first:,} ({record['goals']} in all)" if first is not None else "goal never reached"
    return (
        f"{record['agent']:>3} seed {record['seed']}: visited {100 * record['visited_fraction']:5.1f}% of the "
        f"{grid}x{grid} position x velocity grid, max position {record['max_position']:+.3f}, {goal}"
    )


def main(argv: Sequence[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", nargs="+", choices=AGENTS, default=list(AGENTS), help="bonus of each agent run")
    parser.add_argument("--steps", type=int, default=5000, help="env steps per run (same budget for every agent)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="one run per seed and agent")
    parser.add_argument("--coefficient", type=float, default=1.0, help="bonus weight, in units of its running std")
    parser.add_argument(
        "--normalize-decay", type=float, default=1.0, help="forgetting factor of the KL bonus's running scale"
    )
    parser.add_argument("--init-random-frames", type=int, default=1000, help="uniform-random warm-up steps")
    parser.add_argument("--frames-per-batch", type=int, default=50, help="env steps per collector batch")
    parser.add_argument("--batch-size", type=int, default=256, help="replay sample size per update")
    parser.add_argument("--gamma", type=float, default=0.99, help="discount of SAC's value target")
    parser.add_argument("--updates-per-step", type=float, default=1.0, help="gradient updates per env step")
    parser.add_argument(
        "--target-entropy", type=float, default=None, help="SAC's target entropy (default: minus the action dimension)"
    )
    parser.add_argument("--alpha-init", type=float, default=1.0, help="SAC's initial temperature α (TorchRL's: 1)")
    parser.add_argument("--action-noise", type=float, default=0.0, help="sd of correlated (OU) action noise; 0: none")
    parser.add_argument("--noise-steps", type=float, default=25.0, help="the noise's correlation time, env steps")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    check_cli_settings(parser, args)
    records = []
    total = len(args.seeds) * len(args.agents)
    # Ctrl-C asks the running run to stop at its next batch (a KeyboardInterrupt raised inside TorchRL's replay
    # sampling would surface as an unrelated RuntimeError); a second Ctrl-C stops at once
    stop = {"requested": False}

    def request_stop(signum: int, frame: object) -> None:
        stop["requested"] = True
        signal.signal(signal.SIGINT, signal.default_int_handler)

    previous = signal.signal(signal.SIGINT, request_stop)
    args.should_stop = lambda: stop["requested"]
    try:
        for seed in args.seeds:
            for agent in args.agents:
                records.append(_run_and_report(args, agent, seed, len(records) + 1, total))
    except KeyboardInterrupt:
        print(f"interrupted: {len(records)} of {total} runs finished (above); exit code 130", file=sys.stderr)
        raise SystemExit(130) from None
    finally:
        signal.signal(signal.SIGINT, previous)
    return records


def _run_and_report(args: argparse.Namespace, agent: str, seed: int, index: int, total: int) -> dict:
    """One run of the CLI, with a progress line every 1,000 steps and its summary line."""
    start = time.perf_counter()

    def progress(point: dict) -> None:
        print(
            f"  [{index}/{total}] {agent} seed {seed}: step {point['step']:,} of {args.steps:,}, visited "
            f"{100 * point['visited_fraction']:.1f}%, max position {point['max_position']:+.3f}, "
            f"{point['goals']} goals ({time.perf_counter() - start:.0f} s)",
            flush=True,
        )

    record = run(
        agent=agent,
        steps=args.steps,
        seed=seed,
        coefficient=args.coefficient,
        normalize_decay=args.normalize_decay,
        frames_per_batch=args.frames_per_batch,
        init_random_frames=args.init_random_frames,
        batch_size=args.batch_size,
        updates_per_step=args.updates_per_step,
        gamma=args.gamma,
        alpha_init=args.alpha_init,
        target_entropy="auto" if args.target_entropy is None else args.target_entropy,
        action_noise=args.action_noise,
        noise_steps=args.noise_steps,
        progress=progress,
        should_stop=args.should_stop,
    )
    record["seconds"] = time.perf_counter() - start
    print(f"{describe(record)} ({record['seconds']:.0f} s)", flush=True)
    return record


if __name__ == "__main__":
    main()
