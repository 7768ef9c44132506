"""The README's main job, `sb3-dvla quickstart`, runs end to end (tiny budget) and reports its result."""

from __future__ import annotations

import json

from stable_baselines3 import PPO

from sb3_dvla.cli import main


def test_quickstart_cli(tmp_path, capsys):
    out = tmp_path / "qs"
    argv = ["quickstart", "--timesteps", "256", "--eval-episodes", "8", "--out", str(out), "--no-progress-bar"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "TargetChunk (8 tokens, K=4): success" in printed
    result = json.loads((out / "result.json").read_text())
    assert result["args"]["timesteps"] == 256 and 0.0 <= result["success_greedy"] <= 1.0
    assert PPO.load(out / "model.zip").num_timesteps >= 256
