"""Recipe pieces: separate actor / value-head learning rates through PPO's schedule, and critic warm-up."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

from sb3_dvla import CriticWarmup, ScaledLRAdamW, ValueReplay


def applied_step(model: PPO) -> tuple[float, float]:
    """Size of one optimizer step on unit gradients: Adam's first step moves every weight by its lr."""
    optimizer = model.policy.optimizer
    optimizer.state.clear()
    before = {n: p.detach().clone() for n, p in model.policy.named_parameters()}
    for p in model.policy.parameters():
        p.grad = th.ones_like(p)
    optimizer.step()
    moved = {n: (p.detach() - before[n]).abs().mean().item() for n, p in model.policy.named_parameters()}
    actor = [v for n, v in moved.items() if not n.startswith("value_net")]
    value = [v for n, v in moved.items() if n.startswith("value_net")]
    return sum(actor) / len(actor), sum(value) / len(value)


def test_actor_and_value_learning_rates_stay_separate(make_target_env):
    env = make_target_env(n_envs=2)
    model = PPO(
        "DVLAPolicy",
        env,
        n_steps=16,
        batch_size=32,
        seed=0,
        learning_rate=lambda progress: 1e-3 * progress,  # linear decay, as rl-zoo's lin_1e-3
        policy_kwargs=dict(
            n_bins=8,
            value_learning_rate=2e-2,
            optimizer_class=ScaledLRAdamW,
            optimizer_kwargs=dict(betas=(0.9, 0.95), eps=1e-8, weight_decay=0.0),
        ),
    )
    model.learn(64)  # 2 updates: PPO rewrote every group's lr each time
    groups = model.policy.optimizer.param_groups
    assert groups[0]["lr"] == groups[1]["lr"] < 1e-3  # what PPO sets, decayed
    assert groups[1]["lr_scale"] == pytest.approx(20.0)
    actor_step, value_step = applied_step(model)
    assert actor_step == pytest.approx(groups[0]["lr"], rel=1e-3)
    assert value_step == pytest.approx(20.0 * groups[0]["lr"], rel=1e-3)
    assert model.logger.name_to_value["train/learning_rate"] == groups[0]["lr"]


def test_value_learning_rate_requires_the_scaled_optimizer():
    from gymnasium import spaces
    from stable_baselines3.common.utils import FloatSchedule

    from sb3_dvla import DVLAPolicy

    with pytest.raises(ValueError, match="ScaledLRAdamW"):
        DVLAPolicy(spaces.Box(-1, 1, (3,)), spaces.Box(-1, 1, (2, 2)), FloatSchedule(1e-3), value_learning_rate=1e-2)


def test_critic_warmup_leaves_the_actor_unchanged(make_target_env):
    env = make_target_env(n_envs=2)
    model = PPO("DVLAPolicy", env, n_steps=16, batch_size=16, n_epochs=2, seed=0, policy_kwargs=dict(n_bins=8))
    actor = {n: p.detach().clone() for n, p in model.policy.named_parameters() if not n.startswith("value_net")}
    value = {n: p.detach().clone() for n, p in model.policy.named_parameters() if n.startswith("value_net")}
    warmup = CriticWarmup(n_updates=2)
    model.learn(64, callback=warmup)  # 2 updates, both warm-up
    params = dict(model.policy.named_parameters())
    assert all(th.equal(params[n], p) for n, p in actor.items())
    assert any(not th.equal(params[n], p) for n, p in value.items())
    assert all(p.requires_grad for p in model.policy.parameters())  # released at the end of learn()
    model.learn(32, callback=warmup, reset_num_timesteps=False)  # third update: the actor learns
    params = dict(model.policy.named_parameters())
    assert any(not th.equal(params[n], p) for n, p in actor.items())
    with pytest.raises(ValueError, match="n_updates"):
        CriticWarmup(-1)


@pytest.mark.parametrize("dict_obs", [False, True])
def test_value_replay_refits_only_the_critic_and_recomputes_the_advantages(make_target_env, dict_obs):
    env = make_target_env(n_envs=4, dict_obs=dict_obs)
    # PPO's own lr is 0 and gamma 0: whatever moves is the refit, and the value targets are the rewards
    model = PPO(
        "DVLAPolicy", env, n_steps=16, batch_size=64, n_epochs=1, learning_rate=0.0, gamma=0.0, seed=0,
        policy_kwargs=dict(n_bins=8, value_net_arch=(32,)),
    )  # fmt: skip
    params = dict(model.policy.named_parameters())
    actor = {n: p.detach().clone() for n, p in params.items() if not n.startswith("value_net")}
    value = {n: p.detach().clone() for n, p in params.items() if n.startswith("value_net")}
    replay = ValueReplay(n_rollouts=3, n_epochs=30, batch_size=32, learning_rate=1e-2)
    model.learn(16 * 4 * 4, callback=replay)  # 4 updates
    params = dict(model.policy.named_parameters())
    assert all(th.equal(params[n], p) for n, p in actor.items())
    assert any(not th.equal(params[n], p) for n, p in value.items())
    stats = replay.last_stats
    assert stats["size"] == 3 * 64 == sum(len(r) for _, r in replay.fifo)  # the last three rollouts
    assert stats["ev_after"] > stats["ev_before"]
    # the refit minimised the squared error over the FIFO (shown on its last rollout)
    obs, targets = replay.fifo[-1]
    h0, target = replay._h0(obs), th.as_tensor(targets)
    head = model.policy.value_net
    with th.no_grad():
        fitted = ((model.policy.value_of(h0).flatten() - target) ** 2).mean()
        refit_state = {k: v.clone() for k, v in head.state_dict().items()}
        head.load_state_dict({k.removeprefix("value_net."): v for k, v in value.items()})
        initial = ((model.policy.value_of(h0).flatten() - target) ** 2).mean()
        head.load_state_dict(refit_state)
    # below the best constant's error (the targets' variance), which the initial head is not
    assert fitted < target.var(unbiased=False) < initial
    buffer = model.rollout_buffer  # PPO.train flattened it (get() swaps and flattens in place): 64 rows
    with th.no_grad():  # the buffer's values are the refitted head's, and the advantages were recomputed with them
        obs = buffer.observations
        obs = {k: th.as_tensor(v) for k, v in obs.items()} if dict_obs else th.as_tensor(obs)
        refit = model.policy.predict_values(obs).numpy()
    assert buffer.values.shape == refit.shape == (64, 1)
    assert np.allclose(buffer.values, refit, atol=1e-5)
    rewards = buffer.swap_and_flatten(buffer.rewards)  # the one array get() left as (n_steps, n_envs)
    assert np.allclose(buffer.returns, rewards) and np.allclose(buffer.advantages, rewards - refit)


def test_value_replay_bad_input():
    with pytest.raises(ValueError, match="n_rollouts"):
        ValueReplay(n_rollouts=0)
    with pytest.raises(ValueError, match="learning_rate"):
        ValueReplay(learning_rate=0.0)
    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=8, batch_size=8)
    with pytest.raises(TypeError, match="DVLAPolicy"):
        model.learn(8, callback=ValueReplay())


def test_loading_optimizer_state_keeps_this_models_learning_rate_ratio(make_target_env, tmp_path):
    kwargs = dict(n_bins=8, value_learning_rate=2e-3, optimizer_class=ScaledLRAdamW)
    saved = PPO("DVLAPolicy", make_target_env(), learning_rate=3e-4, n_steps=16, batch_size=16, policy_kwargs=kwargs)
    saved.learn(16)  # the optimizer has moments now
    saved.save(tmp_path / "m.zip")
    # continued under another actor learning rate (rl-zoo's -i passes the YAML's): the ratio is this run's
    loaded = PPO.load(tmp_path / "m.zip", env=make_target_env(), learning_rate=3e-5)
    groups = loaded.policy.optimizer.param_groups
    assert groups[1]["lr_scale"] == pytest.approx(2e-3 / 3e-5)
    assert saved.policy.optimizer.param_groups[1]["lr_scale"] == pytest.approx(2e-3 / 3e-4)
    state = loaded.policy.optimizer.state_dict()["state"]
    assert state and all(
        th.equal(state[i]["exp_avg"], v["exp_avg"]) for i, v in saved.policy.optimizer.state_dict()["state"].items()
    )


def test_sft_zip_with_another_value_head_loads_the_actor_only(make_target_env, tmp_path):
    from sb3_dvla import load_policy_weights

    env = make_target_env(n_envs=2)
    sft = PPO("DVLAPolicy", env, n_steps=16, seed=0, policy_kwargs=dict(n_bins=8))  # linear value head
    sft.save(tmp_path / "sft.zip")
    kwargs = dict(n_bins=8, value_net_arch=(32, 16), value_learning_rate=1e-2, optimizer_class=ScaledLRAdamW)
    model = PPO("DVLAPolicy", env, n_steps=16, batch_size=16, seed=1, policy_kwargs=kwargs)
    head = {n: p.detach().clone() for n, p in model.policy.value_net.named_parameters()}
    assert [p.shape for p in head.values()] == [(32, 64), (32,), (16, 32), (16,), (1, 16), (1,)]
    with pytest.warns(UserWarning, match="another value head"):
        load_policy_weights(model.policy, tmp_path / "sft.zip")
    ours, theirs = model.policy.state_dict(), sft.policy.state_dict()
    assert all(th.equal(ours[k], theirs[k]) for k in theirs if not k.startswith("value_net."))
    assert all(th.equal(p, head[n]) for n, p in model.policy.value_net.named_parameters())  # fresh head kept
    # the MLP head is in the value group of the optimizer: it learns at value_learning_rate
    assert applied_step(model)[1] == pytest.approx(1e-2, rel=1e-3)
    with pytest.raises(ValueError, match="value_net_arch"):
        PPO("DVLAPolicy", env, policy_kwargs=dict(n_bins=8, value_net_arch=(0,)))
