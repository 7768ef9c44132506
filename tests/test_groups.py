"""Same-variation groups (VariationGroups) and the group baseline (GroupAdvantage)."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_dvla  # noqa: F401
from sb3_dvla import GroupAdvantage, VariationGroups
from sb3_dvla.callbacks.group_advantage import leave_one_out
from sb3_dvla.envs.seeding import SeedPoolWrapper


class ScriptedVariations(gym.Env):
    """Variation ``v`` fixes the episode length (``1 + v % 3`` steps); the last step pays 1 if the action's
    first entry is > 0 (a random policy succeeds about half the time)."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.variation = int(seed) if seed is not None else 0
        self.t, self.length = 0, 1 + self.variation % 3
        return np.array([self.variation / 10, 0.0], dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        self.t += 1
        done = self.t == self.length
        reward = float(done and np.asarray(action).reshape(-1)[0] > 0)
        return np.array([self.variation / 10, self.t / 3], dtype=np.float32), reward, done, False, {}


def scripted_env() -> gym.Env:
    return SeedPoolWrapper(ScriptedVariations(), pool=list(range(10)))


def test_leave_one_out_by_hand():
    np.testing.assert_allclose(leave_one_out([1, 0, 0, 1]), [2 / 3, -2 / 3, -2 / 3, 2 / 3])
    np.testing.assert_allclose(leave_one_out([1, 1, 1]), [0, 0, 0])
    np.testing.assert_allclose(leave_one_out([1, 0], scale="std"), [1 / (0.5 + 1e-6), -1 / (0.5 + 1e-6)])
    with pytest.raises(ValueError, match="at least 2"):
        leave_one_out([1.0])
    with pytest.raises(ValueError, match="scale"):
        leave_one_out([1.0, 0.0], scale="rank")


def test_grouped_envs_share_variations():
    """Every group's episodes start from the same variation (same reset observation), groups differ."""
    venv = VariationGroups(
        make_vec_env("sb3_dvla/MetaWorld-reach-v3", n_envs=4, seed=0, env_kwargs=dict(episode_steps=16)),
        group_size=3,
        seed=0,
    )
    obs = venv.reset()
    start_obs: dict[int, list[np.ndarray]] = defaultdict(list)  # group -> reset observations of its episodes
    seeds: dict[int, set[int]] = defaultdict(set)
    for i in range(4):
        start_obs[venv.current[i][0]].append(obs[i])
    rng = np.random.default_rng(0)
    for _ in range(12):  # 16-step episodes of 2 chunks: 6 episodes per env
        obs, _, dones, infos = venv.step(rng.uniform(-1, 1, (4, 8, 4)).astype(np.float32))
        for i, info in enumerate(infos):
            seeds[info["variation_group"]].add(info["variation_seed"])
            if dones[i]:
                start_obs[venv.current[i][0]].append(obs[i])  # the reset observation of the next episode
    assert all(len(s) == 1 for s in seeds.values())
    assert len({next(iter(s)) for s in seeds.values()}) == len(seeds)  # different groups, different variations
    sizes = [len(v) for v in start_obs.values()]
    assert max(sizes) == 3 and sizes.count(3) >= 6
    for group_obs in start_obs.values():
        for o in group_obs[1:]:
            np.testing.assert_array_equal(o[-3:], group_obs[0][-3:])  # the goal: same variation
    goals = {tuple(v[0][-3:]) for v in start_obs.values()}
    assert len(goals) == len(start_obs)


def test_variation_groups_rejects_bad_input():
    with pytest.raises(ValueError, match="group_size"):
        VariationGroups(DummyVecEnv([scripted_env]), group_size=1)
    with pytest.raises(ValueError, match="seed pool"):
        VariationGroups(DummyVecEnv([ScriptedVariations]), group_size=2)
    with pytest.raises(ValueError, match="not in this env's seed pool"):
        scripted_env().get_wrapper_attr("set_next_variation")(1_000_000)


def reference_advantages(
    records: list[list[list[tuple[int, float, bool]]]], group_size: int, uniform_masks: list | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Group advantages and where they apply, by hand, from the per-rollout ``[row][env] = (group, reward, done)``."""
    returns: dict[int, list[float]] = defaultdict(list)
    running: dict[int, float] = defaultdict(float)
    out = []
    for rollout in records:
        n_rows, n_envs = len(rollout), len(rollout[0])
        adv = np.zeros((n_rows, n_envs))
        has = np.zeros((n_rows, n_envs), dtype=bool)
        uniform = np.zeros((n_rows, n_envs), dtype=bool)
        ended = []
        rows_of: dict[int, list[int]] = defaultdict(list)  # env -> rows of its open episode in this rollout
        for row, step in enumerate(rollout):
            for env, (group, reward, done) in enumerate(step):
                rows_of[env].append(row)
                running[env] += reward
                if done:
                    returns[group].append(running[env])
                    ended.append((env, group, running[env], rows_of.pop(env)))
                    running[env] = 0.0
        for env, group, ret, rows in ended:
            rs = returns[group]
            if len(rs) == group_size:
                adv[rows, env] = ret - (sum(rs) - ret) / (group_size - 1)
                has[rows, env] = True
                uniform[rows, env] = len(set(rs)) == 1
        out.append((adv, has))
        if uniform_masks is not None:
            uniform_masks.append(uniform)
    return out


class Recorder(GroupAdvantage):
    """GroupAdvantage that also keeps what it saw, for the reference computation."""

    def _on_rollout_start(self) -> None:
        super()._on_rollout_start()
        self.records.append([])

    def _on_step(self) -> bool:
        self.records[-1].append(
            [
                (int(info["variation_group"]), float(r), bool(d))
                for info, r, d in zip(self.locals["infos"], self.locals["rewards"], self.locals["dones"], strict=True)
            ]
        )
        return super()._on_step()

    def _on_rollout_end(self) -> None:
        self.gae.append(self.model.rollout_buffer.advantages.copy())
        super()._on_rollout_end()
        self.advantages.append(self.model.rollout_buffer.advantages.copy())


@pytest.mark.parametrize("fallback", ["zero", "critic"])
def test_group_advantage_matches_hand_computation(fallback):
    """Over three rollouts of 5 decisions x 3 envs (episodes of 1-3 steps, some cut at the boundary), the buffer's
    advantages are the leave-one-out group advantages, and the fallback elsewhere."""
    venv = VariationGroups(DummyVecEnv([scripted_env] * 3), group_size=2)
    model = PPO("DVLAPolicy", venv, n_steps=5, batch_size=15, n_epochs=1, seed=3, normalize_advantage=False)
    callback = Recorder(fallback=fallback)
    callback.records, callback.gae, callback.advantages = [], [], []
    model.learn(45, callback=callback)
    expected = reference_advantages(callback.records, 2)
    n_group = 0
    for (exp, has), got, gae in zip(expected, callback.advantages, callback.gae, strict=True):
        np.testing.assert_allclose(got[has], exp[has], atol=1e-6)
        np.testing.assert_allclose(got[~has], gae[~has] if fallback == "critic" else 0.0, atol=1e-6)
        n_group += int((exp[has] != 0).sum())
    # the boundary cases happened: decisions of episodes still open at a rollout's end (fallback), and decisions of
    # episodes that began in the previous rollout and ended in this one (group advantage for this rollout's part)
    cut_open = cut_continued = 0
    for r, ((_, has), rec) in enumerate(zip(expected, callback.records, strict=True)):
        for env in range(3):
            done_rows = [row for row in range(5) if rec[row][env][2]]
            cut_open += 5 - (done_rows[-1] + 1 if done_rows else 0)
            if r > 0 and done_rows and not callback.records[r - 1][-1][env][2]:
                cut_continued += int(has[: done_rows[0] + 1, env].sum())
    assert cut_open > 0 and cut_continued > 0
    assert n_group > 10  # the group baseline was used, and gave non-zero advantages
    assert all(set(np.round(exp[exp != 0], 6)) <= {-1.0, 1.0} for exp, _ in expected)  # G = 2: R_j - R_other


def test_group_advantage_needs_the_wrapper():
    model = PPO("DVLAPolicy", DummyVecEnv([scripted_env]), n_steps=4, batch_size=4)
    with pytest.raises(ValueError, match="VariationGroups"):
        model.learn(4, callback=GroupAdvantage())
    with pytest.raises(ValueError, match="fallback"):
        GroupAdvantage(fallback="mean")


def test_first_minibatch_ratio_is_one_with_group_advantages():
    """GroupAdvantage rewrites only the advantages: PPO's first (only) minibatch is still exactly on-policy."""
    venv = VariationGroups(DummyVecEnv([scripted_env] * 3), group_size=3)
    model = PPO("DVLAPolicy", venv, n_steps=8, batch_size=24, n_epochs=1, seed=0, normalize_advantage=False)
    model.learn(48, callback=GroupAdvantage(scale="std", drop_uniform=True))
    logged = model.logger.name_to_value
    assert logged["train/clip_fraction"] == 0.0 and abs(logged["train/approx_kl"]) < 1e-9
    assert np.abs(model.rollout_buffer.advantages).max() > 0.1  # the last update did get group advantages


def test_drop_uniform_rescales_the_informative_decisions():
    """Dynamic sampling: all-equal groups get 0 and the rest is scaled by N / N_kept (the loss mean over the kept)."""
    venv = VariationGroups(DummyVecEnv([scripted_env] * 3), group_size=2)
    model = PPO("DVLAPolicy", venv, n_steps=5, batch_size=15, n_epochs=1, seed=3, normalize_advantage=False)
    callback = Recorder(drop_uniform=True)
    callback.records, callback.gae, callback.advantages = [], [], []
    model.learn(45, callback=callback)
    uniform_masks: list[np.ndarray] = []
    expected = reference_advantages(callback.records, 2, uniform_masks)
    dropped = 0
    for (exp, has), uniform, got in zip(expected, uniform_masks, callback.advantages, strict=True):
        scale = uniform.size / (uniform.size - uniform.sum()) if uniform.any() else 1.0
        np.testing.assert_allclose(got[has], np.where(uniform, 0.0, exp * scale)[has], atol=1e-5)
        dropped += int(uniform.sum())
    assert dropped > 0  # some groups were all-equal and were dropped
