from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from sb3_dvla import ActionChunkWrapper


class CountingEnv(gym.Env):
    """Reward = step index; raises if stepped past its own limit (like Meta-World); success from step `succeed_at`."""

    def __init__(
        self, limit: int = 10, terminate_at: int | None = None, succeed_at: int | None = None, key: str = "success"
    ) -> None:
        self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (1,), dtype=np.float32)
        self.limit, self.terminate_at, self.succeed_at, self.key = limit, terminate_at, succeed_at, key
        self.t = 0
        self.actions: list[np.ndarray] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        if self.t >= self.limit:
            raise RuntimeError("stepped past the episode limit")
        self.actions.append(np.asarray(action))
        self.t += 1
        info: dict[str, Any] = {}
        if self.succeed_at is not None:
            info[self.key] = float(self.t == self.succeed_at)
        terminated = self.terminate_at is not None and self.t >= self.terminate_at
        return np.array([self.t], np.float32), float(self.t), terminated, self.t >= self.limit, info


def test_chunk_executes_H_steps_in_order_and_sums_reward():
    inner = CountingEnv(limit=100)
    env = ActionChunkWrapper(inner, chunk_size=4)
    assert env.action_space.shape == (4, 3)
    env.reset()
    chunk = np.arange(12, dtype=np.float32).reshape(4, 3) / 12
    obs, reward, _, _, info = env.step(chunk)
    assert reward == 1 + 2 + 3 + 4 and info["chunk_steps"] == 4 and obs[0] == 4
    np.testing.assert_array_equal(np.stack(inner.actions), chunk)
    env.step(chunk.reshape(-1))  # flat actions are accepted
    assert inner.t == 8
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5))


def test_stops_at_truncation_without_stepping_past_the_limit():
    # limit 10 = 2 full chunks of 4 + 2 steps: the third chunk must stop after 2 inner steps
    env = ActionChunkWrapper(CountingEnv(limit=10), chunk_size=4)
    env.reset()
    results = [env.step(np.zeros((4, 3))) for _ in range(3)]
    _, reward, terminated, truncated, info = results[-1]
    assert truncated and not terminated
    assert info["chunk_steps"] == 2 and reward == 9 + 10
    assert [r[4]["chunk_steps"] for r in results] == [4, 4, 2]


def test_stops_at_termination_and_with_gymnasium_time_limit():
    env = ActionChunkWrapper(CountingEnv(limit=100, terminate_at=6), chunk_size=4)
    env.reset()
    env.step(np.zeros((4, 3)))
    _, reward, terminated, _, info = env.step(np.zeros((4, 3)))
    assert terminated and info["chunk_steps"] == 2 and reward == 5 + 6
    limited = ActionChunkWrapper(TimeLimit(CountingEnv(limit=100), max_episode_steps=5), chunk_size=4)
    limited.reset()
    limited.step(np.zeros((4, 3)))
    _, _, _, truncated, info = limited.step(np.zeros((4, 3)))
    assert truncated and info["chunk_steps"] == 1


@pytest.mark.parametrize("key", ["success", "is_success"])
def test_success_propagates_as_is_success(key):
    env = ActionChunkWrapper(CountingEnv(limit=100, succeed_at=2, key=key), chunk_size=4)
    env.reset()
    _, _, _, _, info = env.step(np.zeros((4, 3)))
    # success at inner step 2 only: the chunk saw it, the last inner step (4) did not
    assert info["chunk_any_success"] is True and info["is_success"] is False
    env2 = ActionChunkWrapper(CountingEnv(limit=100, succeed_at=4, key=key), chunk_size=4)
    env2.reset()
    assert env2.step(np.zeros((4, 3)))[4]["is_success"] is True
    plain = ActionChunkWrapper(CountingEnv(limit=100), chunk_size=2)
    plain.reset()
    assert "is_success" not in plain.step(np.zeros((2, 3)))[4]


def test_bad_input_raises():
    with pytest.raises(ValueError, match="chunk_size"):
        ActionChunkWrapper(CountingEnv(), chunk_size=0)
    discrete = CountingEnv()
    discrete.action_space = spaces.Discrete(3)
    with pytest.raises(ValueError, match="1-D Box"):
        ActionChunkWrapper(discrete, chunk_size=2)
