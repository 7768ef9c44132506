"""The Gaussian baseline started from the BC anchor: it acts as the anchor, PPO's first ratio is 1, it reloads."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_dvla import InitFromBC, SquashedGaussianPolicy
from sb3_dvla.bc import BCConfig, load_bc, train_bc
from sb3_dvla.data import collect_demos
from sb3_dvla.evaluation import evaluate_units, task_units
from sb3_dvla.gaussian import load_bc_weights

ENV = "sb3_dvla/TargetChunk-v0"


@pytest.fixture(scope="module")
def anchor(tmp_path_factory):
    root = tmp_path_factory.mktemp("bc")
    dataset_id = collect_demos(ENV, 24, root=root / "datasets", progress_bar=False).dataset_id
    config = BCConfig(epochs=300, chunk_size=2, drop_partial_chunks=True, hidden=(64,), learning_rate=3e-3)
    train_bc([dataset_id], root / "bc.pt", root=root / "datasets", config=config)
    return root / "bc.pt"


def chunked_model(**policy_kwargs) -> PPO:
    venv = make_vec_env(ENV, n_envs=2, seed=0, env_kwargs=dict(chunk_size=2))
    kwargs = dict(net_arch=dict(pi=[64], vf=[64]), log_std_init=-2.0) | policy_kwargs
    return PPO("SquashedGaussianPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, policy_kwargs=kwargs)


def test_bc_initialised_policy_acts_as_the_anchor_and_reloads(anchor, tmp_path):
    model = chunked_model()
    assert isinstance(model.policy, SquashedGaussianPolicy) and model.policy.squash_output
    obs = np.eye(4, dtype=np.float32)
    agent = load_bc(anchor)
    untrained = model.predict(obs, deterministic=True)[0]
    load_bc_weights(model.policy, agent)  # type: ignore[arg-type]
    chunks = model.predict(obs, deterministic=True)[0]  # (4, 2, 2): low + (high - low)(tanh(mu) + 1) / 2
    np.testing.assert_allclose(chunks, agent.predict(obs)[0], atol=1e-6)
    assert not np.allclose(untrained, chunks, atol=1e-3)
    units = task_units([ENV])

    def success(policy) -> float:
        rows = evaluate_units(lambda _k: policy, units, [0], 40, modes=["deterministic"], n_envs=4, chunk_size=2)
        return rows[0].success_rate

    assert success(model) == success(agent) == 1.0  # the anchor's success; an untrained MLP gets <= 0.3 (test_bc)
    model.save(tmp_path / "gauss.zip")
    again = PPO.load(tmp_path / "gauss.zip")
    assert isinstance(again.policy, SquashedGaussianPolicy) and again.policy.squash_output
    np.testing.assert_array_equal(again.predict(obs, deterministic=True)[0], chunks)


def test_ppo_from_the_anchor_starts_at_ratio_one(anchor):
    model = chunked_model()
    model.learn(32, callback=InitFromBC(str(anchor)))  # one rollout of 2 x 16 decisions, one 32-minibatch
    assert model.init_from == str(anchor)  # type: ignore[attr-defined]
    assert model.logger.name_to_value["train/approx_kl"] == 0.0  # measured before the only gradient step
    assert model.logger.name_to_value["train/clip_fraction"] == 0.0
    before = [p.clone() for p in model.policy.parameters()]
    model.learn(32, callback=InitFromBC(str(anchor)), reset_num_timesteps=False)  # continues, no second copy
    assert any(not th.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))


def test_bad_input_says_what_to_change(anchor):
    agent = load_bc(anchor)
    with pytest.raises(ValueError, match=r"net_arch=dict\(pi=\[64\]"):
        load_bc_weights(chunked_model(net_arch=dict(pi=[32], vf=[64])).policy, agent)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"activation_fn=nn\.ReLU"):
        load_bc_weights(chunked_model(activation_fn=th.nn.Tanh).policy, agent)  # type: ignore[arg-type]
    wrong_chunk = PPO("SquashedGaussianPolicy", gym.make(ENV, chunk_size=4), n_steps=8, batch_size=8)
    with pytest.raises(ValueError, match="chunk_size=2"):
        load_bc_weights(wrong_chunk.policy, agent)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="SquashedGaussianPolicy, not ActorCriticPolicy"):
        load_bc_weights(PPO("MlpPolicy", gym.make(ENV, chunk_size=2), n_steps=8).policy, agent)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="drop use_sde"):
        PPO("SquashedGaussianPolicy", gym.make(ENV, chunk_size=2), use_sde=True)


def test_sb3_dvla_train_starts_from_the_anchor(anchor, tmp_path):
    from sb3_dvla.cli import main as cli
    from sb3_dvla.zoo import zoo_train_argv

    shipped = Path(__file__).resolve().parents[1] / "zoo_configs" / "ppo_gaussian_bc.yml"
    config = str(tmp_path / "bc.yml")  # the shipped file plus an entry for the test env
    Path(config).write_text(shipped.read_text() + f"{ENV}: *bc\n")
    small = ["n_envs:2", "n_steps:16", "batch_size:32", "n_epochs:1", "policy_kwargs:dict(net_arch=dict(pi=[64]))"]
    args = ["train", "--config", config, "--env", ENV, "--bc", str(anchor), "-f", str(tmp_path), "--seed", "0"]
    args += ["--eval-freq", "-1", "--log-interval", "-1", "-n", "32", "--env-kwargs", "chunk_size:2"]
    cli([*args, "-params", *small])
    (path,) = tmp_path.glob("ppo/*_1/*.zip")
    model = PPO.load(path)
    assert isinstance(model.policy, SquashedGaussianPolicy) and model.init_from == str(anchor)
    obs = np.eye(4, dtype=np.float32)  # one small step from the anchor: its actions, nearly
    np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], load_bc(anchor).predict(obs)[0], atol=0.05)
    with pytest.raises(ValueError, match="give one of them"):
        zoo_train_argv(config, ENV, sft=str(anchor), bc=str(anchor))
    with pytest.raises(FileNotFoundError, match="sb3-dvla bc"):
        zoo_train_argv(config, ENV, bc=str(tmp_path / "missing.pt"))


def test_the_mean_is_clipped_so_that_sampled_actions_replay_from_their_tanh():
    """``clip_mean`` bounds μ before the tanh: with the mean layer pushed far out (bias 20) the greedy action is
    ``tanh(5)``, and a sampled ``u`` comes back from the stored float32 ``a = tanh(u)`` (SB3's replay: atanh of the
    clamped action) to within 0.05; unclipped, the replay lands at the clamp, several units from the sampled ``u``.
    The setting survives save/load; a bound ≤ 0 is refused."""
    from stable_baselines3.common.distributions import TanhBijector

    gaps = {}
    for clip in (5.0, None):
        policy = chunked_model(clip_mean=clip).policy
        assert isinstance(policy, SquashedGaussianPolicy) and policy.clip_mean == clip
        with th.no_grad():
            policy.mean_layer().bias.fill_(20.0)
            obs = th.as_tensor(np.eye(4, dtype=np.float32))
            dist = policy.get_distribution(obs)
            mean = dist.distribution.mean  # (4, H·D)
            u = dist.distribution.rsample()  # (4, H·D) the pre-tanh sample
            replayed = TanhBijector.inverse(th.tanh(u))  # what evaluate_actions sees
        gaps[clip] = float((replayed - u).abs().max())
        if clip:
            assert float(mean.max()) == clip
            np.testing.assert_allclose(policy.predict(np.eye(4, dtype=np.float32), deterministic=True)[0].max(),
                                       np.tanh(np.float32(clip)) , rtol=1e-6)  # fmt: skip
    assert gaps[5.0] < 0.05 and gaps[None] > 5.0
    with pytest.raises(ValueError, match="clip_mean"):
        chunked_model(clip_mean=0.0)


def test_clip_mean_survives_save_and_load(tmp_path):
    model = chunked_model(clip_mean=3.0)
    model.save(tmp_path / "gauss.zip")
    again = PPO.load(tmp_path / "gauss.zip")
    assert isinstance(again.policy, SquashedGaussianPolicy) and again.policy.clip_mean == 3.0
    obs = np.eye(4, dtype=np.float32)
    np.testing.assert_array_equal(again.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
