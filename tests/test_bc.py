"""The continuous BC anchor learns the demonstrated chunks and runs in the evaluation harness."""

from __future__ import annotations

import numpy as np

from sb3_dvla.bc import BCConfig, load_bc, train_bc
from sb3_dvla.data import collect_demos
from sb3_dvla.evaluation import evaluate_units, task_units


def test_bc_anchor_learns_target_chunk_and_reloads(tmp_path):
    root = tmp_path / "datasets"
    dataset_id = collect_demos("sb3_dvla/TargetChunk-v0", 24, root=root, progress_bar=False).dataset_id
    config = BCConfig(epochs=300, chunk_size=2, drop_partial_chunks=True, hidden=(64,), learning_rate=3e-3)
    units = task_units(["sb3_dvla/TargetChunk-v0"])
    untrained = train_bc([dataset_id], tmp_path / "none.pt", root=root, config=BCConfig(epochs=0, chunk_size=2))

    def success(agent) -> float:
        rows = evaluate_units(lambda _k: agent, units, [0], 40, modes=["deterministic"], n_envs=4, chunk_size=2)
        return rows[0].success_rate

    assert success(untrained) <= 0.3  # an untrained MLP cannot name all four tokens of the chunk
    agent = train_bc([dataset_id], tmp_path / "bc.pt", root=root, config=config)
    assert success(agent) == 1.0
    again = load_bc(tmp_path / "bc.pt")
    obs = np.eye(4, dtype=np.float32)
    np.testing.assert_array_equal(agent.predict(obs)[0], again.predict(obs)[0])
    assert agent.predict(obs[0])[0].shape == (2, 2)


def test_bc_cli_writes_the_anchor_and_its_evaluation(tmp_path, capsys):
    from sb3_dvla.cli import main as cli

    root = tmp_path / "datasets"
    dataset_id = collect_demos("sb3_dvla/TargetChunk-v0", 8, root=root, progress_bar=False).dataset_id
    cli(["bc", "--data", dataset_id, "--root", str(root), "--out", str(tmp_path / "bc.pt"), "--epochs", "5",
         "--chunk-size", "2", "--eval-episodes", "4", "--eval-out", str(tmp_path / "eval")])  # fmt: skip
    assert "TargetChunk-v0: success" in capsys.readouterr().out
    assert (tmp_path / "bc.pt").is_file() and (tmp_path / "eval" / "eval.png").is_file()
