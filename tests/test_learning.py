"""Only a working head succeeds on TargetChunk: every one of the L tokens must be right."""

from __future__ import annotations

import pytest
from stable_baselines3 import PPO

from sb3_dvla.evaluation import success_rate
from sb3_dvla.zoo import ppo_kwargs


@pytest.mark.parametrize("k", [1, 2, 4])
def test_ppo_learns_target_chunks(make_target_env, k):
    # 4 tasks, chunk 2 × 2 dims = 4 tokens of 8 bins: a random policy succeeds with probability 8^-4
    env = make_target_env(n_envs=8, seed=0)
    eval_env = make_target_env(n_envs=4, seed=1000)
    model = PPO(
        "DVLAPolicy",
        env,
        **ppo_kwargs("sb3_dvla/TargetChunk-v0"),
        seed=0,
        policy_kwargs=dict(n_bins=8, denoising_steps=k),
    )
    untrained = success_rate(model, eval_env, n_episodes=64)
    assert untrained <= 0.3, f"untrained policy already solves the task ({untrained}): the test could not fail"
    model.learn(8_000)
    trained = success_rate(model, eval_env, n_episodes=64)
    assert trained >= 0.9, f"K={k}: success {trained:.2f} after 8k decisions (untrained {untrained:.2f})"
