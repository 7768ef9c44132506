"""Success-based reward, the same for every suite.

- ``reward="sparse"`` (default): ``r = 1`` on the inner step that first reaches success, and the episode
  terminates there; ``r = 0`` otherwise (the paper's 0/1 outcome reward).
- ``reward="dense"``: the suite's own shaped reward; the episode does not terminate on success.

Either way ``info["is_success"]`` carries the suite's success flag (Meta-World ``success``, robotics
``is_success``), so SB3's ``rollout/success_rate`` and :class:`sb3_dvla.ActionChunkWrapper` see it.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym

from sb3_dvla.envs.wrappers import success_flag

REWARDS = ("sparse", "dense")


class SuccessReward(gym.Wrapper):
    """Sparse 0/1 success reward with termination, or the env's dense reward; always sets ``info["is_success"]``.

    :param env: an env whose info reports ``success`` or ``is_success`` every step.
    :param reward: ``"sparse"`` or ``"dense"``.
    """

    def __init__(self, env: gym.Env, reward: str = "sparse") -> None:
        super().__init__(env)
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        self.reward = reward

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        flag = success_flag(info)
        if flag is None:
            raise ValueError("the wrapped env reports neither info['success'] nor info['is_success']")
        info = {**info, "is_success": flag}
        if self.reward == "sparse":
            return obs, float(flag), terminated or flag, truncated, info
        return obs, reward, terminated, truncated, info
