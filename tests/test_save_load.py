"""save -> load keeps deterministic actions and every policy kwarg, and learning continues."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

from sb3_dvla import DVLAPolicy, ScaledLRAdamW

KWARGS = dict(
    n_bins=16,
    denoising_steps={0: 1, 1: 2, "default": 4},
    log_prob_mode="final_step",
    temperature=0.8,
    choice_temperature=0.5,
    confidence="sampled",
    log_prob_reduction="mean",
    schedule="linear",
    embed_dim=32,
    n_layers=1,
    n_heads=2,
    n_cond_tokens=2,
    token_grouping="token",
    output_head="ordinal",
    detach_value_input=True,
    value_net_arch=(16, 8),
    value_learning_rate=1e-2,
    optimizer_class=ScaledLRAdamW,
    task_key="task_id",
    task_slice=(0, 4),
)


def test_save_load_round_trip(make_target_env, tmp_path):
    env = make_target_env(n_envs=2, horizon=4, n_bins=16)
    model = PPO("DVLAPolicy", env, n_steps=16, batch_size=32, seed=0, policy_kwargs=KWARGS)
    model.learn(32)
    obs = env.reset()
    before, _ = model.predict(obs, deterministic=True)
    assert before.shape == (2, 4, 2)
    model.save(tmp_path / "model.zip")

    loaded = PPO.load(tmp_path / "model.zip", env=env)
    assert isinstance(loaded.policy, DVLAPolicy)
    params = loaded.policy._get_constructor_parameters()
    for key, value in KWARGS.items():
        assert params[key] == value, key
    after, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, after)
    for a, b in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        assert th.equal(a, b)

    loaded.learn(32, reset_num_timesteps=False)
    assert loaded.num_timesteps == 64
    # policy-only save/load too
    model.policy.save(tmp_path / "policy.pt")
    policy = DVLAPolicy.load(tmp_path / "policy.pt")
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], before)


def test_predict_single_obs_and_bounds(make_target_env):
    env = make_target_env(n_envs=1, horizon=4, n_bins=16)
    model = PPO("DVLAPolicy", env, n_steps=16, seed=0, policy_kwargs=dict(n_bins=16, denoising_steps=2))
    single = env.observation_space.sample()
    action, _ = model.predict(single, deterministic=True)
    assert action.shape == (4, 2) and env.action_space.contains(action)
    # bin centres of 16 bins on [-1, 1]
    assert np.allclose((action + 1) / (2 / 16) - 0.5, np.round((action + 1) / (2 / 16) - 0.5), atol=1e-5)
    stochastic = {model.predict(single)[0].tobytes() for _ in range(10)}
    assert len(stochastic) > 1


def test_every_committed_sft_zip_loads_and_acts():
    """Zips saved before the package layout changed (their policy_kwargs name sb3_dvla.training.ScaledLRAdamW
    or nothing) still load and predict."""
    from pathlib import Path

    import numpy as np
    from stable_baselines3 import PPO

    zips = sorted((Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "sft").glob("*.zip"))
    assert len(zips) >= 5
    for path in zips:
        model = PPO.load(path, device="cpu")
        action, _ = model.predict(model.observation_space.sample(), deterministic=True)
        assert action.shape == model.action_space.shape and np.all(np.abs(action) <= 1), path.name


def test_zips_from_before_the_layout_change_find_the_optimizer():
    """RL zips pickle ``optimizer_class`` by reference, as ``sb3_dvla.training.ScaledLRAdamW`` before the move."""
    import pickle

    from sb3_dvla import ScaledLRAdamW

    assert pickle.loads(b"csb3_dvla.training\nScaledLRAdamW\n.") is ScaledLRAdamW


def test_weights_of_another_layout_fail_with_how_to_retrain(make_target_env, tmp_path):
    """A zip whose tensors do not fit (e.g. written by another version) says how to retrain, not just the keys."""
    import shutil
    import zipfile

    import pytest

    model = PPO("DVLAPolicy", make_target_env(), policy_kwargs=dict(n_bins=8))
    model.save(tmp_path / "ok.zip")
    with zipfile.ZipFile(tmp_path / "ok.zip") as archive:
        archive.extractall(tmp_path / "ok")
    state = th.load(tmp_path / "ok" / "policy.pth", weights_only=True)
    state["denoiser.renamed_layer.weight"] = state.pop("denoiser.cond_proj.weight")
    th.save(state, tmp_path / "ok" / "policy.pth")
    shutil.make_archive(str(tmp_path / "other"), "zip", tmp_path / "ok")
    with pytest.raises(RuntimeError, match=r"(?s)denoiser.cond_proj.weight.*retrain.*sb3-dvla sft"):
        PPO.load(tmp_path / "other.zip")


def _compiled_predict_matches_eager(make_target_env, tmp_path, **compile_kwargs) -> None:
    env = make_target_env(n_envs=2, horizon=4, n_bins=16)
    model = PPO("DVLAPolicy", env, n_steps=8, seed=0, policy_kwargs=dict(n_bins=16, denoising_steps=2))
    obs = env.reset()
    keys = set(model.policy.state_dict())
    eager = model.predict(obs, deterministic=True)[0]
    calls: list[int] = []
    model.policy.denoiser.register_forward_hook(lambda _m, _i, _o: calls.append(1))
    assert model.policy.compile_predict(**compile_kwargs) is model.policy
    assert np.array_equal(model.predict(obs, deterministic=True)[0], eager)
    assert set(model.policy.state_dict()) == keys  # the compiled module is not a submodule
    with th.no_grad():
        model.policy(th.as_tensor(obs))  # rollouts stay on the eager network (its hook fires)
    assert calls
    model.save(tmp_path / "m.zip")
    assert np.array_equal(PPO.load(tmp_path / "m.zip").predict(obs, deterministic=True)[0], eager)


def test_compile_predict_is_wired_to_predict_only(make_target_env, tmp_path):
    # backend "eager": dynamo traces the denoiser but runs torch's own kernels (fast; checks the wiring)
    _compiled_predict_matches_eager(make_target_env, tmp_path, backend="eager")


@pytest.mark.slow
def test_compile_predict_with_inductor_gives_the_same_greedy_actions(make_target_env, tmp_path):
    _compiled_predict_matches_eager(make_target_env, tmp_path)
