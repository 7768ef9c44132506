"""A tiny resumable grid job for ``tests/ray_cluster_cases.py``: ``python tests/grid_job.py NAME SEED OUT``.

PPO on ``sb3_dvla/TargetChunk-v0`` for 4 updates, checkpointed after each (``Resumable(env_state="pickle")``, so a
resumed run is bit-identical to an uninterrupted one), ``SB3_DVLA_GRID_JOB_SLEEP`` seconds (default 2) of sleep
after each update so that a node can be killed mid-run; then ``OUT/runs/NAME.json``: its final weights' SHA-256.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_dvla import ActionChunkWrapper, Resumable


class Sleep(BaseCallback):
    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        time.sleep(float(os.environ.get("SB3_DVLA_GRID_JOB_SLEEP", "2")))


def main() -> None:
    name, seed, out = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3])
    th.set_num_threads(1)
    venv = make_vec_env("sb3_dvla/TargetChunk-v0", n_envs=2, seed=seed, wrapper_class=ActionChunkWrapper,
                        wrapper_kwargs=dict(chunk_size=2))  # fmt: skip
    model = PPO("DVLAPolicy", venv, n_steps=8, batch_size=16, n_epochs=2, seed=seed)
    model.learn(64, callback=Resumable(out / "checkpoints" / name, [Sleep()], env_state="pickle"))
    digest = hashlib.sha256(b"".join(t.numpy().tobytes() for t in model.policy.state_dict().values()))
    record = dict(name=name, seed=seed, num_timesteps=model.num_timesteps, weights_sha256=digest.hexdigest())
    path = out / "runs" / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.with_suffix(".tmp").write_text(json.dumps(record))
    path.with_suffix(".tmp").rename(path)


if __name__ == "__main__":
    main()
