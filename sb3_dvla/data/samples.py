"""Chunked ``(observation, action chunk)`` samples from Minari demonstration datasets, for SFT.

Shape legend: ``N`` samples, ``H`` chunk length, ``D`` action dims.

An episode with ``T`` actions ``a_0 .. a_{T-1}`` gives ``T`` samples ``(o_t, [a_t, ..., a_{t+H-1}])``. Chunks that
run past the episode end are padded by repeating ``a_{T-1}`` and ``valid[t, h]`` marks the real steps, so a loss
can ignore the padding.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import torch as th

from sb3_dvla.data.collect import METADATA_KEY, minari_root, require_dataset
from sb3_dvla.data.views import View, viewed_episodes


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


def _episodes(
    dataset_id: str, root: str | Path, max_episodes: int | None, view: View | None
) -> Iterator[tuple[Any, Any]]:
    """``(episode, its T + 1 observations)`` of a dataset's first ``max_episodes`` episodes: the stored ones, or
    ``view``'s (:func:`sb3_dvla.data.views.viewed_episodes`)."""
    import minari

    require_dataset(root, dataset_id)
    with minari_root(Path(root)):
        dataset = minari.load_dataset(dataset_id)
    indices = dataset.episode_indices[:max_episodes]
    if view is None or view.is_stored:
        yield from ((ep, ep.observations) for ep in dataset.iterate_episodes(indices))
        return
    meta = json.loads(dataset.storage.metadata[METADATA_KEY])
    yield from viewed_episodes(dataset, meta, root, dataset_id, view, indices)


def load_chunk_samples(
    dataset_ids: Sequence[str],
    chunk_size: int,
    root: str | Path = "datasets",
    max_episodes: int | None = None,
    view: View | None = None,
) -> ChunkSamples:
    """Cut every episode of the given datasets into chunks (multi-task: concatenate several datasets).

    :param max_episodes: use only the first ``max_episodes`` episodes of each dataset (e.g. 10 demos per task).
    :param view: see the demos through another observation mode (camera images, instructions): the episodes are
        replayed and their views cached (:mod:`sb3_dvla.data.views`); ``None``: the stored observations.

    :raises FileNotFoundError: for a dataset that is not in ``root``.
    :raises sb3_dvla.data.views.ReplayDivergence: if a stored episode no longer replays (re-collect it).
    """
    obs_parts: list[Any] = []
    chunk_parts, valid_parts, episode_parts = [], [], []
    episode_index = 0
    for dataset_id in dataset_ids:
        for ep, obs in _episodes(dataset_id, root, max_episodes, view):
            chunks, valid = chunk_episode(np.asarray(ep.actions), chunk_size)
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


def channels_first(observations: Any, space: gym.spaces.Space) -> Any:
    """Samples' channel-last image keys ``(N, s, s, c)`` transposed to ``(N, c, s, s)`` where ``space`` (a
    model's, after SB3's ``VecTransposeImage``) holds them channel-first; everything else as it is."""
    if not isinstance(observations, dict) or not isinstance(space, gym.spaces.Dict):
        return observations
    out = dict(observations)
    for key, value in observations.items():
        shape = space[key].shape if key in space.spaces else None
        last = shape is not None and len(shape) == 3 and value.shape[1:] == (*shape[1:], shape[0])
        if value.ndim == 4 and last and value.shape[1:] != shape:
            out[key] = np.ascontiguousarray(value.transpose(0, 3, 1, 2))
    return out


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
