"""The modality table is the one place a modality is declared: a toy sense declared here only reaches the env's
specs, the gymnasium space, the world model, both acting policies, the free energy, the curiosity and the update,
and an agent with it trains for an epoch on TorchRL's collector and trainer."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
import torch
from _runs import QUIET_RUN
from gymnasium.utils.env_checker import check_env
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type
from torchrl.modules.utils import get_env_transforms_from_module

from torchrl_cdd import keys
from torchrl_cdd.envs.gym import CDDGymEnv
from torchrl_cdd.modules import PAPER_MODALITIES, LeanActingStep, Modality
from torchrl_cdd.modules.modalities import (
    MODALITY_TABLES,
    check_modalities,
    register_modalities,
    vector_decoder,
    vector_encoder,
)
from torchrl_cdd.trainers import (
    CDDOptimizationStepper,
    CDDTrainingRun,
    CheckpointError,
    make_agent,
    make_collector,
    make_env,
    make_losses,
    make_optimizers,
)
from torchrl_cdd.trainers.builders import make_env_factory, make_trainer
from torchrl_cdd.trainers.config import ConfigError, TrainConfig
from torchrl_cdd.trainers.replay import EpisodeReplayTrainer, make_replay_buffer
from torchrl_cdd.trainers.stepper import check_update_inputs
from torchrl_cdd.trainers.trained_agent import load_agent

COMPASS = "compass"


def read_compass(source) -> list[float]:
    """The robot's heading as (cos, sin), mapped into [0, 1]: a sense the paper's robot does not have."""
    yaw = source.arena.robot_pose()[2]
    return [(math.cos(yaw) + 1.0) / 2.0, (math.sin(yaw) + 1.0) / 2.0]


def compass(name: str = COMPASS, **changes: object) -> Modality:
    fields = {
        "kind": "sense",
        "shape": (2,),
        "embedding": 3,
        "latent": 2,
        "read": read_compass,
        "make_encoder": vector_encoder,
        "make_decoder": vector_decoder,
        "likelihood": "mse",
        "beta": 0.1,
        "upsilon": 0.3,
        "eta": {"none": 0.0, "sensory_motor": 1.0, "all": 1.0},
    }
    fields.update(changes)
    return Modality(name, **fields)


TABLE = PAPER_MODALITIES + (compass(),)


def test_the_paper_table_is_the_reference_s() -> None:
    assert [m.name for m in PAPER_MODALITIES] == list(keys.MODALITIES)
    assert [m.latent_size() for m in PAPER_MODALITIES] == [128, 20, 4, 16, 256]
    assert [m.embedding_size() for m in PAPER_MODALITIES] == [128, 20, 4, 256, 256]
    assert [m.name for m in PAPER_MODALITIES if m.prior == "standard_normal"] == [keys.COMMAND]
    assert [m.name for m in PAPER_MODALITIES if m.kind == "voice"] == list(keys.VOICE_MODALITIES)


def test_the_env_and_the_gym_space_emit_the_toy_sense() -> None:
    env = make_env(modalities=TABLE, seed=0)
    try:
        check_env_specs(env)
        assert set(env.observation_spec.keys()) == {*keys.MODALITIES, COMPASS}
        td = env.reset()
        headings = [td[COMPASS].clone()]
        for _ in range(4):  # wheels in opposite directions: the robot turns, and its compass with it
            td = env.step(td.set(keys.ACTION, torch.tensor([1.0, -1.0, 0.0, 0.0])))["next"]
            headings.append(td[COMPASS].clone())
        assert all(h.shape == (2,) and h.dtype == torch.float32 for h in headings)
        assert all(bool(((h >= 0) & (h <= 1)).all()) for h in headings)
        assert not torch.allclose(headings[0], headings[-1])
    finally:
        env.close()
    gym_env = CDDGymEnv(modalities=TABLE)
    try:
        obs, _ = gym_env.reset(seed=0)
        assert gym_env.observation_space[COMPASS].shape == (2,)
        assert gym_env.observation_space.contains(obs)
    finally:
        gym_env.close()


def test_the_agent_and_the_losses_take_the_toy_sense_from_the_table() -> None:
    torch.manual_seed(0)
    agent = make_agent(modalities=TABLE)
    world_model = agent.world_model
    assert world_model.encoders[COMPASS].out_features == 3
    assert world_model.vrnn.latent_sizes[COMPASS] == 2
    assert world_model.vrnn.core_order[-2:] == (COMPASS, keys.COMMAND)  # learned priors first, then the fixed
    assert world_model.vrnn.core.input_size == 424 + 2
    losses = make_losses(agent, curiosity="sensory_motor")
    assert losses.free_energy.likelihoods[COMPASS] == "mse"
    assert float(losses.free_energy.beta_compass) == pytest.approx(0.1)
    assert losses.curiosity.eta[COMPASS] == 1.0 and losses.curiosity.eta[keys.FEEDBACK] == 0.0
    with pytest.raises(ValueError, match="curiosity condition"):
        make_losses(agent, curiosity="everything")


def lean_and_full(agent, table: tuple[Modality, ...], *, seed: int) -> tuple[TensorDict, TensorDict]:
    """The first step of an episode acted by the lean step and by the full policy, on the same noise."""
    env = make_env(modalities=table, seed=seed)
    try:
        lean = LeanActingStep(agent.world_model, agent.actor)
        td = TransformedEnv(env, get_env_transforms_from_module(agent.policy)).reset()
        with set_exploration_type(ExplorationType.RANDOM):
            torch.manual_seed(seed + 4)
            full = agent.policy(td.clone())
            torch.manual_seed(seed + 4)
            return lean(td.clone()), full
    finally:
        env.close()


def test_the_lean_acting_step_equals_the_full_policy_with_the_toy_sense() -> None:
    torch.manual_seed(0)
    fast, full = lean_and_full(make_agent(modalities=TABLE), TABLE, seed=3)
    torch.testing.assert_close(fast[keys.ACTION], full[keys.ACTION])
    torch.testing.assert_close(fast[keys.HIDDEN], full[keys.HIDDEN])


def test_an_agent_with_the_toy_sense_trains_for_an_epoch() -> None:
    """Two epochs on TorchRL's Trainer (the first stores its episode, the second updates on it): every part of the
    toy sense gets a gradient step, its free-energy terms are finite, and its KL feeds the curiosity."""
    torch.manual_seed(0)
    agent = make_agent(modalities=TABLE)
    losses = make_losses(agent, curiosity="all")
    stepper = CDDOptimizationStepper(losses, make_optimizers(losses), fidelity="improved")
    collector = make_collector(lambda: make_env(modalities=TABLE, seed=0), agent.policy, max_steps=30)
    trainer = make_trainer(collector, losses.sac, stepper, epochs=2, frames_per_epoch=30)
    replay = make_replay_buffer(capacity=4, batch_size=1, seed=1)
    EpisodeReplayTrainer(replay, batch_size=1, store_after_update=False).register(trainer)
    before = {n: p.detach().clone() for n, p in agent.world_model.named_parameters() if COMPASS in n}
    metrics: list[TensorDict] = []
    update = stepper.update
    stepper.update = lambda batch: metrics.append(update(batch)) or metrics[-1]  # what each update measured
    try:
        trainer.train()
    finally:
        collector.shutdown()
    assert metrics, "the trainer made no update"
    last = metrics[-1]
    for term in ("kl_compass", "nll_compass"):  # β·KL and υ·NLL are their scaled copies (not logged, improved)
        assert torch.isfinite(last[term]).all(), term
    changed = [n for n, p in agent.world_model.named_parameters() if COMPASS in n and not torch.equal(p, before[n])]
    assert {n.split(".")[0] for n in changed} >= {"encoders", "decoders", "vrnn"}
    batch = replay.sample()
    losses.free_energy(batch)
    losses.curiosity(batch)
    torch.testing.assert_close(
        batch["next", "curiosity", COMPASS], batch["next", "kl", COMPASS].clamp(0, 1) * 1.0, check_dtype=False
    )


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"kind": "smell"}, "kind"),
        ({"likelihood": "categorical"}, "categorical"),
        ({"eta": {"all": 1.0}}, "curiosity condition"),
        ({"beta": -1.0}, "beta"),
        ({"bounds": (1.0, 0.0)}, "bounds"),
        ({"prior": "flat"}, "prior"),
        ({"kind": "voice", "likelihood": "categorical", "shape": (5,)}, "token ids"),
        ({"name": "hidden"}, "reserved"),
        ({"name": "next"}, "reserved"),
    ],
)
def test_a_bad_declaration_is_refused_and_named(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        compass(**changes)
    with pytest.raises(TypeError):  # η cannot change after the declaration (the digest would not see it)
        compass().eta["all"] = 2.0


def test_a_table_names_each_modality_once_and_has_a_learned_prior() -> None:
    with pytest.raises(ValueError, match="more than once"):
        check_modalities(TABLE + (compass(),))
    with pytest.raises(ValueError, match="learned prior"):
        check_modalities([m for m in PAPER_MODALITIES if m.prior == "standard_normal"])
    with pytest.raises(ValueError, match="Modality declarations"):
        check_modalities([*PAPER_MODALITIES, "compass"])


def test_a_wrong_observation_names_the_modality() -> None:
    torch.manual_seed(0)
    agent = make_agent(modalities=TABLE)
    lean = LeanActingStep(agent.world_model, agent.actor)
    td = TensorDict(
        {
            **{m.name: torch.zeros(m.observation_shape(), dtype=torch.float32) for m in PAPER_MODALITIES},
            keys.COMMAND: torch.zeros(3, dtype=torch.int64),
            keys.FEEDBACK: torch.zeros(3, dtype=torch.int64),
            COMPASS: torch.full((2,), np.nan),
            keys.BELIEF: torch.zeros(256),
            keys.PREV_ACTION: torch.zeros(4),
        },
        [],
    )
    with pytest.raises(ValueError, match="compass holds NaN"):
        lean(td)
    td[COMPASS] = torch.zeros(3)
    with pytest.raises(ValueError, match="'compass' must be a float tensor of shape"):
        lean(td)


def test_gymnasium_checker_passes_with_the_toy_sense() -> None:
    env = CDDGymEnv(modalities=TABLE)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env, skip_render_check=True)
    finally:
        env.close()
    assert isinstance(env.observation_space, gymnasium.spaces.Dict)


def test_a_training_run_takes_a_registered_table_records_it_and_loads_it_back(tmp_path) -> None:
    """``agent.modalities`` names a registered table: the run trains on it, its checkpoint records it (a resume on
    another table is refused), and ``load_agent`` rebuilds the agent and its arena with the compass."""
    register_modalities("paper_and_compass", TABLE)
    settings = dict(QUIET_RUN, seed=0, checkpoint_every=2, modalities="paper_and_compass")
    run = CDDTrainingRun(tmp_path, epochs=2, **settings)
    try:
        assert run.agent.world_model.modalities[-1] == COMPASS
        run.train()
    finally:
        run.close()
    with pytest.raises(CheckpointError, match="agent.modalities"):
        CDDTrainingRun(tmp_path, epochs=4, **dict(settings, modalities="paper"))
    loaded = load_agent(tmp_path)
    assert loaded.fingerprint["modalities"] == "paper_and_compass"
    assert COMPASS in loaded.world_model.encoders
    env = loaded.make_env(seed=0)
    try:
        assert COMPASS in env.reset()
    finally:
        env.close()


def test_the_baseline_takes_only_the_paper_table() -> None:
    register_modalities("paper_and_compass", TABLE)
    with pytest.raises(ConfigError, match="agent.modalities"):
        TrainConfig().replace(architecture="sac_gru", modalities="paper_and_compass")
    with pytest.raises(ValueError, match="another modality table"):
        register_modalities("paper_and_compass", PAPER_MODALITIES)


def bearing_encoder(modality: Modality, sizes: object, dropout: float) -> torch.nn.Module:
    """A network the paper has no form for: the acting step calls it as it is."""
    return torch.nn.Sequential(torch.nn.Linear(2, 3), torch.nn.Tanh())


def test_a_second_fixed_prior_latent_and_a_network_of_its_own() -> None:
    """A fixed-prior sense after the command: its posterior head, its place after the command in the core's input,
    the lean step (which calls its encoder as it is) equal to the full policy, and finite free-energy terms."""
    bearing = compass("bearing", make_encoder=bearing_encoder, prior="standard_normal", latent=3)
    table = TABLE + (bearing,)
    torch.manual_seed(0)
    agent = make_agent(modalities=table)
    vrnn = agent.world_model.vrnn
    assert vrnn.fixed_modalities == (keys.COMMAND, "bearing")
    assert vrnn.core_order[-2:] == (keys.COMMAND, "bearing") and vrnn.core.input_size == 424 + 2 + 3
    assert vrnn.fixed_posterior("bearing").out_features == 6
    fast, full = lean_and_full(agent, table, seed=1)
    torch.testing.assert_close(fast[keys.ACTION], full[keys.ACTION])
    assert full["latent", "bearing"].shape == (3,)
    collector = make_collector(lambda: make_env(modalities=table, seed=1), agent.policy, max_steps=30)
    try:
        episode = next(iter(collector))
    finally:
        collector.shutdown()
    losses = make_losses(agent)
    agent.world_model.train()
    out = losses.free_energy(episode.clone())
    assert torch.isfinite(out["kl_bearing"]) and torch.isfinite(out["nll_bearing"])
    assert "bearing" in losses.curiosity.eta


def test_the_update_names_a_bad_value_of_the_toy_sense() -> None:
    env = make_env(modalities=TABLE, seed=0)
    torch.manual_seed(0)
    agent = make_agent(modalities=TABLE)
    collector = make_collector(lambda: env, agent.policy, max_steps=30)
    try:
        episode = next(iter(collector))
    finally:
        collector.shutdown()
    check_update_inputs(episode, TABLE)
    episode["next", COMPASS][0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="'next', 'compass'"):
        check_update_inputs(episode, TABLE)


def test_a_table_without_the_feedback_voice_runs_the_env_but_not_a_training_run() -> None:
    table = tuple(m for m in PAPER_MODALITIES if m.name != keys.FEEDBACK)
    gym_env = CDDGymEnv(modalities=table)
    try:
        obs, info = gym_env.reset(seed=0)
        assert keys.FEEDBACK not in obs and info["feedback_text"] == "<silence>"  # the tutor still speaks, in info
    finally:
        gym_env.close()
    register_modalities("paper_without_feedback", table)
    with pytest.raises(ConfigError, match="command and the feedback voice"):
        TrainConfig().replace(modalities="paper_without_feedback")


def test_a_table_changed_under_its_name_is_refused_on_resume_and_on_load(tmp_path) -> None:
    register_modalities("paper_and_compass", TABLE)
    settings = dict(QUIET_RUN, seed=0, checkpoint_every=2, modalities="paper_and_compass")
    run = CDDTrainingRun(tmp_path, epochs=2, **settings)
    try:
        run.train()
    finally:
        run.close()
    # another process registers another table under the same name (here: the compass weighed differently)
    MODALITY_TABLES["paper_and_compass"] = PAPER_MODALITIES + (compass(beta=0.5),)
    try:
        with pytest.raises(CheckpointError, match="registered table's contents"):
            CDDTrainingRun(tmp_path, epochs=4, **settings)
        with pytest.raises(CheckpointError, match="not the one the run trained on"):
            load_agent(tmp_path)
    finally:
        MODALITY_TABLES["paper_and_compass"] = TABLE


def test_a_table_travels_to_parallel_workers() -> None:
    """ParallelEnv's workers (spawned processes) rebuild the env from the pickled factory, the table with it."""
    torch.manual_seed(0)
    agent = make_agent(modalities=TABLE)
    collector = make_collector(make_env_factory(modalities=TABLE, seed=0), agent.policy, num_envs=2, max_steps=30)
    try:
        batch = next(iter(collector))
    finally:
        collector.shutdown()
    assert tuple(batch["next", COMPASS].shape) == (2, 30, 2)
    assert bool(((batch["next", COMPASS] >= 0) & (batch["next", COMPASS] <= 1)).all())
