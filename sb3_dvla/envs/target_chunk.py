"""A tiny env where only a working chunk head succeeds: emit the chunk named by the observation.

Shape legend: ``N`` tasks (targets), ``H`` horizon (= chunk length), ``D`` action dims, ``V`` bins.

Each episode draws a task ``n ∈ [0, N)``; the observation is its one-hot id (Box), or, with
``dict_obs=True``, ``{"task_id": one-hot, "noise": U(-1, 1)^3}``. Task ``n`` has a fixed random target chunk
``T_n ∈ [0, V)^{H×D}`` of bin indices (seeded by ``target_seed``). The episode lasts ``H`` inner steps; at step
``t`` the action ``a_t ∈ [-1, 1]^D`` is binned like :class:`sb3_dvla.diffusion.tokenizer.ActionTokenizer` and

    r_t = (1 / (H·D)) · #{d : bin(a_t^d) = T_n[t, d]},

so an episode's return is the fraction of correct tokens. ``info["is_success"]`` on the last step is
whether *every* token was right. A uniformly random policy succeeds with probability ``V^{-H·D}``.
Wrap with ``ActionChunkWrapper(env, chunk_size=H)`` to make the whole episode one decision.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_dvla.diffusion.tokenizer import ActionTokenizer


class TargetChunkEnv(gym.Env):
    """Copy the target chunk named by the observation.

    :param n_tasks: ``N``.
    :param horizon: ``H`` inner steps per episode.
    :param action_dim: ``D``.
    :param n_bins: ``V`` (must match the policy's ``n_bins``).
    :param target_seed: seed of the target chunks.
    :param dict_obs: Dict observations instead of a Box one-hot.
    """

    metadata = {"render_modes": []}  # noqa: RUF012  (gymnasium declares it as an instance attribute)

    def __init__(
        self,
        n_tasks: int = 4,
        horizon: int = 2,
        action_dim: int = 2,
        n_bins: int = 8,
        target_seed: int = 0,
        dict_obs: bool = False,
    ) -> None:
        self.n_tasks, self.horizon, self.action_dim, self.n_bins = n_tasks, horizon, action_dim, n_bins
        self.action_space = spaces.Box(-1.0, 1.0, (action_dim,), dtype=np.float32)
        one_hot = spaces.Box(0.0, 1.0, (n_tasks,), dtype=np.float32)
        self.observation_space: spaces.Space = (
            spaces.Dict({"task_id": one_hot, "noise": spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)})
            if dict_obs
            else one_hot
        )
        self.dict_obs = dict_obs
        self._tokenizer = ActionTokenizer(self.action_space, n_bins)
        self.targets = np.random.default_rng(target_seed).integers(0, n_bins, size=(n_tasks, horizon, action_dim))
        self._task = 0
        self._t = 0
        self._correct = 0

    def _obs(self) -> Any:
        one_hot = np.zeros(self.n_tasks, dtype=np.float32)
        one_hot[self._task] = 1.0
        if not self.dict_obs:
            return one_hot
        return {"task_id": one_hot, "noise": self.np_random.uniform(-1, 1, 3).astype(np.float32)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._task = int(self.np_random.integers(self.n_tasks))
        self._t = 0
        self._correct = 0
        return self._obs(), {"task": self._task}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        tokens = self._tokenizer.encode(np.asarray(action, dtype=np.float32).reshape(1, self.action_dim))
        correct = int((tokens == self.targets[self._task, self._t]).sum())
        self._correct += correct
        self._t += 1
        done = self._t >= self.horizon
        info: dict[str, Any] = {"task": self._task}
        if done:
            info["is_success"] = self._correct == self.horizon * self.action_dim
        return self._obs(), correct / (self.horizon * self.action_dim), done, False, info


def make_target_chunk(
    chunk_size: int | None = None, seed_pool: str | list[int] | None = None, **kwargs: Any
) -> gym.Env:
    """Entry point of ``sb3_dvla/TargetChunk*-v0``: the per-step env, chunked with ``chunk_size=H``, and drawing
    its reset seeds from a pool with ``seed_pool`` (as the suite envs do; the evaluation harness asks for "eval")."""
    from sb3_dvla.envs.compose import RegisteredSpec
    from sb3_dvla.envs.seeding import SeedPoolWrapper
    from sb3_dvla.envs.wrappers import ActionChunkWrapper

    env: gym.Env = TargetChunkEnv(**kwargs)
    if seed_pool is not None:
        env = SeedPoolWrapper(env, seed_pool)
    if chunk_size is not None:
        env = ActionChunkWrapper(env, chunk_size=chunk_size)
    return env if env is env.unwrapped else RegisteredSpec(env)
