"""The denoiser's analytic FLOP count is what torch's own counter measures, pass by pass and per decision."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from torch.utils.flop_counter import FlopCounterMode

import sb3_dvla  # noqa: F401  (registers the policy and env ids)
from sb3_dvla.diffusion.denoiser import Denoiser


def counted(fn) -> int:  # type: ignore[no-untyped-def]
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(),
        dict(group_size=4, n_cond_tokens=2, embed_dim=32, n_layers=3),
        dict(group_size=8, n_heads=8),
        dict(group_size=4, output_head="ordinal"),
    ],
)
def test_pass_and_condition_flops_match_torch_counter(kwargs):
    denoiser = Denoiser(features_dim=39, n_tokens=32, n_bins=16, **kwargs)
    batch = 5
    cond = denoiser.condition(th.randn(batch, 39))
    x = th.randint(0, 17, (batch, 32))
    assert counted(lambda: denoiser(cond, x)) == denoiser.pass_flops(batch)
    assert counted(lambda: denoiser.condition(th.randn(batch, 39))) == denoiser.condition_flops(batch)


@pytest.mark.parametrize("k", [1, 2, 4])
def test_a_decision_costs_one_condition_and_k_passes(k):
    model = PPO("DVLAPolicy", gym.make("sb3_dvla/MetaWorld-reach-v3"), policy_kwargs=dict(denoising_steps=k))
    obs = np.stack([model.observation_space.sample() for _ in range(3)])
    denoiser = model.policy.denoiser
    expected = denoiser.condition_flops(3) + k * denoiser.pass_flops(3)
    assert counted(lambda: model.predict(obs, deterministic=True)) == expected
