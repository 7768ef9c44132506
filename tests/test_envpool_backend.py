"""The EnvPool backend (issue 50): the same episodes as Farama's env on EnvPool's variations, SB3's and gymnasium's
env checks, the VecEnv's chunking, limits, groups and resume, save / load, rl-zoo, and bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from test_zoo import ROOT, zoo_train

import sb3_dvla  # noqa: F401  (registers the ids)
from sb3_dvla import DVLAPolicy, EnvPoolVecEnv, GroupAdvantage, Resumable, VariationGroups, make_envpool_vec_env
from sb3_dvla.envs.envpool_variations import farama_following, positions
from sb3_dvla.experts.metaworld import MetaWorldExpert

pytest.importorskip("envpool")

REACH = "sb3_dvla/MetaWorld-reach-v3"


@pytest.mark.parametrize("task", ["reach-v3", "push-v3", "drawer-open-v3"])
def test_farama_follows_envpool_variations(task):
    """The k-th reset of an EnvPool slot with env seed e places what Farama's env does on EnvPool's stream e."""
    pool = EnvPoolVecEnv(task, n_envs=1, chunk_size=None)
    pool.seed(3)
    first = [pool.reset()[0]]
    seed = int(pool.env_seeds[0])
    for _ in range(2):
        pool._reset_ids(np.arange(1))
        first.append(pool._observations()[0])
    oracle = farama_following(task, seed, chunk_size=None, reward="sparse", episode_steps=500)
    other = farama_following(task, seed + 1, chunk_size=None, reward="sparse", episode_steps=500)
    for obs in first:
        assert np.abs(obs - oracle.reset()[0]).max() < 1e-3
        assert np.abs(positions(obs) - positions(other.reset()[0])).max() > 1e-2  # another stream: elsewhere
    assert len({tuple(np.round(o[36:39], 6)) for o in first}) == 3  # three different goals


def test_short_episode_matches_farama():
    """Chunks of random actions, then the expert to success: the same rewards, flags and chunk lengths."""
    env = gym.make(REACH, backend="envpool").unwrapped
    obs, info = env.reset(seed=0)
    oracle = farama_following("reach-v3", info["variation_seed"], chunk_size=8, reward="sparse", episode_steps=500)
    expected, _ = oracle.reset(seed=0)
    assert np.abs(positions(obs) - positions(expected)).max() < 1e-6
    rng = np.random.default_rng(0)
    for _ in range(5):
        chunk = rng.uniform(-1, 1, (8, 4)).astype(np.float32)
        got, want = env.step(chunk), oracle.step(chunk)
        assert got[1:4] == want[1:4] and got[4]["chunk_steps"] == want[4]["chunk_steps"] == 8
        assert np.abs(positions(got[0]) - positions(want[0])).max() < 1e-2
    expert = MetaWorldExpert(["reach-v3"])
    done, steps = False, 0
    while not done:  # the expert acts on Farama's observation; both envs get the same inner actions
        chunk = np.stack([expert.act(want[0])] * 8).astype(np.float32)
        got, want = env.step(chunk), oracle.step(chunk)
        assert got[1:4] == want[1:4] and got[4]["chunk_steps"] == want[4]["chunk_steps"]
        assert got[4]["is_success"] == want[4]["is_success"]
        done, steps = got[2] or got[3], steps + 1
    assert got[1] == 1.0 and got[2] and got[4]["chunk_steps"] <= 8  # the sparse reward ended it mid-chunk


def test_env_checks_pass():
    for env_id in (REACH, "sb3_dvla/MetaWorld-MT10-v3"):
        env = gym.make(env_id, backend="envpool")
        check_env(env.unwrapped)
        gym_check_env(env.unwrapped, skip_render_check=True)
    obs, info = gym.make("sb3_dvla/MetaWorld-MT10-v3", backend="envpool").reset(seed=1)
    assert obs.shape == (49,) and obs[39 + info["task_id"]] == 1.0 and obs[39:].sum() == 1.0


def test_vec_env_limits_resets_and_infos():
    venv = EnvPoolVecEnv("reach-v3", n_envs=3, chunk_size=8, episode_steps=16, seed_pool="test")
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (3, 39) and obs.dtype == np.float32
    assert all(2_000_000 <= e < 2_001_000 for e in venv.env_seeds) and len(set(venv.env_seeds)) == 3
    zero = np.zeros((3, 8, 4), dtype=np.float32)
    _, _, dones, infos = venv.step(zero)
    assert not dones.any() and [i["inner_steps"] for i in infos] == [8, 8, 8]
    after, rewards, dones, infos = venv.step(zero)
    assert (rewards == 0).all()  # no success with zero actions
    assert dones.all() and all(i["TimeLimit.truncated"] and i["inner_steps"] == 16 for i in infos)
    assert all("terminal_observation" in i for i in infos) and not np.allclose(after, infos[0]["terminal_observation"])
    assert [r["variation_episode"] for r in venv.reset_infos] == [1, 1, 1]
    venv.seed(0)
    assert np.array_equal(venv.reset(), obs)  # the same seed: the same streams


def test_groups_share_variations_and_feed_group_advantage():
    venv = VariationGroups(make_envpool_vec_env(REACH, n_envs=4, seed=0), group_size=2)
    obs = venv.reset()
    assert np.array_equal(obs[0], obs[1]) and np.array_equal(obs[2], obs[3]) and not np.array_equal(obs[0], obs[2])
    _, _, _, infos = venv.step(np.zeros((4, 8, 4), dtype=np.float32))
    assert [i["variation_group"] for i in infos] == [0, 0, 1, 1]
    model = PPO("DVLAPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, normalize_advantage=False, seed=0)
    advantage = GroupAdvantage()
    model.learn(128, callback=advantage)
    assert model.num_timesteps == 128 and advantage.logger is not None


def test_save_load_and_resume(tmp_path):
    venv = make_envpool_vec_env(REACH, n_envs=2, seed=0)
    model = PPO("DVLAPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0,
                policy_kwargs=dict(denoising_steps=2))  # fmt: skip
    model.learn(64, callback=Resumable(tmp_path / "ckpt", []))
    model.save(tmp_path / "model")
    loaded = PPO.load(tmp_path / "model", env=venv)
    obs = venv.reset()
    assert np.array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    inner: EnvPoolVecEnv = venv.venv  # type: ignore[attr-defined]
    saved = inner.variation_state()
    again = EnvPoolVecEnv("reach-v3", n_envs=2)
    again.seed(0)
    again.restore_variation_state(saved)
    continued = again.reset()
    inner._reset_ids(np.arange(2))  # the uninterrupted VecEnv's next episodes
    assert np.array_equal(continued, inner._observations())
    assert [r["variation_episode"] for r in again.reset_infos] == [int(c) for c in saved["resets"][0]]
    resumed = PPO("DVLAPolicy", make_envpool_vec_env(REACH, n_envs=2, seed=0), n_steps=16, batch_size=32,
                  n_epochs=1, seed=0, policy_kwargs=dict(denoising_steps=2))  # fmt: skip
    resume = Resumable(tmp_path / "ckpt", [])
    resumed.learn(96, callback=resume)
    assert resume.resumed_from == 64 and resumed.num_timesteps == 96


def test_zoo_trains_on_envpool(tmp_path):
    from sb3_dvla.zoo import zoo_train_argv

    argv = zoo_train_argv(ROOT / "zoo_configs" / "ppo.yml", REACH, vec_env="envpool")
    assert "sb3_dvla.envs.zoo_envpool" in argv
    small = ("--hyperparams", "n_envs:4", "n_steps:8", "batch_size:32")
    model = zoo_train(tmp_path, REACH, "-n", "64", *small, "--gym-packages", "sb3_dvla", "sb3_dvla.envs.zoo_envpool")
    assert isinstance(model.policy, DVLAPolicy) and model.num_timesteps == 64
    assert "rl-zoo envs are one EnvPoolVecEnv" in model.zoo_stdout
    (monitor,) = tmp_path.glob("ppo/*/0.monitor.csv")
    header, columns = monitor.read_text().splitlines()[:2]
    assert "inner_steps" in columns and '"env_id": "sb3_dvla/MetaWorld-reach-v3"' in header


def test_known_differences_warn():
    with pytest.warns(UserWarning, match=r"hammer-v3: EnvPool's goal moves further.*backend='metaworld'"):
        EnvPoolVecEnv("hammer-v3")
    with pytest.warns(UserWarning, match="dial-turn-v3"):
        EnvPoolVecEnv("MT50")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        EnvPoolVecEnv("MT10", fixed_task=0)  # reach-v3: no known difference


def test_bad_input_says_what_to_change():
    with pytest.raises(ValueError, match=r"unknown Meta-World backend 'envpol': use backend='metaworld'"):
        gym.make(REACH, backend="envpol")
    with pytest.raises(ValueError, match=r"does not take \['render_mode'\].*backend='metaworld'"):
        gym.make(REACH, backend="envpool", render_mode="rgb_array")
    with pytest.raises(ValueError, match="group_size must be an integer >= 2 dividing n_envs=3"):
        EnvPoolVecEnv("reach-v3", n_envs=3, group_size=2)
    with pytest.raises(ValueError, match="cannot reset to a given variation seed"):
        EnvPoolVecEnv("reach-v3").env_method("set_next_variation", 5)
    from sb3_dvla.zoo import zoo_train_argv

    with pytest.raises(ValueError, match="--vec-env envpool runs Meta-World ids only"):
        zoo_train_argv(ROOT / "zoo_configs" / "ppo.yml", "sb3_dvla/FetchPush-v4", vec_env="envpool")


def test_evaluation_pairs_across_simulators():
    """The harness's two EnvPool-variation backends meet the same variations in the same slots (MT10, one task)."""
    from sb3_dvla.evaluation import TaskUnit, make_eval_env

    unit = TaskUnit("sb3_dvla/MetaWorld-MT10-v3", 2)
    pool = make_eval_env(unit, 3, seed=0, chunk_size=8, backend="envpool")
    farama = make_eval_env(unit, 3, seed=0, chunk_size=8, backend="metaworld+envpool-variations")
    for _ in range(2):  # two episodes per slot: the streams advance alike
        a, b = pool.reset(), farama.reset()
        assert a.shape == b.shape == (3, 49) and np.abs(positions(a) - positions(b)).max() < 1e-3
        assert [i["variation_seed"] for i in pool.reset_infos] == [i["variation_seed"] for i in farama.reset_infos]
    plain = make_eval_env(unit, 3, seed=0, chunk_size=8).reset()
    assert np.abs(positions(plain) - positions(b)).max() > 1e-2  # the suite's own variations are others
    with pytest.raises(ValueError, match="unknown evaluation backend 'pool'"):
        make_eval_env(unit, 1, seed=0, chunk_size=8, backend="pool")
