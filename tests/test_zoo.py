"""rl_zoo3's own trainer runs DVLAPolicy from a plain YAML file, with stock PPO and the stock buffer."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import PPO

import sb3_dvla
from sb3_dvla import DVLAPolicy

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("env_id", ["sb3_dvla/TargetChunk-v0", "sb3_dvla/TargetChunkDict-v0"])
def test_zoo_train_writes_a_loadable_model(tmp_path, env_id):
    cmd = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        env_id,
        "--conf-file",
        str(ROOT / "zoo_configs" / "ppo.yml"),
        "--gym-packages",
        "sb3_dvla",
        "-f",
        str(tmp_path),
        "--eval-freq",
        "-1",
        "-n",
        "512",
        "--seed",
        "0",
        "--log-interval",
        "-1",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    name = env_id.replace("/", "-")  # rl_zoo3's folder name for a namespaced id
    (model_path,) = tmp_path.glob(f"ppo/{name}_1/{name}.zip")
    model = PPO.load(model_path)
    assert isinstance(model.policy, DVLAPolicy)
    assert model.num_timesteps >= 512
    env = sb3_dvla.TargetChunkEnv(dict_obs=env_id.endswith("Dict-v0"))
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == (2, 2) and np.all(np.abs(action) <= 1)
