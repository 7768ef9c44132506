"""Chunked ``(observation, action chunk)`` samples from Minari demonstration datasets, for SFT.

Shape legend: ``N`` samples, ``H`` chunk length, ``D`` action dims.

An episode with ``T`` actions ``a_0 .. a_{T-1}`` gives ``T`` samples ``(o_t, [a_t, ..., a_{t+H-1}])``. Chunks that
run past the episode end are padded by repeating ``a_{T-1}`` and ``valid[t, h]`` marks the real steps, so a loss
can ignore the padding.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch as th

from sb3_dvla.data.collect import minari_root, require_dataset


class ChunkSamples(NamedTuple):
    """``observations`` ``(N, ...)`` (or a dict of them), ``chunks`` ``(N, H, D)``, ``valid`` ``(N, H)`` bool,
    ``episode`` ``(N,)`` index of the source episode."""

    observations: Any
    chunks: np.ndarray
    valid: np.ndarray
    episode: np.ndarray


def chunk_episode(actions: np.ndarray, chunk_size: int) -> tuple[np.ndarray, np.ndarray]:
    """``(T, D)`` actions -> ``(T, H, D)`` chunks starting at every step and ``(T, H)`` validity."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    t = len(actions)
    index = np.arange(t)[:, None] + np.arange(chunk_size)[None, :]  # (T, H)
    valid = index < t
    return actions[np.minimum(index, t - 1)], valid


def load_chunk_samples(
    dataset_ids: Sequence[str], chunk_size: int, root: str | Path = "datasets", max_episodes: int | None = None
) -> ChunkSamples:
    """Cut every episode of the given datasets into chunks (multi-task: concatenate several datasets).

    :param max_episodes: use only the first ``max_episodes`` episodes of each dataset (e.g. 10 demos per task).

    :raises FileNotFoundError: for a dataset that is not in ``root``.
    """
    import minari

    obs_parts: list[Any] = []
    chunk_parts, valid_parts, episode_parts = [], [], []
    episode_index = 0
    for dataset_id in dataset_ids:
        require_dataset(root, dataset_id)
        with minari_root(Path(root)):
            dataset = minari.load_dataset(dataset_id)
        for ep in dataset.iterate_episodes(dataset.episode_indices[:max_episodes]):
            chunks, valid = chunk_episode(np.asarray(ep.actions), chunk_size)
            obs = ep.observations
            obs_parts.append({k: v[:-1] for k, v in obs.items()} if isinstance(obs, dict) else obs[:-1])
            chunk_parts.append(chunks)
            valid_parts.append(valid)
            episode_parts.append(np.full(len(chunks), episode_index))
            episode_index += 1
    if isinstance(obs_parts[0], dict):
        observations: Any = {k: np.concatenate([o[k] for o in obs_parts]) for k in obs_parts[0]}
    else:
        observations = np.concatenate(obs_parts)
    return ChunkSamples(
        observations, np.concatenate(chunk_parts), np.concatenate(valid_parts), np.concatenate(episode_parts)
    )


def take_observations(observations: Any, index: np.ndarray) -> Any:
    """Rows ``index`` of an observation array, or of every array of a dict of them (Dict observation spaces)."""
    if isinstance(observations, dict):
        return {k: v[index] for k, v in observations.items()}
    return observations[index]


def split_episodes(
    samples: ChunkSamples, val_fraction: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Train / validation sample indices, holding out a ``val_fraction`` share of whole *episodes*."""
    episodes = np.unique(samples.episode)
    n_val = round(val_fraction * len(episodes)) if len(episodes) > 1 else 0
    val_episodes = rng.choice(episodes, size=n_val, replace=False) if n_val else np.array([], dtype=int)
    is_val = np.isin(samples.episode, val_episodes)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def batch_obs(observations: Any, index: np.ndarray, device: th.device | str = "cpu") -> Any:
    """Rows ``index`` of the samples' observations as tensors (a dict of them for Dict observations)."""
    rows = take_observations(observations, index)
    if isinstance(rows, dict):
        return {k: th.as_tensor(v, device=device) for k, v in rows.items()}
    return th.as_tensor(rows, device=device)
