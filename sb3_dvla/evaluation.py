"""Success-rate measurement on top of SB3's ``evaluate_policy``."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv


def success_rate(model: BaseAlgorithm, env: VecEnv, n_episodes: int = 100, deterministic: bool = True) -> float:
    """Fraction of ``n_episodes`` whose final ``info["is_success"]`` is true (success at the end of the episode).

    :raises ValueError: if the env never reports ``is_success``.
    """
    successes: list[bool] = []

    def record(local_vars: dict, _globals: dict) -> None:
        if local_vars["done"]:
            info = local_vars["info"]
            if "is_success" not in info:
                raise ValueError("the env reports no info['is_success']; wrap it with sb3_dvla.ActionChunkWrapper")
            successes.append(bool(info["is_success"]))

    evaluate_policy(model, env, n_eval_episodes=n_episodes, deterministic=deterministic, callback=record)
    return float(np.mean(successes))
