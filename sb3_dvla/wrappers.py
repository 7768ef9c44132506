"""Gymnasium wrappers: action chunking.

Shape legend: ``H`` chunk length, ``D`` inner action dims.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces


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
      (Meta-World raises if stepped past its limit), and ``info["chunk_steps"]`` says how many ran;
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
        if int(chunk_size) != chunk_size or chunk_size < 1:
            raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
        self.chunk_size = int(chunk_size)
        self.inner_dim = int(env.action_space.shape[0])
        inner = env.action_space
        self.action_space = spaces.Box(
            low=np.tile(inner.low, (self.chunk_size, 1)),
            high=np.tile(inner.high, (self.chunk_size, 1)),
            dtype=inner.dtype,  # type: ignore[arg-type]
        )

    def step(self, action: np.ndarray) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        chunk = np.asarray(action)
        shape = (self.chunk_size, self.inner_dim)
        if chunk.size != self.chunk_size * self.inner_dim:
            raise ValueError(f"expected an action chunk of shape {shape}, got {chunk.shape}")
        chunk = chunk.reshape(shape)
        total = 0.0
        any_success: bool | None = None
        for h in range(self.chunk_size):
            obs, reward, terminated, truncated, info = self.env.step(chunk[h])
            total += float(reward)
            flag = success_flag(info)
            if flag is not None:
                any_success = bool(any_success) or flag
            if terminated or truncated:
                break
        info = dict(info)
        info["chunk_steps"] = h + 1
        if any_success is not None:
            info["is_success"] = bool(success_flag(info))
            info["chunk_any_success"] = any_success
        return obs, total, terminated, truncated, info
