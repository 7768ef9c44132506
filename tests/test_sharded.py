"""ShardedVecEnv returns exactly what a DummyVecEnv over the same env functions returns."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from test_groups import scripted_env

from sb3_dvla import ActionChunkWrapper, GroupAdvantage, ShardedVecEnv, VariationGroups


def target_chunk(n_envs: int, vec_env_cls: type, **vec_env_kwargs: object):
    return make_vec_env(
        "sb3_dvla/TargetChunkDict-v0",
        n_envs=n_envs,
        seed=3,
        wrapper_class=ActionChunkWrapper,
        wrapper_kwargs=dict(chunk_size=2),
        vec_env_cls=vec_env_cls,
        vec_env_kwargs=vec_env_kwargs,
    )


def assert_same_steps_as_dummy(vec_env_cls: type, **vec_env_kwargs: object) -> VecEnv:
    """5 Dict-observation envs in ``vec_env_cls`` (2 shards): resets, 10 random steps and the per-env attribute
    calls equal a ``DummyVecEnv``'s; returns the (open) VecEnv under test."""
    dummy, other = target_chunk(5, DummyVecEnv), target_chunk(5, vec_env_cls, n_workers=2, **vec_env_kwargs)
    try:
        assert [len(s) for s in other.shards] == [3, 2]
        a, b = dummy.reset(), other.reset()
        assert all(np.array_equal(a[k], b[k]) for k in a)  # Dict observations, env i seeded 3 + i
        rng = np.random.default_rng(0)
        for _ in range(10):
            actions = rng.uniform(-1, 1, (5, 2, 2)).astype(np.float32)
            (oa, ra, da, ia), (ob, rb, db, ib) = dummy.step(actions), other.step(actions)
            assert all(np.array_equal(oa[k], ob[k]) for k in oa)
            assert np.array_equal(ra, rb) and np.array_equal(da, db)
            assert [sorted(i) for i in ia] == [sorted(i) for i in ib]
        assert other.get_attr("spec", indices=[1, 4]) == dummy.get_attr("spec", indices=[1, 4])
        assert other.env_is_wrapped(ActionChunkWrapper) == [True] * 5
        other.set_attr("tag", 7, indices=[3])
        assert other.get_attr("tag", indices=3) == [7]
    except BaseException:
        other.close()
        raise
    finally:
        dummy.close()
    return other


def test_same_steps_as_dummy_vec_env():
    assert_same_steps_as_dummy(ShardedVecEnv).close()


def test_group_advantages_train_on_sharded_envs():
    """VariationGroups reaches each env through env_method by global index, across the workers."""
    venv = VariationGroups(ShardedVecEnv([scripted_env] * 4, n_workers=2), group_size=2)
    try:
        model = PPO("DVLAPolicy", venv, n_steps=6, batch_size=24, seed=0, normalize_advantage=False)
        model.learn(48, callback=GroupAdvantage())
        assert model.num_timesteps == 48 and np.abs(model.rollout_buffer.advantages).max() > 0.1
    finally:
        venv.close()


def test_bad_worker_count():
    with pytest.raises(ValueError, match="n_workers"):
        ShardedVecEnv([scripted_env], n_workers=0)
