"""Shared fixtures: small chunked envs built from the package's own test env."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

import sb3_dvla  # noqa: F401  (registers the policy alias and env ids)
from sb3_dvla import ActionChunkWrapper

MakeEnv = Callable[..., VecEnv]
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def benchmarks_on_path() -> Iterator[Path]:
    """``benchmarks/`` and ``benchmarks/probes/`` importable for one test module (their scripts import each other
    as top-level modules)."""
    folders = [str(BENCHMARKS / "probes"), str(BENCHMARKS)]
    sys.path[:0] = folders
    yield BENCHMARKS
    for folder in folders:
        sys.path.remove(folder)


@pytest.fixture
def make_target_env() -> MakeEnv:
    """``make_target_env(n_envs=2, dict_obs=False, seed=0, **env_kwargs)``: chunked TargetChunk VecEnv."""

    def make(n_envs: int = 2, dict_obs: bool = False, seed: int = 0, **env_kwargs: object) -> VecEnv:
        horizon = int(env_kwargs.get("horizon", 2))  # type: ignore[call-overload]
        env_id = "sb3_dvla/TargetChunkDict-v0" if dict_obs else "sb3_dvla/TargetChunk-v0"
        return make_vec_env(
            env_id,
            n_envs=n_envs,
            seed=seed,
            env_kwargs=env_kwargs,
            wrapper_class=ActionChunkWrapper,
            wrapper_kwargs=dict(chunk_size=horizon),
        )

    return make
