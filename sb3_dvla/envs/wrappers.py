"""Gymnasium wrappers: action chunking.

Shape legend: ``H`` chunk length, ``D`` inner action dims.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def check_chunk_size(chunk_size: int) -> int:
    """``chunk_size`` as an int ``H >= 1``.

    :raises ValueError: otherwise.
    """
    if int(chunk_size) != chunk_size or chunk_size < 1:
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    return int(chunk_size)


def success_flag(info: dict[str, Any]) -> bool | None:
    """The success flag of one step's info: ``is_success`` (gymnasium-robotics, SB3), else ``success``
    (Meta-World), else ``None`` when the env reports neither."""
    for key in ("is_success", "success"):
        if key in info:
            return bool(info[key])
    return None


class ActionChunkWrapper(gym.Wrapper):
    """One outer step executes a chunk of ``H`` inner actions.

    - action space: ``Box(H, D)`` with the inner bounds tiled over time; flat ``(H·D,)`` actions are accepted;
    - reward: ``Σ_h r_h`` over the inner steps actually executed;
    - the chunk stops early on termination or truncation: no inner step is taken past the end of an episode
      (Meta-World raises if stepped past its limit), ``info["chunk_steps"]`` says how many ran and
      ``info["inner_steps"]`` how many the episode has run so far (Monitor it for env-step learning curves);
    - ``info`` is the last inner step's info, plus ``is_success`` (the last executed inner step's
      ``is_success``/``success``) and ``chunk_any_success`` (whether any inner step of the chunk succeeded),
      when the inner env reports success.

    Put time limits *inside* this wrapper (``gym.make`` does) so they count inner steps.

    :param env: an env with a bounded or unbounded ``Box(D)`` action space.
    :param chunk_size: ``H >= 1``.
    """

    def __init__(self, env: gym.Env, chunk_size: int) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, spaces.Box) or len(env.action_space.shape) != 1:
            raise ValueError(f"ActionChunkWrapper needs a 1-D Box action space (D,), got {env.action_space!r}")
        self.chunk_size = check_chunk_size(chunk_size)
        self._last_obs: Any = None
        self._inner_steps = 0
        self.inner_dim = int(env.action_space.shape[0])
        inner = env.action_space
        self.action_space = spaces.Box(
            low=np.tile(inner.low, (self.chunk_size, 1)),
            high=np.tile(inner.high, (self.chunk_size, 1)),
            dtype=inner.dtype,  # type: ignore[arg-type]
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = obs
        self._inner_steps = 0
        return obs, info

    def step(self, action: np.ndarray) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        chunk = np.asarray(action)
        shape = (self.chunk_size, self.inner_dim)
        if chunk.size != self.chunk_size * self.inner_dim:
            raise ValueError(f"expected an action chunk of shape {shape}, got {chunk.shape}")
        chunk = chunk.reshape(shape)
        _, *result = self.step_with(lambda h, _obs: chunk[h])
        return tuple(result)  # type: ignore[return-value]

    def step_with(
        self, act: Callable[[int, Any], np.ndarray]
    ) -> tuple[np.ndarray, Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """One chunk whose inner actions come from ``act(h, obs)``, closed loop (e.g. a scripted expert).

        :return: the executed ``(h, D)`` actions (``h = info["chunk_steps"]``) followed by the usual
            ``obs, reward, terminated, truncated, info`` of :meth:`step`.
        """
        obs = self._last_obs
        executed = []
        total = 0.0
        any_success: bool | None = None
        for h in range(self.chunk_size):
            action = np.asarray(act(h, obs))
            executed.append(action)
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            flag = success_flag(info)
            if flag is not None:
                any_success = bool(any_success) or flag
            if terminated or truncated:
                break
        self._last_obs = obs
        self._inner_steps += h + 1
        info = dict(info)
        info["chunk_steps"] = h + 1
        info["inner_steps"] = self._inner_steps
        if any_success is not None:
            info["is_success"] = bool(success_flag(info))
            info["chunk_any_success"] = any_success
        return np.stack(executed), obs, total, terminated, truncated, info
