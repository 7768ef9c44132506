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


def test_set_training_mode_switches_every_module_and_skips_an_unchanged_mode(make_target_env, monkeypatch):
    env = make_target_env(n_envs=1, horizon=4, n_bins=16)
    model = PPO("DVLAPolicy", env, n_steps=8, seed=0, policy_kwargs=dict(n_bins=16))
    policy = model.policy
    for mode in (True, False, True):
        policy.set_training_mode(mode)
        assert all(m.training is mode for m in policy.modules())
    walks: list[bool] = []
    original = th.nn.Module.train
    monkeypatch.setattr(th.nn.Module, "train", lambda self, mode=True: walks.append(mode) or original(self, mode))
    policy.set_training_mode(False)  # a change: one walk over the modules
    assert walks and not any(walks)
    walks.clear()
    model.predict(env.reset(), deterministic=True)  # SB3's predict asks for eval mode again: nothing to do
    policy.set_training_mode(False)
    assert walks == []
    policy.set_training_mode(True)  # PPO.train's switch still reaches every module
    assert walks and all(m.training for m in policy.modules())
