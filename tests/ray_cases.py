"""RayVecEnv on a local Ray: run by ``tests/test_ray.py`` inside a private network namespace (never collected by a
plain ``pytest`` run: the file name does not start with ``test_``)."""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import ray
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv
from test_groups import scripted_env
from test_sharded import assert_same_steps_as_dummy

from sb3_dvla import DVLAMetrics, GroupAdvantage, RayVecEnv, Resumable, VariationGroups
from sb3_dvla.callbacks.resume import read_starts
from sb3_dvla.loopback import inside


@pytest.fixture(scope="module", autouse=True)
def local_ray() -> Iterator[None]:
    assert inside(), "run through tests/test_ray.py (a private network namespace)"
    # the actors unpickle env functions of these test modules: they import them from tests/
    runtime_env = {"env_vars": {"PYTHONPATH": str(Path(__file__).resolve().parent)}}
    ray.init(num_cpus=4, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False,
             runtime_env=runtime_env)  # fmt: skip
    yield
    ray.shutdown()


def kill(actor: object, timeout: float = 30.0) -> None:
    """Kill ``actor`` and return once it is dead: ``ray.kill`` only sends the request, and a call made just
    after it can still be answered by the old process (CI saw this), which would hide the loss under test."""
    ray.kill(actor, no_restart=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            ray.get(actor.pid.remote(), timeout=timeout)  # type: ignore[attr-defined]
        except (ray.exceptions.RayActorError, ray.exceptions.ActorUnavailableError):
            return
        time.sleep(0.05)
    raise AssertionError(f"actor still answers {timeout} s after ray.kill")


def test_same_steps_as_dummy_vec_env():
    remote = assert_same_steps_as_dummy(RayVecEnv)
    assert not remote.native_groups and remote.variation_state() is None
    remote.close()


def test_same_weights_as_dummy_vec_env():
    """A short seeded PPO run with group advantages: bit-identical weights on both VecEnvs."""

    def train(vec_env_cls: type, **kwargs: object) -> dict:
        venv = VariationGroups(vec_env_cls([scripted_env] * 4, **kwargs), group_size=2)
        model = PPO("DVLAPolicy", venv, n_steps=6, batch_size=12, seed=0, normalize_advantage=False)
        model.learn(48, callback=GroupAdvantage())
        venv.close()
        return model.policy.state_dict()

    dummy, remote = train(DummyVecEnv), train(RayVecEnv, n_workers=2)
    assert all(bool((dummy[k] == remote[k]).all()) for k in dummy)


class KillShard(BaseCallback):
    """Kill shard 0's actor at the ``at``-th step (its process dies as a lost node's would), and read the
    callbacks' counts at the end."""

    def __init__(self, venv: RayVecEnv, at: int) -> None:
        super().__init__()
        self.venv, self.at = venv, at
        self.dropped_infos = 0

    def _on_step(self) -> bool:
        self.dropped_infos += sum(bool(i.get("episode_dropped")) for i in self.locals["infos"])
        if self.n_calls == self.at:
            kill(self.venv.actors[0])
        return True


def test_lost_actor_is_restarted_and_its_episodes_dropped():
    """The run goes on; the shard's two running episodes are dropped, counted, warned about and logged; the
    variations VariationGroups pre-assigned are replayed to the new actor (a mismatch would raise)."""
    inner = RayVecEnv([scripted_env] * 4, n_workers=2)
    venv = VariationGroups(inner, group_size=2)
    model = PPO("DVLAPolicy", venv, n_steps=6, batch_size=12, seed=0, normalize_advantage=False)
    kill, metrics, groups = KillShard(inner, at=4), DVLAMetrics(), GroupAdvantage()
    with pytest.warns(RuntimeWarning, match="shard 0 .* was lost"):
        model.learn(72, callback=[kill, metrics, groups])
    assert model.num_timesteps == 72
    assert inner.restarts == 1 and inner.dropped_episodes == 2 == kill.dropped_infos == metrics.dropped_episodes
    assert sum(groups.dropped.values()) <= 2  # groups completed since are forgotten
    assert model.logger.name_to_value.get("rollout/dropped_episodes", 2) == 2
    obs = venv.reset()  # the new actor answers like the old one
    assert obs.shape == (4, 2) and len(set(inner.actor_nodes())) == 1
    venv.close()


def test_lost_actor_during_a_query_drops_at_the_next_step():
    inner = RayVecEnv([scripted_env] * 2, n_workers=2)
    inner.reset()
    kill(inner.actors[1])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert inner.get_attr("pool", indices=[1])[0] == tuple(range(10))
    assert any("shard 1" in str(w.message) for w in caught)
    _, rewards, dones, infos = inner.step(np.zeros((2, 2), dtype=np.float32))
    assert dones[1] and rewards[1] == 0 and infos[1]["episode_dropped"] and "terminal_observation" in infos[1]
    assert not infos[0].get("episode_dropped")
    inner.close()


def test_restart_limit_raises():
    inner = RayVecEnv([scripted_env] * 2, n_workers=1, max_restarts=0)
    inner.reset()
    kill(inner.actors[0])
    with pytest.raises(RuntimeError, match="lost after 0 restarts"):
        inner.step(np.zeros((2, 2), dtype=np.float32))


def test_resumable_run_on_ray(tmp_path):
    """A checkpointed run stopped after one update resumes on a new RayVecEnv and finishes its budget."""

    def run(total: int) -> PPO:
        venv = VariationGroups(RayVecEnv([scripted_env] * 4, n_workers=2), group_size=2)
        model = PPO("DVLAPolicy", venv, n_steps=6, batch_size=12, seed=0, normalize_advantage=False)
        model.learn(total, callback=Resumable(tmp_path / "ckpt", [GroupAdvantage()]))
        venv.close()
        return model

    run(24)
    resumed = run(48)
    starts = read_starts(tmp_path / "ckpt")
    assert len(starts) == 2 and starts[0][0] == 0 and starts[1][0] > 0  # the second start restored a checkpoint
    assert resumed.num_timesteps == 48 and resumed._n_updates == 20  # 2 rollouts x 10 epochs, as one run does


def test_envpool_shards_keep_their_groups():
    """EnvPool shards group their own sub-envs (VariationGroups sets them through the RayVecEnv); group ids are
    unique across shards, G envs share each, and the shards' variation streams can be saved."""
    venv = make_vec_env(
        "sb3_dvla/MetaWorld-reach-v3",
        n_envs=8,
        seed=0,
        vec_env_cls=RayVecEnv,
        vec_env_kwargs=dict(n_workers=2, shard_vec_env="envpool"),
        env_kwargs=dict(episode_steps=16),
    )
    try:
        inner = venv.venv if hasattr(venv, "venv") else venv
        grouped = VariationGroups(venv, group_size=2)
        assert grouped.native and inner.native_groups
        grouped.reset()
        _, _, _, infos = grouped.step(np.zeros((8, 8, 4), dtype=np.float32))
        ids = [info["variation_group"] for info in infos]
        assert sorted(ids.count(g) for g in set(ids)) == [2, 2, 2, 2]
        assert len(inner.variation_state()) == 2
    finally:
        venv.close()
