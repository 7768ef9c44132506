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


def check_reward(reward: str) -> str:
    """``reward`` if it is one of :data:`REWARDS`.

    :raises ValueError: otherwise.
    """
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    return reward


def success_reward(success: Any, shaped: Any, reward: str) -> tuple[Any, Any]:
    """The reward rule of both backends, on scalars or arrays: ``(r, terminate)``.

    ``"sparse"``: ``r = 1[success]``, ``terminate = success``; ``"dense"``: ``r = shaped``, ``terminate = False``.
    """
    if reward == "sparse":
        return success * 1.0, success
    return shaped, success & False


class SuccessReward(gym.Wrapper):
    """Sparse 0/1 success reward with termination, or the env's dense reward; always sets ``info["is_success"]``.

    :param env: an env whose info reports ``success`` or ``is_success`` every step.
    :param reward: ``"sparse"`` or ``"dense"``.
    """

    def __init__(self, env: gym.Env, reward: str = "sparse") -> None:
        super().__init__(env)
        self.reward = check_reward(reward)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        flag = success_flag(info)
        if flag is None:
            raise ValueError("the wrapped env reports neither info['success'] nor info['is_success']")
        info = {**info, "is_success": flag}
        shaped, ends = success_reward(flag, reward, self.reward)
        return obs, float(shaped), bool(terminated or ends), truncated, info
