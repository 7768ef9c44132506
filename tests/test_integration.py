"""SB3 machinery a user reaches for works unchanged with DVLAPolicy."""

from __future__ import annotations

import numpy as np
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dvla import DVLAPolicy


def test_callbacks_tensorboard_and_progress_bar(make_target_env, tmp_path):
    env = make_target_env(n_envs=2)
    eval_cb = EvalCallback(
        make_target_env(n_envs=1, seed=99),
        n_eval_episodes=4,
        eval_freq=32,
        log_path=str(tmp_path / "eval"),
        best_model_save_path=str(tmp_path / "best"),
    )
    ckpt_cb = CheckpointCallback(save_freq=32, save_path=str(tmp_path / "ckpt"))
    model = PPO(
        "DVLAPolicy",
        env,
        n_steps=32,
        batch_size=32,
        seed=0,
        tensorboard_log=str(tmp_path / "tb"),
        policy_kwargs=dict(n_bins=8),
    )
    model.learn(128, callback=[eval_cb, ckpt_cb], progress_bar=True)
    evaluations = np.load(tmp_path / "eval" / "evaluations.npz")
    assert evaluations["results"].shape[0] >= 2
    assert (tmp_path / "best" / "best_model.zip").exists()
    assert len(list((tmp_path / "ckpt").glob("*.zip"))) >= 2
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert "rollout/success_rate" in model.logger.name_to_value or len(model.ep_success_buffer) > 0


def test_a2c_and_vecnormalize(make_target_env):
    env = VecNormalize(make_target_env(n_envs=2, dict_obs=True), norm_reward=False)
    model = A2C(
        "DVLAPolicy", env, n_steps=8, seed=0, policy_kwargs=dict(n_bins=8, denoising_steps={0: 1, "default": 2})
    )
    assert isinstance(model.policy, DVLAPolicy)
    model.learn(64)
    assert model.num_timesteps == 64
