"""Ray on a two-node cluster (``ray.cluster_utils.Cluster``, one machine): run by ``tests/test_ray.py`` inside a
private network namespace (not collected by a plain ``pytest`` run)."""

from __future__ import annotations

import json
import logging
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import ray
from ray.cluster_utils import Cluster
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv
from test_groups import scripted_env

from sb3_dvla import GroupAdvantage, RayVecEnv, VariationGroups
from sb3_dvla.callbacks.resume import read_starts
from sb3_dvla.loopback import inside

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "benchmarks"))
from grid import Job, run_local, run_on_ray  # noqa: E402  (benchmarks/grid.py)


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    """A head that runs nothing (0 CPUs) and two worker nodes of 1 CPU each."""
    assert inside(), "run through tests/test_ray.py (a private network namespace)"
    fast_failure_detection = {"health_check_period_ms": 500, "health_check_failure_threshold": 4}
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "_system_config": fast_failure_detection})
    cluster.workers = [cluster.add_node(num_cpus=1) for _ in range(2)]
    ray.init(address=cluster.address, logging_level=logging.WARNING, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(HERE)}})  # fmt: skip
    yield cluster
    ray.shutdown()
    cluster.shutdown()


def test_remote_env_workers_on_two_nodes_give_dummy_vec_env_weights(cluster):
    def train(vec_env_cls: type, **kwargs: object) -> tuple[dict, Any]:
        inner = vec_env_cls([scripted_env] * 4, **kwargs)
        nodes = inner.actor_nodes() if isinstance(inner, RayVecEnv) else None
        venv = VariationGroups(inner, group_size=2)
        model = PPO("DVLAPolicy", venv, n_steps=6, batch_size=12, seed=0, normalize_advantage=False)
        model.learn(48, callback=GroupAdvantage())
        venv.close()
        return model.policy.state_dict(), nodes

    (dummy, _), (remote, nodes) = train(DummyVecEnv), train(RayVecEnv, n_workers=2, spread=True)
    assert len(set(nodes)) == 2  # one actor per worker node
    assert all(bool((dummy[k] == remote[k]).all()) for k in dummy)


def grid(out: Path) -> list[Job]:
    """4 runs of ``tests/grid_job.py`` (seeds 0-3), 1 s of sleep per update."""
    jobs = []
    for seed in range(4):
        name = f"run{seed}"
        command = [sys.executable, str(HERE / "grid_job.py"), name, str(seed), str(out)]
        log, env = out / "logs" / f"{name}.log", {"SB3_DVLA_GRID_JOB_SLEEP": "1"}
        jobs.append(Job(name, command, out / "runs" / f"{name}.json", log, HERE.parent, env))
    return jobs


def records(out: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))}


def test_grid_survives_a_lost_node(cluster, tmp_path):
    """4 runs as Ray tasks; the node of the first run to checkpoint is removed mid-run. Ray retries the task on the
    other node, which resumes it from its checkpoint: all 4 records appear, equal to serial runs' records; a second
    call redoes nothing."""
    serial, remote = tmp_path / "serial", tmp_path / "ray"
    assert run_local(grid(serial), workers=2) == {f"run{s}": 0 for s in range(4)}  # 4 processes, no Ray
    result: dict[str, int] = {}
    runner = threading.Thread(target=lambda: result.update(run_on_ray(grid(remote))))
    runner.start()
    deadline = time.time() + 120
    while not list((remote / "checkpoints").glob("*/checkpoint.pt")) and time.time() < deadline:
        time.sleep(0.2)
    victim_run = next((remote / "checkpoints").glob("*/checkpoint.pt")).parent.name
    node_id = (remote / "logs" / f"{victim_run}.node").read_text()
    (victim,) = [n for n in cluster.workers if n.node_id == node_id]
    cluster.remove_node(victim)
    runner.join(timeout=300)
    assert result == {f"run{s}": 0 for s in range(4)}
    assert records(remote) == records(serial)
    starts = read_starts(remote / "checkpoints" / victim_run)
    assert len(starts) == 2 and starts[1][0] > 0  # the victim's run resumed from a checkpoint
    assert run_on_ray(grid(remote)) == {}  # all done: nothing redone
