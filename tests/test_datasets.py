"""Minari demonstration datasets: round trip, crash safety, resume/append, chunked SFT samples."""

from __future__ import annotations

import json

import minari
import numpy as np
import pytest

import sb3_dvla.data.collect as collect_module
from sb3_dvla.cli import main
from sb3_dvla.data import chunk_episode, collect_demos, load_chunk_samples
from sb3_dvla.data.collect import METADATA_KEY, minari_root

ENV = "sb3_dvla/MetaWorld-reach-v3"


def load(root, dataset_id):
    with minari_root(root):
        return minari.load_dataset(dataset_id)


def test_dataset_round_trip_with_seeds_and_metadata(tmp_path):
    result = collect_demos(ENV, 4, seeds=[3, 5, 8, 13], root=tmp_path, progress_bar=False)
    assert (result.attempted, result.kept) == (4, 4) and result.kept_rate == 1.0
    dataset = load(tmp_path, result.dataset_id)
    assert dataset.total_episodes == 4 and dataset.total_steps == result.total_steps
    meta = json.loads(dataset.storage.metadata[METADATA_KEY])
    assert meta["attempted_seeds"] == [3, 5, 8, 13] and meta["kept_seeds"] == [3, 5, 8, 13]
    assert meta["expert"].startswith("metaworld.policies") and meta["env_kwargs"]["chunk_size"] is None
    assert len(set(meta["variation_seeds"])) == 4
    for episode in dataset.iterate_episodes():
        t = len(episode.actions)
        assert episode.observations.shape == (t + 1, 39) and episode.actions.shape == (t, 4)
        assert episode.rewards.sum() == 1.0 and episode.terminations[-1]  # sparse: success ends it
    # the env is recoverable from the spec (string entry point)
    env = dataset.recover_environment()
    assert env.reset(seed=0)[0].shape == (39,) and env.action_space.shape == (4,)
    assert env.spec.kwargs["chunk_size"] is None and env.spec.additional_wrappers == ()


def test_failed_episodes_are_dropped_and_reported(tmp_path):
    # 10 inner steps are too few for the expert: every episode fails, nothing is written
    with pytest.raises(RuntimeError, match="succeeded in none of 2"):
        collect_demos(ENV, 2, root=tmp_path, env_kwargs=dict(episode_steps=10), progress_bar=False)
    assert not any(p.name == "expert-v0" for p in tmp_path.rglob("*"))


def test_interrupted_run_leaves_no_complete_dataset_and_resumes(tmp_path, monkeypatch):
    real = collect_module.run_episode
    calls = {"n": 0}

    def crash_on_fourth(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt  # what a Ctrl-C or a killed job looks like to the loop
        return real(*args, **kwargs)

    monkeypatch.setattr(collect_module, "run_episode", crash_on_fourth)
    with pytest.raises(KeyboardInterrupt):
        collect_demos(ENV, 5, root=tmp_path, checkpoint_every=2, progress_bar=False)
    dataset_id = collect_module.default_dataset_id(ENV)
    assert not (tmp_path / dataset_id).exists()
    with pytest.raises(Exception):  # noqa: B017  (minari raises its own FileNotFoundError flavour)
        load(tmp_path, dataset_id)
    monkeypatch.setattr(collect_module, "run_episode", real)
    result = collect_demos(ENV, 5, seeds=range(5), root=tmp_path, checkpoint_every=2, progress_bar=False)
    assert result.attempted == 5  # episodes 0-1 came from the checkpoint, 2-4 were run now
    meta = json.loads(load(tmp_path, dataset_id).storage.metadata[METADATA_KEY])
    assert meta["attempted_seeds"] == [0, 1, 2, 3, 4]


def test_append_extends_and_refuses_silent_overwrite(tmp_path):
    first = collect_demos(ENV, 2, root=tmp_path, progress_bar=False)
    with pytest.raises(FileExistsError, match="append"):
        collect_demos(ENV, 2, root=tmp_path, progress_bar=False)
    second = collect_demos(ENV, 2, root=tmp_path, append=True, progress_bar=False)
    assert (first.attempted, second.attempted) == (2, 4)
    meta = json.loads(load(tmp_path, second.dataset_id).storage.metadata[METADATA_KEY])
    assert meta["attempted_seeds"] == [0, 1, 2, 3] and load(tmp_path, second.dataset_id).total_episodes == 4


def test_chunked_samples_match_the_episode_actions(tmp_path):
    result = collect_demos(ENV, 2, root=tmp_path, progress_bar=False)
    samples = load_chunk_samples([result.dataset_id], chunk_size=8, root=tmp_path)
    episode = next(load(tmp_path, result.dataset_id).iterate_episodes())
    t = len(episode.actions)
    np.testing.assert_array_equal(samples.observations[:t], episode.observations[:-1])
    np.testing.assert_array_equal(samples.chunks[0], episode.actions[:8])
    np.testing.assert_array_equal(samples.chunks[t - 1], np.repeat(episode.actions[-1:], 8, axis=0))
    assert samples.valid[t - 1].tolist() == [True] + [False] * 7
    assert samples.chunks.shape == (result.total_steps, 8, 4) and samples.episode.max() == 1
    with pytest.raises(FileNotFoundError, match="sb3-dvla collect"):
        load_chunk_samples(["sb3_dvla/missing/expert-v0"], 8, root=tmp_path)


def test_chunk_episode_padding():
    actions = np.arange(6, dtype=np.float32).reshape(3, 2)
    chunks, valid = chunk_episode(actions, 2)
    assert chunks.tolist() == [[[0, 1], [2, 3]], [[2, 3], [4, 5]], [[4, 5], [4, 5]]]
    assert valid.tolist() == [[True, True], [True, True], [True, False]]


def test_collect_cli_with_dict_observations(tmp_path, capsys):
    argv = [
        "collect",
        "--env",
        "sb3_dvla/FetchReach-v4",
        "--episodes",
        "3",
        "--seeds",
        "0-1,7",
        "--out",
        str(tmp_path),
        "--no-progress-bar",
    ]
    assert main(argv) == 0
    assert "kept 3/3 episodes (100.0%)" in capsys.readouterr().out
    samples = load_chunk_samples(["sb3_dvla/fetchreach-v4/expert-v0"], chunk_size=4, root=tmp_path)
    assert set(samples.observations) == {"observation", "achieved_goal", "desired_goal"}
    assert samples.observations["observation"].shape[1:] == (10,) and samples.chunks.shape[1:] == (4, 4)


def test_action_noise_executes_noisy_actions_and_stores_the_experts_labels(tmp_path):
    """DART: the env steps with ``clip(a* + ε)``, ``ε ~ N(0, σ²)`` from ``default_rng(seed)``; the data holds ``a*``."""
    import gymnasium as gym

    from sb3_dvla.experts import make_expert

    sigma = 0.3
    result = collect_demos(ENV, 2, seeds=[4, 7], root=tmp_path, progress_bar=False, action_noise=sigma,
                           dataset_id="sb3_dvla/reach/dart-v0")  # fmt: skip
    dataset = load(tmp_path, result.dataset_id)
    meta = json.loads(dataset.storage.metadata[METADATA_KEY])
    assert meta["action_noise"] == sigma
    clean = load(tmp_path, collect_demos(ENV, 1, seeds=[4], root=tmp_path, progress_bar=False).dataset_id)
    expert, env = make_expert(ENV), gym.make(ENV, chunk_size=None)
    for seed, episode in zip([4, 7], dataset.iterate_episodes(), strict=True):
        # the labels are the expert's action at each stored state
        expert.reset()
        labels = np.stack([expert.act(o) for o in episode.observations[:-1]])
        np.testing.assert_allclose(episode.actions, labels, atol=1e-6)
        # replaying label + the seed's noise reproduces the stored states; the labels alone do not
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for t, action in enumerate(episode.actions):
            executed = np.clip(action + rng.normal(0.0, sigma, action.shape), -1, 1).astype(np.float32)
            obs = env.step(executed)[0]
            np.testing.assert_array_equal(obs, episode.observations[t + 1])
    first_clean = next(iter(clean.iterate_episodes()))
    first_noisy = next(iter(dataset.iterate_episodes()))
    assert not np.array_equal(first_clean.observations[:5], first_noisy.observations[:5])


def test_action_noise_cannot_extend_demos_of_another_noise(tmp_path):
    collect_demos(ENV, 1, seeds=[0], root=tmp_path, progress_bar=False, action_noise=0.1)
    with pytest.raises(ValueError, match=r"collected with action_noise=0\.1"):
        collect_demos(ENV, 1, seeds=[1], root=tmp_path, progress_bar=False, append=True)
    with pytest.raises(ValueError, match=">= 0"):
        collect_demos(ENV, 1, root=tmp_path, progress_bar=False, action_noise=-0.1, dataset_id="sb3_dvla/x/y-v0")
