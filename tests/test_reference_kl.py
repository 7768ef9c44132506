"""``DVLAPolicy(entropy_term="reference_kl")``: the KL of the replayed token choices to a frozen reference actor,
weighed by SB3's own ``ent_coef``."""

from __future__ import annotations

import pandas as pd
import pytest
import torch as th
import torch.nn.functional as F
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from test_exactness import collect

from sb3_dvla import DVLAMetrics, DVLAPolicy, InitFromModel, load_policy_weights, load_reference_weights
from sb3_dvla.diffusion.path import DenoisingPath

KWARGS = dict(n_bins=16, denoising_steps=4, temperature=0.8, entropy_term="reference_kl")


def perturb(module: th.nn.Module, scale: float, seed: int = 0) -> None:
    gen = th.Generator().manual_seed(seed)
    with th.no_grad():
        for p in module.parameters():
            p.add_(scale * th.randn(p.shape, generator=gen))


def hand_kl(policy: DVLAPolicy, obs: th.Tensor, path: DenoisingPath) -> th.Tensor:
    """``Σ_k Σ_{i ∈ M_k} KL(p_k^i ‖ q_k^i)`` row by row, step by step, from two plain forward passes."""
    ref = policy.reference
    assert ref is not None
    cond = policy.denoiser.condition(policy.extract_features(obs))
    ref_cond = ref["denoiser"].condition(policy.extract_features(obs, ref["features_extractor"]))
    out = th.zeros(obs.shape[0])
    for b in range(obs.shape[0]):
        one = DenoisingPath(path.tokens[b : b + 1], path.steps[b : b + 1])
        for k in range(int(one.n_steps[0])):
            x = one.state(th.tensor([k]), policy.denoiser.mask_id)
            logp = F.log_softmax(policy.denoiser(cond[b : b + 1], x)[0][0] / policy.temperature, -1)  # (L, V)
            logq = F.log_softmax(ref["denoiser"](ref_cond[b : b + 1], x)[0][0] / policy.temperature, -1)
            revealed = one.steps[0] == k
            out[b] += (logp.exp() * (logp - logq)).sum(-1)[revealed].sum()
    return out


def test_kl_is_zero_at_the_reference_and_matches_a_hand_computation(make_target_env):
    model = PPO("DVLAPolicy", make_target_env(n_envs=2, horizon=4, n_bins=16), n_steps=8, batch_size=16, seed=0,
                policy_kwargs=KWARGS)  # fmt: skip
    policy = model.policy
    assert isinstance(policy, DVLAPolicy) and policy.reference is not None
    assert not any(p.requires_grad for p in policy.reference.parameters())
    optimized = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert optimized.isdisjoint(id(p) for p in policy.reference.parameters())
    collect(model)
    obs = th.as_tensor(model.rollout_buffer.observations).reshape(16, -1)
    codes = th.as_tensor(model.rollout_buffer.actions).reshape(16, -1)
    with th.no_grad():
        _, _, minus_kl = policy.evaluate_actions(obs, codes)
        assert th.equal(minus_kl, th.zeros(16))  # a fresh policy is its own reference
        perturb(policy.denoiser, 0.05)
        _, log_prob, minus_kl = policy.evaluate_actions(obs, codes)
        expected = hand_kl(policy, obs, policy.decode_path(codes))
    assert (expected > 1e-3).all()
    assert th.allclose(-minus_kl, expected, rtol=1e-4, atol=1e-6)
    # the log-prob is the plain path log-prob: replaying it with the option off gives the same numbers
    plain = PPO("DVLAPolicy", make_target_env(n_envs=2, horizon=4, n_bins=16), n_steps=8, batch_size=16, seed=0,
                policy_kwargs={**KWARGS, "entropy_term": "entropy"})  # fmt: skip
    plain.policy.load_state_dict({k: v for k, v in policy.state_dict().items() if not k.startswith("reference.")})
    with th.no_grad():
        _, plain_log_prob, entropy = plain.policy.evaluate_actions(obs, codes)
    assert th.equal(plain_log_prob, log_prob) and (entropy > 0).all()


def test_ent_coef_pulls_the_policy_back_to_the_reference_with_ratio_one(make_target_env):
    env = make_target_env(n_envs=2, horizon=4, n_bins=16)
    model = PPO("DVLAPolicy", env, n_steps=32, batch_size=64, n_epochs=1, ent_coef=1.0, seed=0,
                policy_kwargs=KWARGS)  # fmt: skip
    policy = model.policy
    reference = {k: v.clone() for k, v in policy.state_dict().items() if k.startswith("reference.")}
    perturb(policy.denoiser, 0.05)
    model.learn(64)  # one rollout, one minibatch
    logged = model.logger.name_to_value
    assert logged["train/clip_fraction"] == 0.0 and abs(logged["train/approx_kl"]) < 1e-9  # ratio exactly 1
    assert logged["train/entropy_loss"] > 1e-3  # SB3's entropy_loss is now mean KL: the perturbation's
    assert all(th.equal(policy.state_dict()[k], v) for k, v in reference.items())  # the reference stays frozen
    # the KL term alone (no advantages): gradient steps shrink the KL to the reference
    collect(model)
    batch = next(model.rollout_buffer.get(batch_size=64))
    optimizer = th.optim.Adam(policy.actor_parameters(), lr=1e-3)
    kls = []
    for _ in range(20):
        kl = -policy.evaluate_actions(batch.observations, batch.actions)[2].mean()
        optimizer.zero_grad()
        kl.backward()
        optimizer.step()
        kls.append(kl.item())
    assert kls[-1] < 0.5 * kls[0]


def test_loading_weights_sets_or_keeps_the_reference(make_target_env, tmp_path):
    env = make_target_env(n_envs=2, horizon=4, n_bins=16)
    sft = PPO("DVLAPolicy", env, seed=3, policy_kwargs=dict(n_bins=16, denoising_steps=4))
    perturb(sft.policy.denoiser, 0.05, seed=1)
    sft.save(tmp_path / "sft.zip")
    rl = PPO("DVLAPolicy", env, n_steps=32, batch_size=64, ent_coef=0.1, seed=0, policy_kwargs=KWARGS)
    load_policy_weights(rl.policy, tmp_path / "sft.zip")  # an actor without a reference: it becomes the reference
    state, sft_state = rl.policy.state_dict(), sft.policy.state_dict()
    for key, value in sft.policy.denoiser.state_dict().items():
        assert th.equal(state[f"reference.denoiser.{key}"], value) and th.equal(state[f"denoiser.{key}"], value)
    rl.learn(64)
    rl.save(tmp_path / "rl.zip")
    loaded = PPO.load(tmp_path / "rl.zip")  # the reference travels in the zip
    assert all(th.equal(a, b) for a, b in zip(rl.policy.state_dict().values(), loaded.policy.state_dict().values(),
                                              strict=True))  # fmt: skip
    again = PPO("DVLAPolicy", env, seed=5, policy_kwargs=KWARGS)
    load_policy_weights(again.policy, tmp_path / "rl.zip")  # a zip with its own reference keeps it (the SFT)
    assert th.equal(again.policy.state_dict()["reference.denoiser.logits.weight"], sft_state["denoiser.logits.weight"])
    assert not th.equal(again.policy.state_dict()["denoiser.logits.weight"], sft_state["denoiser.logits.weight"])
    plain = PPO("DVLAPolicy", env, seed=5, policy_kwargs=dict(n_bins=16, denoising_steps=4))
    load_policy_weights(plain.policy, tmp_path / "rl.zip")  # a policy without the option ignores it
    assert not any(k.startswith("reference.") for k in plain.policy.state_dict())
    plain.save(tmp_path / "later.zip")  # a later model without a reference (e.g. a finished RL run)
    # continue from the later model, anchored to the SFT: InitFromModel(path, reference=...)
    cont = PPO("DVLAPolicy", env, n_steps=32, batch_size=64, seed=6, policy_kwargs=KWARGS)
    cont.learn(64, callback=InitFromModel(str(tmp_path / "later.zip"), reference=str(tmp_path / "sft.zip")))
    ref = cont.policy.state_dict()["reference.denoiser.logits.weight"]
    assert th.equal(ref, sft_state["denoiser.logits.weight"])
    with pytest.raises(ValueError, match="entropy_term='reference_kl'"):
        load_reference_weights(plain.policy, tmp_path / "sft.zip")
    small = PPO("DVLAPolicy", env, seed=5, policy_kwargs={**KWARGS, "embed_dim": 32})
    with pytest.raises(ValueError, match="does not fit this policy's reference"):
        load_reference_weights(small.policy, tmp_path / "sft.zip")


def test_bad_entropy_term_says_what_to_pass(make_target_env):
    with pytest.raises(ValueError, match="entropy_term must be one of"):
        PPO("DVLAPolicy", make_target_env(n_envs=1), policy_kwargs=dict(entropy_term="kl"))
    model = PPO("DVLAPolicy", make_target_env(n_envs=1))
    with pytest.raises(ValueError, match="entropy_term='reference_kl'"):
        model.policy.reset_reference()


def test_metrics_log_the_kl_to_the_reference(make_target_env, tmp_path):
    model = PPO("DVLAPolicy", make_target_env(n_envs=2, horizon=4, n_bins=16), n_steps=32, batch_size=64,
                n_epochs=1, learning_rate=3e-3, ent_coef=0.1, seed=0, policy_kwargs=KWARGS)  # fmt: skip
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(64 * 3, callback=DVLAMetrics())
    log = pd.read_csv(tmp_path / "progress.csv").dropna(subset=["train/kl_to_reference"])
    assert len(log) >= 2 and (log["train/kl_to_reference"] > 1e-5).all()  # the updates moved off the reference
    assert (log["train/entropy_loss"] >= 0).all()  # SB3's entropy_loss is the minibatches' mean KL (>= 0)
