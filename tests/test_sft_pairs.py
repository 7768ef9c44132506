"""benchmarks/sft_pairs.py: the SFT start's rows on the very episodes an RL run was evaluated on."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest
from stable_baselines3 import PPO

from sb3_dvla.evaluation import MODES, evaluate_model, paired_difference

ENV = "sb3_dvla/TargetChunk-v0"


pytestmark = pytest.mark.usefixtures("benchmarks_on_path")


def test_sft_rows_are_evaluated_once_on_the_runs_episodes_then_read_back(tmp_path, monkeypatch):
    import sft_pairs

    sft = PPO("DVLAPolicy", ENV, n_steps=8, policy_kwargs=dict(n_bins=8, denoising_steps=2), seed=0)
    sft.save(tmp_path / "sft.zip")
    # the "RL" rows: another model, evaluated as rl_results.py evaluates (10 envs, seed 0, both modes)
    rl = PPO("DVLAPolicy", ENV, n_steps=8, policy_kwargs=dict(n_bins=8, denoising_steps=2), seed=1)
    rl_rows = evaluate_model(rl, [ENV], None, 20, modes=MODES, n_envs=10, seed=0)
    pairs = tmp_path / "pairs"

    got = sft_pairs.sft_rows_for(tmp_path / "sft.zip", rl_rows, pairs)
    direct = evaluate_model(PPO.load(tmp_path / "sft.zip"), [ENV], [2], 20, modes=MODES, n_envs=10, seed=0)
    assert [(r.task, r.denoising_steps, r.mode, r.episodes) for r in got] == [
        (r.task, r.denoising_steps, r.mode, r.episodes) for r in rl_rows
    ]
    assert got[0].outcomes == direct[0].outcomes  # greedy: the same episodes give the same outcomes
    paired_difference(got[0], rl_rows[0])  # pairs up (raises on a length mismatch)

    def no_evaluation(*_args, **_kwargs):
        raise AssertionError("evaluated again although the entry is stored")

    monkeypatch.setattr(sft_pairs, "evaluate_sft", no_evaluation)
    again = sft_pairs.sft_rows_for(tmp_path / "sft.zip", rl_rows, pairs)
    assert [asdict(r) for r in again] == [asdict(r) for r in got]
    # a published eval.json row with outcomes wins over the stored entry; without evaluate, a missing row is skipped
    published = {**asdict(got[0]), "outcomes": "1" * 20, "successes": 20, "success_rate": 1.0}
    (tmp_path / "sft").mkdir()
    (tmp_path / "sft" / "eval.json").write_text(json.dumps({"rows": [published]}))
    assert sft_pairs.sft_rows_for(tmp_path / "sft.zip", rl_rows, pairs)[0].outcomes == "1" * 20
    other = [r for r in rl_rows if r.mode == MODES[0]]
    other[0].episodes = 10
    assert sft_pairs.sft_rows_for(tmp_path / "sft.zip", other, pairs, evaluate=False) == []


def test_a_bc_anchor_start_is_evaluated_on_the_runs_episodes_and_a_name_clash_raises(tmp_path):
    """A BC anchor (``.pt``, the BC-initialised Gaussian's start) gives its rows on the run's episodes (both modes:
    the anchor is deterministic, so they agree), evaluated as the harness runs it; an entry written for another
    start of the same file name is refused, not read as this one's."""
    import sft_pairs

    from sb3_dvla.bc import BCConfig, train_bc
    from sb3_dvla.data import collect_demos
    from sb3_dvla.evaluation import evaluate_units, task_units

    root = tmp_path / "datasets"
    dataset_id = collect_demos(ENV, 8, root=root, progress_bar=False).dataset_id
    anchor = train_bc([dataset_id], tmp_path / "bc.pt", root=root, config=BCConfig(epochs=20, chunk_size=8))
    units = task_units([ENV])
    # the run's rows: a Gaussian's evaluation (K 0); any rows with outcomes of the same episodes pair up
    rl_rows = evaluate_units(lambda _k: anchor, units, [0], 20, modes=MODES, n_envs=10, seed=0, chunk_size=8)
    pairs = tmp_path / "pairs"
    got = sft_pairs.sft_rows_for(tmp_path / "bc.pt", rl_rows, pairs)
    assert [(r.mode, r.denoising_steps, r.episodes) for r in got] == [(m, 0, 20) for m in MODES]
    assert got[0].outcomes == got[1].outcomes == rl_rows[0].outcomes  # the same agent on the same episodes
    (tmp_path / "other").mkdir()
    (tmp_path / "bc.pt").rename(tmp_path / "other" / "bc.pt")
    with pytest.raises(ValueError, match="share the file name"):
        sft_pairs.sft_rows_for(tmp_path / "other" / "bc.pt", rl_rows, pairs, evaluate=False)
