"""One wrapper stack for every suite: ``[Observation](ActionChunk(SeedPool(SuccessReward(TimeLimit(base)))))``.

The time limit and the success reward sit *inside* the chunk wrapper, so ``episode_steps`` counts inner
simulator steps and a chunk stops at the step that succeeds or truncates.

Why ``episode_steps`` and not ``max_episode_steps``: ``gym.make(id, max_episode_steps=N)`` is consumed by
gymnasium itself, which wraps a ``TimeLimit`` *outside* the chunk wrapper, counting chunks. Registered
``sb3_dvla/...`` ids therefore take ``episode_steps=``, which reaches the factory.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
from gymnasium.wrappers import TimeLimit

from sb3_dvla.envs.seeding import SeedPoolSpec, SeedPoolWrapper
from sb3_dvla.envs.success import SuccessReward
from sb3_dvla.envs.wrappers import ActionChunkWrapper


class RegisteredSpec(gym.Wrapper):
    """Top of a composed stack: reports the registered id's spec as it is.

    gymnasium sets the registered spec (with the user's kwargs) on the unwrapped env; every wrapper in between
    would otherwise add itself to ``spec.additional_wrappers``, and ``gym.make(env.spec)`` (Minari's
    ``recover_environment``, SB3/zoo reloads) would wrap the factory's own stack a second time.
    """

    @property
    def spec(self):  # type: ignore[no-untyped-def, override]
        return self.unwrapped.spec


def check_episode_steps(episode_steps: int) -> int:
    """``episode_steps`` as an int ``>= 1``.

    :raises ValueError: otherwise.
    """
    if int(episode_steps) != episode_steps or episode_steps < 1:
        raise ValueError(f"episode_steps must be an integer >= 1, got {episode_steps!r}")
    return int(episode_steps)


def compose(
    base: gym.Env,
    *,
    chunk_size: int | None,
    reward: str,
    episode_steps: int,
    seed_pool: SeedPoolSpec | None,
    observation: Callable[[gym.Env], gym.Env] | None = None,
) -> gym.Env:
    """Wrap a base env whose ``reset(seed=v)`` selects variation ``v``.

    :param base: the unwrapped suite env (no time limit of its own).
    :param chunk_size: ``H >= 1`` inner steps per action, or ``None`` for the unchunked per-step env (data
        collection, per-step baselines such as a Gaussian ``MlpPolicy``).
    :param reward: ``"sparse"`` or ``"dense"`` (see :mod:`sb3_dvla.envs.success`).
    :param episode_steps: inner-step limit of an episode.
    :param seed_pool: ``"train"``, ``"validation"``, ``"test"`` or a list of variation seeds; ``None``: no seed
        pool (the base env chooses its own variations, e.g. Farama's env on EnvPool's streams).
    :param observation: a wrapper put outside the chunk wrapper (an observation mode of
        :mod:`sb3_dvla.envs.observations`: one frame per decision), or ``None``.
    :raises ValueError: for a chunk size < 1, an episode limit < 1, an unknown reward or an empty pool.
    """
    env: gym.Env = TimeLimit(base, max_episode_steps=check_episode_steps(episode_steps))
    env = SuccessReward(env, reward)
    if seed_pool is not None:
        env = SeedPoolWrapper(env, seed_pool)
    if chunk_size is not None:
        env = ActionChunkWrapper(env, chunk_size=chunk_size)
    if observation is not None:
        env = observation(env)
    return RegisteredSpec(env)
