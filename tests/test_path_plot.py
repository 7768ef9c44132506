"""The denoising-path picture: what it traces is the path's own replayed log-prob, token by token."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

from sb3_dvla.diffusion.path import DenoisingPath
from sb3_dvla.path_plot import plot_path, trace_path


@pytest.mark.parametrize("k", [1, 2, 4])
def test_trace_matches_the_replay_and_the_plot_is_written(make_target_env, tmp_path, k):
    env = make_target_env(n_envs=1, horizon=4, n_bins=8)
    model = PPO("DVLAPolicy", env, seed=0, policy_kwargs=dict(n_bins=8, denoising_steps=k, temperature=1.3))
    obs = env.observation_space.sample()
    th.manual_seed(0)
    trace = trace_path(model.policy, obs)
    assert trace.n_steps == k and sorted(set(trace.steps.tolist())) == list(range(k))
    assert np.all(trace.token_prob <= trace.confidence + 1e-6)  # the drawn token's p is at most the max
    path = DenoisingPath(th.as_tensor(trace.tokens)[None], th.as_tensor(trace.steps)[None])
    codes = model.policy.codec.encode(path)
    obs_t = model.policy.obs_to_tensor(obs)[0]
    with th.no_grad():
        replayed = model.policy.replay(obs_t, codes).log_prob
    assert float(np.log(trace.token_prob).sum()) == pytest.approx(float(replayed), abs=1e-4)
    np.testing.assert_allclose(trace.chunk, model.policy.tokenizer.decode(trace.tokens[None])[0])
    greedy = trace_path(model.policy, obs, deterministic=True)
    np.testing.assert_allclose(greedy.chunk, model.predict(obs, deterministic=True)[0].reshape(greedy.chunk.shape))
    plot_path(trace, str(tmp_path / "path.png"), title="test")
    assert (tmp_path / "path.png").stat().st_size > 10_000
