"""Collect scripted-expert demonstrations into a Minari dataset, crash-safe, resumable and appendable.

Protocol: the expert drives the *per-step* env ``gym.make(env_id, chunk_size=None, **env_kwargs)`` (sparse
reward by default, so an episode ends at its first success); episode ``i`` of a run resets with ``seed=s_i``
(``reset(seed=s)`` picks the task variation from the env's seed pool, see :mod:`sb3_dvla.envs.seeding`). Only
successful episodes are kept; the kept rate is reported and stored.

Crash safety: episodes are checkpointed to ``<root>/.staging/<dataset_id>/progress.pkl`` (written with an atomic
rename). The Minari dataset is built in the staging folder and moved into ``<root>/<dataset_id>`` with a rename
only when complete, so an interrupted run never leaves a dataset that ``minari.load_dataset`` opens. Running the
same command again resumes from the checkpoint; ``append=True`` extends an existing complete dataset.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_dvla.checkpoints import atomic_write_bytes

METADATA_KEY = "sb3_dvla"


@dataclass
class Progress:
    """What a run has done so far: attempted reset seeds and the kept episodes (as arrays)."""

    env_id: str
    env_kwargs: dict[str, Any]
    expert: str
    attempted: list[int] = field(default_factory=list)
    kept_seeds: list[int] = field(default_factory=list)
    variation_seeds: list[int] = field(default_factory=list)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    action_noise: float = 0.0  #: std of the Gaussian noise on the executed action (:func:`run_episode`)


@dataclass
class CollectResult:
    """Summary of a collection run."""

    dataset_id: str
    path: str
    attempted: int
    kept: int
    kept_rate: float
    total_steps: int


def default_dataset_id(env_id: str) -> str:
    """``sb3_dvla/MetaWorld-pick-place-v3`` -> ``sb3_dvla/metaworld-pick-place-v3/expert-v0`` (Minari's
    ``namespace/env_name/dataset-vN``)."""
    return f"sb3_dvla/{env_id.removeprefix('sb3_dvla/').lower()}/expert-v0"


@contextmanager
def minari_root(root: Path) -> Iterator[None]:
    """Point Minari at ``root`` for the duration (it reads ``MINARI_DATASETS_PATH`` on every call).

    The path is made absolute: Minari joins a relative one onto paths it already built from it.
    """
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def require_dataset(root: str | Path, dataset_id: str) -> Path:
    """``root / dataset_id`` if it holds a complete dataset.

    :raises FileNotFoundError: saying how to make it.
    """
    path = Path(root) / dataset_id
    if not (path / "data").is_dir():
        found = dataset_ids(dataset_id) if Path(dataset_id).is_dir() else []
        if found:  # a datasets folder (what `collect --out` wrote) given where an id belongs
            raise FileNotFoundError(
                f"{dataset_id!r} is a folder of datasets, not a dataset id: pass its folder as the root and an id "
                f"from it, e.g. `--root {dataset_id} --data {found[0]}` (ids there: {', '.join(found[:5])})"
            )
        raise FileNotFoundError(
            f"no dataset {dataset_id!r} under {root} (ids there: {', '.join(dataset_ids(root)[:5]) or 'none'}); "
            "collect it with `sb3-dvla collect`, or pass the folder it was collected into as the root"
        )
    return path


def dataset_ids(root: str | Path) -> list[str]:
    """The ids of the datasets stored under ``root`` (folders holding a ``data/`` folder), sorted."""
    root = Path(root)
    found = (p.parent.relative_to(root) for p in root.glob("**/data") if p.is_dir() and p.parent != root)
    return sorted(str(p) for p in found if not any(part.startswith(".") for part in p.parts))  # not .staging


def _stack(steps: list[Any]) -> Any:
    if isinstance(steps[0], dict):
        return {key: np.stack([s[key] for s in steps]) for key in steps[0]}
    return np.stack(steps)


class ExecutedActions:
    """What the env executes for each stored label of an episode with reset seed ``seed`` (DART noise).

    ``σ = action_noise > 0``: ``clip(a_t + ε_t, low, high)`` as float32, ``ε_t ~ N(0, σ² I)`` drawn in step order from
    ``numpy.random.default_rng(seed)``; ``σ = 0``: the label itself, unchanged. Collection and the replay of stored
    episodes (:mod:`sb3_dvla.data.views`) call the same object, so a replay executes the very actions the
    collection did.
    """

    def __init__(self, space: gym.spaces.Space, seed: int, action_noise: float) -> None:
        if action_noise > 0 and not isinstance(space, gym.spaces.Box):
            raise ValueError(f"action_noise needs a Box action space, got {space}")
        self.space, self.action_noise = space, float(action_noise)
        self.rng = np.random.default_rng(seed)

    def __call__(self, label: Any) -> Any:
        if self.action_noise <= 0:
            return label  # the expert's own array, as before the option existed
        assert isinstance(self.space, gym.spaces.Box)
        action = np.asarray(label, dtype=np.float32)
        noise = self.rng.normal(0.0, self.action_noise, action.shape)
        return np.clip(action + noise, self.space.low, self.space.high).astype(np.float32)


def run_episode(env: gym.Env, expert: Any, seed: int, action_noise: float = 0.0) -> tuple[dict[str, Any], bool, int]:
    """One expert episode: ``(arrays, success, variation seed)``; observations hold ``T + 1`` entries.

    With ``action_noise = σ > 0`` (DART, Laskey et al. 2017) the env executes
    ``clip(a*_t + ε_t, low, high)`` with ``ε_t ~ N(0, σ² I)`` drawn from ``numpy.random.default_rng(seed)``, while the
    episode stores the expert's own ``a*_t`` as the label: the demos then visit states near, but off, the expert's
    path, each labelled with the expert's correction.
    """
    obs, info = env.reset(seed=seed)
    variation = int(info.get("variation_seed", seed))  # envs without a seed pool: the reset seed itself
    expert.reset()
    execute = ExecutedActions(env.action_space, seed, action_noise)
    observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
    success = False
    while True:
        expert_action = expert.act(obs)
        action = np.asarray(expert_action, dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(execute(expert_action))
        observations.append(obs)
        actions.append(action)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        success |= bool(info.get("is_success", False))
        if terminated or truncated:
            break
    episode = dict(
        observations=_stack(observations),
        actions=np.stack(actions),
        rewards=np.asarray(rewards),
        terminations=np.asarray(terminations),
        truncations=np.asarray(truncations),
    )
    return episode, success, variation


def _save_progress(progress: Progress, path: Path) -> None:
    atomic_write_bytes(path, pickle.dumps(progress))  # a crash leaves the previous checkpoint intact


def _load_complete(root: Path, dataset_id: str) -> Progress | None:
    """An existing complete dataset as a Progress (for append), or None."""
    import minari

    if not (root / dataset_id).exists():
        return None
    with minari_root(root):
        dataset = minari.load_dataset(dataset_id)
    meta = json.loads(dataset.storage.metadata[METADATA_KEY])
    progress = Progress(
        meta["env_id"],
        meta["env_kwargs"],
        meta["expert"],
        meta["attempted_seeds"],
        meta["kept_seeds"],
        meta["variation_seeds"],
        action_noise=float(meta.get("action_noise", 0.0)),
    )
    for ep in dataset.iterate_episodes():
        progress.episodes.append(
            dict(
                observations=ep.observations,
                actions=ep.actions,
                rewards=ep.rewards,
                terminations=ep.terminations,
                truncations=ep.truncations,
            )
        )
    return progress


def _write_dataset(progress: Progress, root: Path, dataset_id: str, staging: Path) -> None:
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer
    from minari.namespace import create_namespace, list_local_namespaces

    build_root = staging / "build"
    shutil.rmtree(build_root, ignore_errors=True)
    buffers = [
        EpisodeBuffer(
            id=i,
            seed=seed,
            infos={},
            **{
                **ep,
                "rewards": list(ep["rewards"]),
                "terminations": list(ep["terminations"]),
                "truncations": list(ep["truncations"]),
            },
        )
        for i, (seed, ep) in enumerate(zip(progress.kept_seeds, progress.episodes, strict=True))
    ]
    env = gym.make(progress.env_id, **progress.env_kwargs)
    meta = dict(
        env_id=progress.env_id,
        env_kwargs=progress.env_kwargs,
        expert=progress.expert,
        attempted_seeds=progress.attempted,
        kept_seeds=progress.kept_seeds,
        variation_seeds=progress.variation_seeds,
        kept_rate=len(progress.kept_seeds) / max(len(progress.attempted), 1),
        action_noise=progress.action_noise,
        protocol="scripted expert on the per-step env (chunk_size=None); reset(seed=s) for each attempted seed s; "
        "only episodes with info['is_success'] at some step are kept; with action_noise > 0 the env executed "
        "clip(a + N(0, action_noise^2)) (numpy default_rng(reset seed)) and the stored actions are the expert's a",
    )
    with minari_root(build_root):
        dataset = minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            env=env,
            algorithm_name=progress.expert,
            author={"sb3_dvla"},
            description=f"Scripted-expert demonstrations for {progress.env_id} (see metadata key '{METADATA_KEY}').",
            data_format="hdf5",
        )
        dataset.storage.update_metadata({METADATA_KEY: json.dumps(meta)})
    env.close()
    final = root / dataset_id
    final.parent.mkdir(parents=True, exist_ok=True)
    with minari_root(root):
        namespace = dataset_id.split("/")[0]
        if namespace not in list_local_namespaces():
            create_namespace(namespace)
    old = staging / "old"
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(build_root / dataset_id, final)  # the dataset appears complete, or not at all
    shutil.rmtree(old, ignore_errors=True)


def _start_progress(checkpoint: Path, root: Path, dataset_id: str, fresh: Progress, append: bool) -> Progress:
    """An interrupted run's checkpoint (same env and kwargs), else the complete dataset to append to, else
    ``fresh``.

    :raises ValueError: if the checkpoint belongs to another env or kwargs.
    :raises FileExistsError: if the dataset exists and ``append`` is false.
    """
    if checkpoint.exists():  # an interrupted run: resume it
        with open(checkpoint, "rb") as f:
            progress: Progress = pickle.load(f)
        if (progress.env_id, progress.env_kwargs) != (fresh.env_id, fresh.env_kwargs):
            raise ValueError(
                f"{checkpoint} belongs to {progress.env_id} {progress.env_kwargs}; delete it or use another dataset_id"
            )
        _check_same_noise(getattr(progress, "action_noise", 0.0), fresh.action_noise, str(checkpoint))
        return progress
    existing = _load_complete(root, dataset_id)
    if existing is not None and not append:
        raise FileExistsError(f"{root / dataset_id} exists: pass append=True (--append) to extend it")
    if existing is not None:
        _check_same_noise(existing.action_noise, fresh.action_noise, str(root / dataset_id))
    return existing or fresh


def _check_same_noise(stored: float, asked: float, where: str) -> None:
    """:raises ValueError: when extending demos collected with another ``action_noise``."""
    if stored != asked:
        raise ValueError(
            f"{where} was collected with action_noise={stored}; extend it with the same value, or collect "
            f"action_noise={asked} into another dataset_id"
        )


def _seeds_to_attempt(attempted: Sequence[int], episodes: int, seeds: Sequence[int] | None) -> list[int]:
    """``seeds`` not attempted yet, or (no ``seeds``) the next ``episodes`` integers after the attempted ones."""
    done = set(attempted)
    if seeds is None:
        start = max(done, default=-1) + 1
        return list(range(start, start + episodes))
    return [int(s) for s in seeds if int(s) not in done]


def collect_demos(
    env_id: str,
    episodes: int,
    *,
    seeds: Sequence[int] | None = None,
    root: str | Path = "datasets",
    dataset_id: str | None = None,
    append: bool = False,
    env_kwargs: dict[str, Any] | None = None,
    checkpoint_every: int = 10,
    progress_bar: bool = True,
    action_noise: float = 0.0,
) -> CollectResult:
    """Run the scripted expert of ``env_id`` on ``episodes`` reset seeds and write a Minari dataset.

    :param env_id: a registered ``sb3_dvla/...`` id with an expert (:func:`sb3_dvla.experts.make_expert`).
    :param episodes: episodes to attempt in this run.
    :param seeds: reset seeds to attempt (default: the next ``episodes`` integers after those already attempted).
    :param root: Minari datasets root (the dataset lands in ``root/dataset_id``).
    :param dataset_id: default :func:`default_dataset_id`.
    :param append: extend an existing complete dataset instead of refusing to overwrite it.
    :param env_kwargs: extra ``gym.make`` kwargs (``reward``, ``seed_pool``, ``episode_steps``); ``chunk_size`` is
        always ``None`` (per-step data; chunks are cut at load time, :mod:`sb3_dvla.data.samples`).
    :param checkpoint_every: episodes between checkpoints.
    :param action_noise: ``σ`` of the Gaussian noise on the executed action, the labels staying the expert's
        (DART; :func:`run_episode`). Stored in the dataset's metadata; 0 (default): the expert's own actions.
    :raises FileExistsError: if the dataset exists and ``append`` is false.
    :raises ValueError: for a negative ``action_noise``, or one that differs from the dataset's or the
        interrupted run's being extended.
    """
    if action_noise < 0:
        raise ValueError(f"action_noise is a standard deviation and must be >= 0, got {action_noise}")
    from tqdm.auto import tqdm

    from sb3_dvla.experts import make_expert

    root = Path(root)
    dataset_id = dataset_id or default_dataset_id(env_id)
    kwargs = {**(env_kwargs or {}), "chunk_size": None}
    expert = make_expert(env_id)
    staging = root / ".staging" / dataset_id
    checkpoint = staging / "progress.pkl"
    fresh = Progress(env_id, kwargs, expert.name, action_noise=float(action_noise))
    progress = _start_progress(checkpoint, root, dataset_id, fresh, append)
    todo = _seeds_to_attempt(progress.attempted, episodes, seeds)
    env = gym.make(env_id, **kwargs)
    bar = tqdm(todo, desc=f"collect {env_id}", disable=not progress_bar)
    for i, seed in enumerate(bar):
        episode, success, variation = run_episode(env, expert, seed, progress.action_noise)
        progress.attempted.append(seed)
        if success:
            progress.kept_seeds.append(seed)
            progress.variation_seeds.append(variation)
            progress.episodes.append(episode)
        bar.set_postfix(kept=f"{len(progress.kept_seeds)}/{len(progress.attempted)}")
        if (i + 1) % checkpoint_every == 0:
            _save_progress(progress, checkpoint)
    env.close()
    return _finish(progress, checkpoint, root, dataset_id, staging)


def _finish(progress: Progress, checkpoint: Path, root: Path, dataset_id: str, staging: Path) -> CollectResult:
    """Write the dataset from the kept episodes, then drop the staging folder.

    :raises RuntimeError: if no episode was kept.
    """
    if not progress.episodes:
        raise RuntimeError(f"the expert succeeded in none of {len(progress.attempted)} episodes: no dataset written")
    _save_progress(progress, checkpoint)
    _write_dataset(progress, root, dataset_id, staging)
    shutil.rmtree(staging, ignore_errors=True)
    with suppress(OSError):
        os.removedirs(staging.parent)  # drop the now-empty staging folders, up to the first non-empty one
    kept = len(progress.kept_seeds)
    return CollectResult(
        dataset_id,
        str(root / dataset_id),
        len(progress.attempted),
        kept,
        kept / len(progress.attempted),
        int(sum(len(e["actions"]) for e in progress.episodes)),
    )
