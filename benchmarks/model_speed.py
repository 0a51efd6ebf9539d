"""Speed and memory of the agent's modules (issue 3): world-model update cost and acting-step latency.

Prints:

* the world model's forward + backward time on a batch of 32 episodes × 31 frames (30 steps), all valid and
  with a realistic padding mix;
* the acting-step latency at batch 1 (encoders + VRNN cell + actor, inference mode, eval mode);
* the peak memory (resident set size) of the process.

It prints no ratio to the reference implementation: a ratio needs both timed on one machine in one run.

Options: ``--bf16`` runs the world model under ``torch.autocast(dtype=torch.bfloat16)`` (bf16 matmuls and convs,
AMX where the CPU has it; changes the numerics, not the default); ``--compile`` also times the acting step after
``torch.compile`` (the first call compiles, about a minute here).

Wall-clock figures depend on what else runs on the machine: the script prints the load average before and after,
and the CPU time of this process next to the wall time.

Usage::

    python benchmarks/model_speed.py [--threads 2] [--repeats 20] [--agent-voice] [--bf16] [--compile] [--device cpu]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import statistics
import time

import torch
from _cli import positive_int
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_cdd import keys
from torchrl_cdd.devices import device_argument
from torchrl_cdd.modules import CDDWorldModel, agent_parameter_counts, make_acting_policy, make_actor, make_critic


def episode_batch(batch: int, steps: int, *, lengths: torch.Tensor | None = None, device: str = "cpu") -> TensorDict:
    """A synthetic ``[batch, steps]`` padded episode batch shaped like the collector's output (docs/keys.rst-3)."""
    g = torch.Generator().manual_seed(0)

    def obs() -> dict[str, torch.Tensor]:
        return {
            keys.VISION: torch.rand(batch, steps, 4, 16, 16, generator=g),
            keys.TOUCH: torch.rand(batch, steps, 16, generator=g),
            keys.PROPRIOCEPTION: torch.rand(batch, steps, 4, generator=g),
            keys.COMMAND: torch.randint(0, 18, (batch, steps, 3), generator=g),
            keys.FEEDBACK: torch.randint(0, 18, (batch, steps, 3), generator=g),
        }

    td = TensorDict(obs(), [batch, steps])
    td["next"] = TensorDict(obs(), [batch, steps])
    td[keys.ACTION] = torch.rand(batch, steps, 4, generator=g) * 2 - 1
    td[keys.PREV_ACTION] = torch.cat([torch.zeros(batch, 1, 4), td[keys.ACTION][:, :-1]], 1)
    is_init = torch.zeros(batch, steps, 1, dtype=torch.bool)
    is_init[:, 0] = True
    td[keys.IS_INIT] = is_init
    if lengths is None:
        lengths = torch.full((batch,), steps)
    td[keys.MASK] = torch.arange(steps).expand(batch, steps) < lengths[:, None]
    return td.to(device)


def time_world_model(
    wm: CDDWorldModel, td: TensorDict, repeats: int, *, bf16: bool = False
) -> tuple[list[float], list[float]]:
    """Forward + backward of a free-energy-like sum; returns (wall times, process CPU times) after 3 warm-ups."""
    wm.train()
    walls, cpus = [], []
    autocast = torch.autocast(device_type=td.device.type, dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()
    for i in range(repeats + 3):
        batch = td.clone(False)
        t0, c0 = time.perf_counter(), time.process_time()
        with autocast:
            out = wm(batch)
            loss = sum(
                out.get(keys.kl(m)).float().mean() + out.get(keys.prediction(m)).float().mean() for m in keys.MODALITIES
            )
            loss = loss + out.get(("next", keys.HIDDEN)).float().mean()
        loss.backward()
        if td.device.type == "cuda":
            torch.cuda.synchronize()
        if i >= 3:  # warm-up
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        wm.zero_grad(set_to_none=True)
    return walls, cpus


def time_acting(policy, device: str, repeats: int) -> list[float]:
    """Batch-1 acting steps (inference mode, stochastic actions), carrying h and a like the collector does."""
    g = torch.Generator().manual_seed(1)
    step = TensorDict(
        {
            keys.VISION: torch.rand(4, 16, 16, generator=g),
            keys.TOUCH: torch.rand(16, generator=g),
            keys.PROPRIOCEPTION: torch.rand(4, generator=g),
            keys.COMMAND: torch.randint(0, 18, (3,), generator=g),
            keys.FEEDBACK: torch.randint(0, 18, (3,), generator=g),
            keys.BELIEF: torch.zeros(256),
            keys.PREV_ACTION: torch.zeros(4),
            keys.IS_INIT: torch.zeros(1, dtype=torch.bool),
        },
        [],
    ).to(device)
    times = []
    with torch.inference_mode(), set_exploration_type(ExplorationType.RANDOM):
        for i in range(repeats + 20):
            td = step.clone(False)
            t0 = time.perf_counter()
            policy(td)
            if device == "cuda":
                torch.cuda.synchronize()
            if i >= 20:
                times.append(time.perf_counter() - t0)
            step[keys.BELIEF] = td["next", keys.BELIEF]
            step[keys.PREV_ACTION] = td["next", keys.PREV_ACTION]
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=positive_int, default=2)
    parser.add_argument("--repeats", type=positive_int, default=20)
    parser.add_argument("--acting-repeats", type=positive_int, default=500)
    parser.add_argument("--agent-voice", action="store_true", help="the reference's layer shapes (agent_voice=True)")
    parser.add_argument("--bf16", action="store_true", help="world model under bf16 autocast (not the default)")
    parser.add_argument("--compile", action="store_true", help="also time the torch.compile'd acting step")
    parser.add_argument("--device", type=device_argument, default="cpu")
    args = parser.parse_args()
    load_before = os.getloadavg()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    wm = CDDWorldModel(agent_voice=args.agent_voice).to(args.device)
    actor = make_actor().to(args.device)
    critic = make_critic(agent_voice=args.agent_voice)
    counts = agent_parameter_counts(wm, actor, [critic, critic])
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, device {args.device}, "
        f"agent_voice={args.agent_voice}"
    )
    print(
        f"parameters: world model {counts['world_model']:,}, actor {counts['actor']:,}, "
        f"critic {counts['critic_0']:,} (x2), trainable total {counts['total']:,}"
    )

    print(f"load average before: {load_before[0]:.2f} (1 min), {load_before[1]:.2f} (5 min) on {os.cpu_count()} CPUs")

    # 32 episodes of 30 steps = 31 frames each (the reference's batch, reference_code.rst §4.1)
    full = episode_batch(32, 30, device=args.device)
    t_full, c_full = time_world_model(wm, full, args.repeats, bf16=args.bf16)
    # a padding mix: lengths spread over 1..30 steps (a batch with many early successes)
    lengths = torch.linspace(1, 30, 32).round().long()
    mixed = episode_batch(32, 30, lengths=lengths, device=args.device)
    t_mixed, _ = time_world_model(wm, mixed, args.repeats, bf16=args.bf16)
    med_full = statistics.median(t_full)
    tag = " (bf16 autocast)" if args.bf16 else ""
    print(
        f"world model fwd+bwd{tag}, 32 episodes x 31 frames, all valid: median {med_full * 1e3:.1f} ms, "
        f"min {min(t_full) * 1e3:.1f} ms, CPU time median {statistics.median(c_full) * 1e3:.1f} ms"
    )
    print(
        f"world model fwd+bwd{tag}, {int(lengths.sum())}/{32 * 30} valid steps: median "
        f"{statistics.median(t_mixed) * 1e3:.1f} ms, min {min(t_mixed) * 1e3:.1f} ms"
    )

    policy = make_acting_policy(wm, actor)
    t_act = time_acting(policy, args.device, args.acting_repeats)
    med_act = statistics.median(t_act)
    print(
        f"acting step (encoders + VRNN cell + actor), batch 1: median {med_act * 1e3:.3f} ms, "
        f"min {min(t_act) * 1e3:.3f} ms, p90 {sorted(t_act)[int(0.9 * len(t_act))] * 1e3:.3f} ms"
    )
    if args.compile:
        compiled = torch.compile(policy)
        t0 = time.perf_counter()
        time_acting(compiled, args.device, 1)
        print(f"torch.compile of the acting step: {time.perf_counter() - t0:.1f} s")
        t_c = time_acting(compiled, args.device, args.acting_repeats)
        print(
            f"compiled acting step, batch 1: median {statistics.median(t_c) * 1e3:.3f} ms, min {min(t_c) * 1e3:.3f} ms"
        )
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory (max RSS of this process): {peak_mb:.0f} MiB")
    load_after = os.getloadavg()
    print(f"load average after: {load_after[0]:.2f} (1 min), {load_after[1]:.2f} (5 min)")
    if args.device == "cuda":
        print(f"peak CUDA memory: {torch.cuda.max_memory_allocated() / 2**20:.0f} MiB")


if __name__ == "__main__":
    main()
