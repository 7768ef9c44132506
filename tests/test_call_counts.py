"""Each decision computes the observation features once, however many denoising passes it makes."""

from __future__ import annotations

from collections import Counter

import pytest
import torch as th
from stable_baselines3 import PPO


@pytest.mark.parametrize("k", [1, 2, 4])
def test_features_once_per_decision_in_rollout_and_once_per_sample_in_replay(make_target_env, k):
    env = make_target_env(n_envs=3, horizon=4, n_bins=16)
    policy = PPO("DVLAPolicy", env, n_steps=8, seed=0, policy_kwargs=dict(n_bins=16, denoising_steps=k)).policy
    calls: Counter[str] = Counter()
    rows: Counter[str] = Counter()

    def count(name: str):
        def hook(_module, inputs, _output) -> None:
            calls[name] += 1
            rows[name] += inputs[0].shape[0]

        return hook

    policy.features_extractor.register_forward_hook(count("features"))
    policy.denoiser.cond_proj.register_forward_hook(count("condition"))
    policy.denoiser.register_forward_hook(count("denoiser"))
    obs = th.as_tensor(env.reset())
    with th.no_grad():
        actions, _, _ = policy(obs)  # one batched decision for 3 envs
    assert calls == {"features": 1, "condition": 1, "denoiser": k} and rows["features"] == 3
    calls.clear()
    rows.clear()
    with th.no_grad():
        policy.evaluate_actions(obs, actions)  # replay: all K states of the 3 paths in one call
    assert calls == {"features": 1, "condition": 1, "denoiser": 1}
    assert rows["features"] == 3 and rows["denoiser"] == 3 * k
