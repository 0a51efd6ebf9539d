"""Episode replay: whole episodes padded to a fixed length, sampled uniformly without replacement per batch.

The paper's recurrent replay buffer (Supplementary "Free Energy Principle ..." last paragraph; reference_code.rst §4.1)
holds the last 256 episodes, each padded to 30 steps with a mask, and each update samples 32 *distinct* episodes
(all of them while fewer are stored). This module builds that from TorchRL pieces: a
:class:`~torchrl.data.TensorDictReplayBuffer` over a :class:`~torchrl.data.LazyTensorStorage` whose items are
``[max_steps]`` episodes, a FIFO :class:`~torchrl.data.RoundRobinWriter`, and :class:`EpisodeSampler`.
"""

from __future__ import annotations

import os
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase, pad
from torchrl.data import LazyTensorStorage, RoundRobinWriter, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.data.replay_buffers.storages import Storage
from torchrl.trainers import ReplayBufferTrainer

from torchrl_cdd import keys
from torchrl_cdd.trainers.checkpoint import tensordict_from_plain, tensordict_to_plain

__all__ = [
    "EpisodeSampler",
    "EpisodeReplayBuffer",
    "EpisodeReplayTrainer",
    "make_replay_buffer",
    "pad_episodes",
    "drop_acting_extras",
    "ACTING_EXTRAS",
    "compact_episodes",
    "expand_episodes",
]


class EpisodeSampler(Sampler):
    """Uniform sampling of distinct stored episodes; asks larger than the store return every episode.

    Unlike :class:`~torchrl.data.SamplerWithoutReplacement`, which walks through the whole storage across calls,
    each call here is an independent draw without replacement, as in the reference buffer (reference_code.rst §4.1). The
    draw uses the replay buffer's generator, so a seeded buffer samples reproducibly and its state is checkpointed
    with :meth:`~torchrl.data.ReplayBuffer.state_dict`.
    """

    def sample(self, storage: Storage, batch_size: int) -> tuple[torch.Tensor, dict]:
        n = len(storage)
        if n == 0:
            raise RuntimeError("cannot sample episodes from an empty replay buffer")
        if batch_size <= 0:
            raise ValueError(f"batch_size must be positive, got {batch_size}")
        order = torch.randperm(n, generator=self._rng)
        return order[: min(batch_size, n)], {}

    def _empty(self) -> None:
        return None

    def dumps(self, path: str | os.PathLike[str]) -> None:
        return None

    def loads(self, path: str | os.PathLike[str]) -> None:
        return None

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return None


#: What the acting policy writes per step that training recomputes from the observations (the world model reruns
#: every episode from h = 0): kept out of the replay, it would be ~2.7k floats per step.
ACTING_EXTRAS: tuple = (
    "embedding",
    "posterior",
    "prior",
    "latent",
    "kl",
    keys.HIDDEN,
    keys.BELIEF,
    "loc",
    "scale",
    "action_log_prob",
    ("next", keys.BELIEF),
    ("next", keys.PREV_ACTION),
)


def drop_acting_extras(batch: TensorDictBase) -> TensorDictBase:
    """The batch without :data:`ACTING_EXTRAS` (a Trainer ``batch_process`` op, before the replay stores it)."""
    return batch.exclude(*ACTING_EXTRAS)


def pad_episodes(episodes: TensorDictBase, max_steps: int) -> TensorDictBase:
    """Pad ``[N, T]`` episodes to ``[N, max_steps]`` with zeros (mask False); longer episodes raise."""
    if episodes.batch_dims != 2:
        raise ValueError(f"expected episodes with batch dims [N, T], got batch size {tuple(episodes.batch_size)}")
    steps = episodes.batch_size[1]
    if steps > max_steps:
        raise ValueError(f"an episode has {steps} steps, more than max_steps={max_steps}")
    if keys.MASK not in episodes.keys(True):
        raise KeyError(f"episodes need the collector's mask at {keys.MASK}; collect with traj_format='padded'")
    if steps == max_steps:
        return episodes
    return pad(episodes, [0, 0, 0, max_steps - steps])


class EpisodeReplayBuffer(TensorDictReplayBuffer):
    """A :class:`~torchrl.data.TensorDictReplayBuffer` of whole episodes padded to ``max_steps``.

    :meth:`extend` takes the collector's padded ``[N, T]`` batches (``traj_format="padded"``) and pads them to
    ``[N, max_steps]``; :meth:`sample` returns ``[min(batch_size, len(self)), max_steps]``.
    """

    def __init__(
        self,
        *,
        capacity: int,
        max_steps: int,
        batch_size: int,
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        for name, value in (("capacity", capacity), ("max_steps", max_steps), ("batch_size", batch_size)):
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        super().__init__(
            storage=LazyTensorStorage(capacity, device=device),
            sampler=EpisodeSampler(),
            writer=RoundRobinWriter(),
            generator=generator,
        )
        self.max_steps = max_steps
        self.episode_batch_size = batch_size

    def extend(self, episodes: TensorDictBase, *args: object, **kwargs: object) -> torch.Tensor:  # type: ignore[override]
        return super().extend(pad_episodes(episodes, self.max_steps), *args, **kwargs)

    def sample(self, batch_size: int | None = None, *args: object, **kwargs: object) -> TensorDictBase:  # type: ignore[override]
        size = self.episode_batch_size if batch_size is None else batch_size
        return super().sample(min(size, len(self)), *args, **kwargs)

    def state_dict(self) -> dict[str, Any]:
        """TorchRL's replay state, with the storage in :func:`compact_episodes` form: only the stored episodes
        (not the whole pre-allocated capacity), and each next-step frame that repeats the following step's
        observation kept once. :meth:`load_state_dict` rebuilds the storage exactly."""
        state = super().state_dict()
        n = len(self)
        state["_storage"] = {"compact_episodes": compact_episodes(self.storage[:n]) if n else None}
        return state

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        storage_state = state_dict["_storage"]
        if isinstance(storage_state, dict) and "compact_episodes" in storage_state:
            episodes = expand_episodes(storage_state["compact_episodes"])
            if episodes is not None:
                if episodes.batch_size[0] > self.storage.max_size:
                    raise ValueError(
                        f"the saved replay holds {episodes.batch_size[0]} episodes, more than this buffer's "
                        f"capacity of {self.storage.max_size}"
                    )
                self.storage.set(torch.arange(episodes.batch_size[0]), episodes)
            storage_state = self.storage.state_dict()
        super().load_state_dict({**state_dict, "_storage": storage_state})


def _shifted_next(root: torch.Tensor, at_end: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """The next-step values of padded episodes rebuilt from their observations: step t's next value is step t+1's
    observation, the last valid step's comes from ``at_end``, and the padding is zero."""
    n, steps = root.shape[:2]
    t = torch.arange(steps).view(1, steps, *([1] * (root.dim() - 2)))
    shifted = torch.zeros_like(root)
    shifted[:, :-1] = root[:, 1:]
    shifted = torch.where(t < (lengths - 1).view(n, 1, *([1] * (root.dim() - 2))), shifted, torch.zeros_like(root))
    shifted[torch.arange(n), lengths - 1] = at_end
    return shifted


def compact_episodes(episodes: TensorDictBase) -> dict[str, Any]:
    """Padded ``[N, T]`` episodes as a plain dict without repeated frames, for a checkpoint.

    A collector's episode holds every observation twice: at step t+1 and as step t's ``("next", ...)``. For each
    such key, only the observations and each episode's last next value are kept, when the rebuilt values equal the
    stored ones exactly (checked here; any key where they do not is kept whole). :func:`expand_episodes` inverts it.
    """
    mask = episodes.get(keys.MASK)
    lengths = mask.sum(-1)
    steps = mask.shape[-1]
    contiguous = bool(torch.equal(mask, torch.arange(steps) < lengths.unsqueeze(-1))) and bool((lengths > 0).all())
    shifted: list[tuple[str, ...]] = []
    at_end = TensorDict({}, batch_size=episodes.batch_size[:1])
    if contiguous and "next" in episodes:
        rows = torch.arange(episodes.batch_size[0])
        for key in episodes.get("next").keys(True, True):
            key = key if isinstance(key, tuple) else (key,)
            root, nxt = episodes.get(key, None), episodes.get(("next", *key))
            if not isinstance(root, torch.Tensor):
                continue
            end = nxt[rows, lengths - 1]
            if (
                root.shape == nxt.shape
                and root.dtype == nxt.dtype
                and torch.equal(_shifted_next(root, end, lengths), nxt)
            ):
                shifted.append(key)
                at_end.set(key, end)
    # a copy: torch.save writes a view's whole underlying storage (here, the replay's full capacity)
    kept = episodes.exclude(*[("next", *key) for key in shifted]).clone()
    return {
        "episodes": tensordict_to_plain(kept),
        "next_at_end": tensordict_to_plain(at_end),
        "shifted": [list(key) for key in shifted],
    }


def expand_episodes(plain: dict[str, Any] | None) -> TensorDictBase | None:
    """The episodes that :func:`compact_episodes` packed, equal to the original; ``None`` stays ``None``."""
    if plain is None:
        return None
    try:
        episodes = tensordict_from_plain(plain["episodes"])
        at_end = tensordict_from_plain(plain["next_at_end"])
        lengths = episodes.get(keys.MASK).sum(-1)
        for key in (tuple(k) for k in plain["shifted"]):
            episodes.set(("next", *key), _shifted_next(episodes.get(key), at_end.get(key), lengths))
    except (KeyError, TypeError, IndexError, RuntimeError) as err:
        raise ValueError(f"the saved replay episodes are malformed: {err!r}") from err
    return episodes


def make_replay_buffer(
    *,
    capacity: int = 256,
    max_steps: int = 30,
    batch_size: int = 32,
    seed: int | None = None,
    device: torch.device | str = "cpu",
) -> EpisodeReplayBuffer:
    """The paper's episode replay: the last ``capacity`` episodes, padded to ``max_steps``, ``batch_size`` per draw.

    Defaults are the paper's (Supplementary, "Free Energy Principle, Active Inference, and Kawahara Model": 256
    episodes of 30 steps, batches of 32).
    """
    generator = None
    if seed is not None:
        generator = torch.Generator()
        generator.manual_seed(int(seed))
    return EpisodeReplayBuffer(
        capacity=capacity, max_steps=max_steps, batch_size=batch_size, generator=generator, device=device
    )


class EpisodeReplayTrainer(ReplayBufferTrainer):
    """TorchRL's replay hook for the episode replay, with the reference's or the improved update timing.

    Its ``batch_process`` op (:meth:`extend`) stores the collected episodes and its ``process_optim_batch`` op
    (:meth:`sample`) draws the update's batch.

    * ``store_after_update=True`` (the reference, reference_code.rst §4.9): the episodes of epoch k are stored only after
      epoch k's update, so update k samples from episodes 1..k−1, and epoch 1, with an empty store, makes no update
      (:meth:`sample` raises ``StopIteration``, which TorchRL's Trainer takes as "no more optimisation steps on
      this batch"; a ``None`` would make it optimise on the collected batch itself). The held episodes are part of
      :meth:`state_dict`, so a resumed run is exact.
    * ``store_after_update=False``: the episodes are stored at once, so update k also learns from episode k.
    """

    def __init__(self, replay: EpisodeReplayBuffer, *, store_after_update: bool, batch_size: int) -> None:
        super().__init__(replay, batch_size=batch_size, flatten_tensordicts=False)
        self.store_after_update = store_after_update
        self.pending: TensorDictBase | None = None

    def extend(self, batch: TensorDictBase) -> TensorDictBase:
        """Store the collected episodes (or hold them until after the update) where they were collected, which is
        where the replay lives, and hand the Trainer's later ops (the results, the statistics, which read them
        value by value) a host copy."""
        if not self.store_after_update:
            self.replay_buffer.extend(batch)
        else:
            if self.pending is not None:
                self.replay_buffer.extend(self.pending)
            self.pending = batch.clone()
        return batch.cpu()

    def sample(self, batch: TensorDictBase) -> TensorDictBase:
        if len(self.replay_buffer) == 0:
            raise StopIteration  # the Trainer's signal to make no (more) optimisation steps on this batch
        return super().sample(batch)

    def state_dict(self) -> dict[str, Any]:
        pending = None if self.pending is None else compact_episodes(self.pending.cpu())
        return {**super().state_dict(), "pending": pending}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        super().load_state_dict(state_dict)
        pending = state_dict.get("pending")
        # checkpoints written before the compact form hold the episode as a plain tensordict
        self.pending = expand_episodes(pending) if pending and "shifted" in pending else tensordict_from_plain(pending)
