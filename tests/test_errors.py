"""Bad input raises a ValueError that says what to change."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.utils import FloatSchedule

from sb3_dvla import DenoisingPath, DVLAPolicy, PathCodec

OBS = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
CHUNK = spaces.Box(-1.0, 1.0, (2, 2), dtype=np.float32)  # L = 4


def make(action_space=CHUNK, obs_space=OBS, **kwargs) -> DVLAPolicy:
    return DVLAPolicy(obs_space, action_space, FloatSchedule(3e-4), **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(action_space=spaces.Discrete(4)), "Box action space"),
        (dict(action_space=spaces.MultiDiscrete([3, 3])), "Box action space"),
        (dict(action_space=spaces.Box(-np.inf, np.inf, (2, 2))), "finite bounds"),
        (dict(denoising_steps=5), r"denoising_steps=5 exceeds the 4 action tokens"),
        (dict(denoising_steps={0: 2, 1: 9}), r"denoising_steps=9 exceeds"),
        (dict(denoising_steps=0), ">= 1"),
        (dict(n_bins=2**23, denoising_steps=4), r"exceeds 2\*\*24"),
        (dict(n_bins=1), "n_bins"),
        (dict(log_prob_mode="marginal"), "log_prob_mode"),
        (dict(temperature=0.0), "temperature"),
        (dict(confidence="token"), "confidence must be one of"),
        (dict(log_prob_reduction="max"), "log_prob_reduction must be one of"),
        (dict(schedule="exp"), "unknown schedule"),
        (dict(denoising_steps={"pick": 2}), "integer task ids"),
        (dict(denoising_steps={}), "empty"),
        (dict(use_sde=True), "use_sde"),
        (dict(share_features_extractor=False), "share_features_extractor"),
        (dict(token_grouping="pairs"), "token_grouping"),
        (dict(output_head="gaussian"), "output_head must be one of"),
    ],
)
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_codes_at_the_float32_limit_are_exact():
    codec = PathCodec(n_bins=2**22, max_steps=4)  # V·K = 2**24 exactly: the largest code is 2**24 - 1
    path = DenoisingPath(tokens=th.tensor([[2**22 - 1, 0, 12345]]), steps=th.tensor([[3, 3, 2]]))
    back = codec.decode(codec.encode(path))
    assert th.equal(back.tokens, path.tokens) and th.equal(back.steps, path.steps)
    with pytest.raises(ValueError, match=r"exceeds 2\*\*24"):
        PathCodec(n_bins=2**22 + 1, max_steps=4)


def test_bad_stored_actions_raise():
    policy = make(denoising_steps=2, n_bins=8)
    obs = th.zeros(3, 4)
    with pytest.raises(ValueError, match="not packed denoising paths"):
        policy.evaluate_actions(obs, th.full((3, 4), 0.5))  # env-scale actions, not path codes
    with pytest.raises(ValueError, match="not packed denoising paths"):
        policy.evaluate_actions(obs, th.full((3, 4), 16.0))  # step 2 with K_max = 2
    with pytest.raises(NotImplementedError, match="denoising paths"):
        policy.scale_action(np.zeros((1, 2, 2)))
    for bad in (np.full((3, 4), 0.5), np.full((3, 4), 16.0), np.full((3, 4), np.nan)):  # acting checks them too
        with pytest.raises(ValueError, match="not packed denoising paths"):
            policy.unscale_action(bad)


def test_per_task_steps_need_a_task_id():
    box = make(denoising_steps={0: 1, 1: 2})
    with pytest.raises(ValueError, match="task_slice"):
        box.predict(np.zeros(4, np.float32))
    unmapped = make(denoising_steps={0: 1, 1: 2}, task_slice=(0, 4))
    obs = np.zeros(4, np.float32)
    obs[3] = 1.0  # task 3 has no K and there is no default
    with pytest.raises(ValueError, match=r"task ids \[3\] have no entry"):
        unmapped.predict(obs)
    dict_obs = spaces.Dict({"state": OBS})
    keyed = make(obs_space=dict_obs, denoising_steps={0: 1, "default": 2})
    with pytest.raises(ValueError, match="task_key"):
        keyed.predict({"state": np.zeros(4, np.float32)})


def test_ppo_rejects_env_without_box_actions():
    with pytest.raises(ValueError, match="Box action space"):
        PPO("DVLAPolicy", gym.make("CartPole-v1"))
