"""Replaying every stored path gives the rollout's log-prob: the first PPO minibatch has ratio exactly 1."""

from __future__ import annotations

import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList

from sb3_dvla import DVLAPolicy


def collect(model: PPO) -> None:
    """One rollout into model.rollout_buffer, exactly as learn() does it."""
    _, callback = model._setup_learn(model.n_steps * model.n_envs, CallbackList([]))
    callback.on_training_start(locals(), globals())
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)


def max_replay_error(model: PPO) -> float:
    policy = model.policy
    policy.set_training_mode(True)  # replay runs in training mode, as in PPO.train()
    errors = []
    with th.no_grad():
        for batch in model.rollout_buffer.get(batch_size=16):
            _, log_prob, entropy = policy.evaluate_actions(batch.observations, batch.actions)
            assert log_prob.shape == batch.old_log_prob.shape and entropy.shape == log_prob.shape
            errors.append((log_prob - batch.old_log_prob).abs().max().item())
    return max(errors)


CASES = {
    "K=1": dict(denoising_steps=1),
    "K=2": dict(denoising_steps=2),
    "K=4": dict(denoising_steps=4),
    "K=8": dict(denoising_steps=8),
    "mixed K": dict(denoising_steps={0: 1, 1: 2, 2: 4, 3: 8}, task_slice=(0, 4)),
    "K=4 final_step": dict(denoising_steps=4, log_prob_mode="final_step"),
    "mixed K final_step": dict(
        denoising_steps={0: 1, 1: 2, "default": 8}, task_slice=(0, 4), log_prob_mode="final_step"
    ),
    "K=4 mean": dict(denoising_steps=4, log_prob_reduction="mean"),
    "mixed K final_step mean": dict(
        denoising_steps={0: 1, 1: 2, "default": 8},
        task_slice=(0, 4),
        log_prob_mode="final_step",
        log_prob_reduction="mean",
    ),
    "K=4 T=0.6 linear per-token slots": dict(
        denoising_steps=4, temperature=0.6, schedule="linear", token_grouping="token"
    ),
    "K=4 ordinal head": dict(denoising_steps=4, output_head="ordinal"),
    "mixed K ordinal head per-token slots": dict(
        denoising_steps={0: 1, 1: 2, "default": 4}, task_slice=(0, 4), output_head="ordinal", token_grouping="token"
    ),
}


@pytest.mark.parametrize("dict_obs", [False, True], ids=["box", "dict"])
@pytest.mark.parametrize("case", list(CASES))
def test_replay_reproduces_rollout_log_prob(make_target_env, case, dict_obs):
    kwargs = dict(CASES[case])
    if dict_obs and "task_slice" in kwargs:
        kwargs.pop("task_slice")  # Dict obs read obs["task_id"]
    # horizon 4 × dims 2 = 8 tokens, so K = 8 is possible; n_envs > 1
    env = make_target_env(n_envs=3, dict_obs=dict_obs, horizon=4, n_bins=16)
    model = PPO("DVLAPolicy", env, n_steps=16, seed=1, policy_kwargs=dict(n_bins=16, **kwargs))
    # large weights make the log-probs sharp, so an error in the replay could not hide in uniform numbers
    with th.no_grad():
        for p in model.policy.denoiser.parameters():
            p.mul_(3.0)
    collect(model)
    buf = model.rollout_buffer
    assert buf.full and buf.actions.shape == (16, 3, 8)
    per_token = kwargs.get("log_prob_reduction") == "mean"
    assert buf.log_probs.mean() < (-0.2 if per_token else -2.0)  # sharp, non-uniform distributions
    paths = model.policy.decode_path(buf.actions.reshape(-1, 8))
    ks = paths.n_steps
    if isinstance(kwargs["denoising_steps"], dict):
        assert len(set(ks.tolist())) > 1, "a mixed-K buffer should hold several path lengths"
        # the stored K is the one the policy assigns to that task
        obs = th.as_tensor(buf.observations["task_id"] if dict_obs else buf.observations).reshape(48, -1)
        assert th.equal(ks, model.policy.steps.for_obs(obs if not dict_obs else {"task_id": obs}, 48, obs.device))
    else:
        assert (ks == kwargs["denoising_steps"]).all()
    assert max_replay_error(model) < 1e-5


@pytest.mark.parametrize(("mode", "reduction"), [("trajectory", "sum"), ("final_step", "sum"), ("trajectory", "mean")])
def test_first_minibatch_has_ratio_one(make_target_env, mode, reduction):
    """n_epochs=1 and one minibatch: PPO's own logged approx_kl and clip fraction are exactly 0."""
    env = make_target_env(n_envs=2, horizon=4, n_bins=16)
    model = PPO(
        "DVLAPolicy",
        env,
        n_steps=32,
        batch_size=64,
        n_epochs=1,
        seed=0,
        policy_kwargs=dict(n_bins=16, denoising_steps=4, log_prob_mode=mode, log_prob_reduction=reduction),
    )
    model.learn(64)
    logged = model.logger.name_to_value
    assert logged["train/clip_fraction"] == 0.0
    assert abs(logged["train/approx_kl"]) < 1e-9
    assert max_replay_error(model) > 1e-4  # the update moved the policy: the old buffer is now off-policy
    # after an update, the next rollout's first minibatch is again exactly on-policy
    collect(model)
    model.train()
    assert model.logger.name_to_value["train/approx_kl"] < 1e-9
    assert isinstance(model.policy, DVLAPolicy)


def test_two_models_with_different_K_do_not_interfere(make_target_env):
    env = make_target_env(n_envs=2, horizon=4, n_bins=16)
    a = PPO("DVLAPolicy", env, n_steps=16, seed=0, policy_kwargs=dict(n_bins=16, denoising_steps=1))
    b = PPO("DVLAPolicy", env, n_steps=16, seed=0, policy_kwargs=dict(n_bins=16, denoising_steps=8))
    collect(a)
    collect(b)
    assert (a.policy.decode_path(a.rollout_buffer.actions.reshape(-1, 8)).n_steps == 1).all()
    assert (b.policy.decode_path(b.rollout_buffer.actions.reshape(-1, 8)).n_steps == 8).all()
    assert max_replay_error(a) < 1e-5 and max_replay_error(b) < 1e-5


@pytest.mark.parametrize("case", ["K=4", "mixed K final_step mean"])
def test_get_distribution_samples_and_scores_the_same_paths(make_target_env, case):
    """``policy.get_distribution(obs)``: its ``log_prob`` / ``entropy`` of the paths it sampled are the sampled
    log-prob and what ``evaluate_actions`` returns for them."""
    env = make_target_env(n_envs=3, horizon=4, n_bins=16)
    policy = PPO("DVLAPolicy", env, seed=2, policy_kwargs=dict(n_bins=16, **CASES[case])).policy
    obs = th.as_tensor(env.reset())
    with th.no_grad():
        dist = policy.get_distribution(obs)
        out = dist.sample()
        _, log_prob, entropy = policy.evaluate_actions(obs, policy.codec.encode(out.path))
        assert th.allclose(dist.log_prob(out.path), out.log_prob, atol=1e-5)
        assert th.allclose(log_prob, out.log_prob, atol=1e-5) and th.equal(dist.entropy(out.path), entropy)
    assert (out.log_prob < 0).all()
    with pytest.raises(ValueError, match="counts"):
        policy._distribution(dist.cond).sample()  # a replay-only distribution cannot sample
