"""Demonstrations seen through camera images and instructions (sb3_dvla.data.views): exact replay, the cache,
divergence, pixel SFT and its evaluation in the mode it was trained on."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

import sb3_dvla.data.views as views_module
from sb3_dvla.cli import main
from sb3_dvla.data import collect_demos, load_chunk_samples
from sb3_dvla.data.views import ReplayDivergence, View, ViewCache, replay_episode
from sb3_dvla.envs.instructions import INSTRUCTIONS, instruction, tokenize
from sb3_dvla.evaluation import TaskUnit, evaluate_model
from sb3_dvla.zoo import with_view, zip_view

MT10 = "sb3_dvla/MetaWorld-MT10-v3"
TASK = 2  # MT10's third task
PIXELS = View("pixels+proprio", instruction=True)
SMALL = "dict(embed_dim=32, n_layers=1, features_extractor_kwargs=dict(token_dim=16))"


@pytest.fixture(scope="module")
def noisy_demos(tmp_path_factory):
    """Two DART demos (noise 0.1) of one MT10 task: the replay must regenerate the executed noise."""
    root = tmp_path_factory.mktemp("views")
    result = collect_demos(MT10, 2, seeds=[4, 9], root=root, dataset_id="test/mt10-t2/expert-v0",
                           env_kwargs=dict(fixed_task=TASK), progress_bar=False, action_noise=0.1)  # fmt: skip
    return root, result.dataset_id


def test_a_view_replays_the_stored_states_and_renders_each_step(noisy_demos):
    root, dataset_id = noisy_demos
    state = load_chunk_samples([dataset_id], 8, root=root)
    seen = load_chunk_samples([dataset_id], 8, root=root, view=PIXELS)
    obs = seen.observations
    assert set(obs) == {"image", "proprio", "instruction"} and obs["image"].dtype == np.uint8
    n = len(state.chunks)
    assert obs["image"].shape == (n, 64, 64, 3) and np.array_equal(seen.chunks, state.chunks)
    np.testing.assert_array_equal(obs["proprio"], state.observations[:, :4])  # the replay is the stored episode
    task = gym.make(MT10).unwrapped.tasks[TASK]
    assert (obs["instruction"] == tokenize(instruction(task))).all()
    assert len({frame.tobytes() for frame in obs["image"]}) > n // 2  # the arm moves from frame to frame
    env = gym.make(MT10, fixed_task=TASK, chunk_size=None, **PIXELS.make_kwargs())
    first, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs["image"][0], first["image"])  # the first frame is the episode's reset
    env.close()


def test_the_paraphrases_never_reach_training_samples(noisy_demos):
    root, dataset_id = noisy_demos
    ids = {row.tobytes() for row in load_chunk_samples([dataset_id], 8, root=root, view=PIXELS).observations[
        "instruction"]}  # fmt: skip
    paraphrases = {tokenize(p).tobytes() for _, held_out in INSTRUCTIONS.values() for p in held_out}
    assert len(ids) == 1 and not ids & paraphrases


def test_the_cache_is_reused_and_checked(noisy_demos, monkeypatch):
    root, dataset_id = noisy_demos
    first = load_chunk_samples([dataset_id], 8, root=root, view=PIXELS)
    cache = ViewCache(root, dataset_id, PIXELS)
    assert sorted(p.name for p in cache.folder.glob("*.npz")) == ["0.npz", "1.npz"]
    assert 0 < cache.bytes_on_disk() < 12_288 * len(first.chunks) / 3  # compressed: under a third of raw frames

    def no_replay(*args, **kwargs):
        raise AssertionError("replayed although cached")

    monkeypatch.setattr(views_module, "replay_episode", no_replay)
    again = load_chunk_samples([dataset_id], 8, root=root, view=PIXELS)
    for key in first.observations:
        np.testing.assert_array_equal(first.observations[key], again.observations[key])
    stored = cache.load(0, seed=4, length=int((first.episode == 0).sum()) + 1)
    assert stored is not None
    assert cache.load(0, seed=5, length=len(stored["image"])) is None  # another episode's seed: stale
    cache.path(1).write_bytes(b"cut off")  # a damaged file is rebuilt, not trusted
    monkeypatch.undo()
    rebuilt = load_chunk_samples([dataset_id], 8, root=root, view=PIXELS)
    np.testing.assert_array_equal(rebuilt.observations["image"], first.observations["image"])


def test_a_replay_that_leaves_the_stored_states_says_to_recollect(noisy_demos):
    import minari

    from sb3_dvla.data.collect import minari_root

    root, dataset_id = noisy_demos
    with minari_root(root):
        episode = next(minari.load_dataset(dataset_id).iterate_episodes([0]))
    env = gym.make(MT10, fixed_task=TASK, chunk_size=None, **PIXELS.make_kwargs())
    with pytest.raises(ReplayDivergence, match="re-collect"):  # without the DART noise the path drifts away
        replay_episode(env, 4, np.asarray(episode.actions), episode.observations, action_noise=0.0)
    env.close()
    with pytest.raises(ValueError, match="observation-mode wrapper"):
        replay_episode(gym.make(MT10, chunk_size=None), 4, episode.actions, episode.observations)


def test_view_kwargs_and_cache_keys():
    assert View().is_stored and View().make_kwargs() == {}
    assert View("state", instruction=True).make_kwargs() == dict(obs_mode="state", instruction=True)
    assert PIXELS.make_kwargs() == dict(obs_mode="pixels+proprio", instruction=True, image_size=64)
    assert View("pixels", camera="topview", image_size=32).key() == "pixels-task-id-topview-32"
    assert View.of_kwargs(dict(obs_mode="pixels", image_size=32, reward="sparse")) == View("pixels", image_size=32)


def test_pixel_sft_from_the_cli_then_eval_in_its_own_mode(noisy_demos, tmp_path, capsys):
    root, dataset_id = noisy_demos
    out = tmp_path / "pixels.zip"
    assert main(["sft", "--data", dataset_id, "--root", str(root), "--out", str(out), "--obs-mode", "pixels+proprio",
                 "--instruction", "--epochs", "1", "--min-updates", "0", "--batch-size", "32", "--val-fraction", "0",
                 "--no-progress-bar", "--report-every", "0", "--policy-kwargs", SMALL]) == 0  # fmt: skip
    model = PPO.load(out)
    assert model.observation_space["image"].shape == (3, 64, 64)  # SB3's channel-first layout
    assert type(model.policy.features_extractor).__name__ == "MultimodalTokens"  # the default for images
    assert model.sft_info["env_kwargs"]["obs_mode"] == "pixels+proprio" and model.sft_info["config"]["instruction"]
    rows = evaluate_model(
        model, [TaskUnit(MT10, TASK)], [2], 2, modes=["deterministic"], n_envs=2, env_kwargs=dict(paraphrase=1)
    )  # the model's own mode, with a held-out paraphrase
    assert [(r.fixed_task, r.episodes) for r in rows] == [(TASK, 2)]
    capsys.readouterr()
    assert main(["eval", "--model", str(out), "--env", MT10, "--episodes", "1", "--n-envs", "1",
                 "--denoising-steps", "2", "--modes", "deterministic", "--out", str(tmp_path / "eval"),
                 "--env-kwargs", "dict(obs_mode='state', instruction=False)"]) == 1  # fmt: skip
    assert "observation mode the model was trained on" in capsys.readouterr().err
    saved = json.loads((tmp_path / "eval" / "eval.json").read_text()) if (tmp_path / "eval").exists() else None
    assert saved is None  # refused before any episode ran


def test_another_camera_is_refused_for_rl_and_said_at_evaluation(noisy_demos, tmp_path):
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_dvla import InitFromModel

    root, dataset_id = noisy_demos
    out = tmp_path / "corner.zip"  # the suite's default camera: not recorded in the zip
    assert main(["sft", "--data", dataset_id, "--root", str(root), "--out", str(out), "--obs-mode", "pixels",
                 "--epochs", "1", "--min-updates", "0", "--batch-size", "32", "--val-fraction", "0",
                 "--no-progress-bar", "--report-every", "0", "--policy-kwargs", SMALL]) == 0  # fmt: skip
    assert "camera" not in PPO.load(out).sft_info["env_kwargs"]
    view = zip_view(out)  # what sb3-dvla train --sft adds to --env-kwargs
    assert view == dict(obs_mode="pixels", instruction=False, image_size=64)
    assert with_view(["-n", "8"], view) == ["-n", "8", "--env-kwargs", "obs_mode:'pixels'", "instruction:False",
                                            "image_size:64"]  # fmt: skip
    given = ["--env-kwargs", "fixed_task:2", "image_size:32", "--seed", "1"]
    assert with_view(given, view) == ["--env-kwargs", "fixed_task:2", "image_size:32", "obs_mode:'pixels'",
                                      "instruction:False", "--seed", "1"]  # fmt: skip
    assert with_view(given, {}) == given
    model = PPO.load(out)
    with pytest.warns(UserWarning, match="camera='corner' but the env shows camera='table'"):
        evaluate_model(model, [TaskUnit(MT10, TASK)], [2], 1, modes=["deterministic"], n_envs=1,
                       env_kwargs=dict(camera="table"))  # fmt: skip
    for camera, refused in (("table", True), ("corner", False)):
        env = make_vec_env(MT10, 1, env_kwargs=dict(fixed_task=TASK, obs_mode="pixels", camera=camera))
        rl = PPO("DVLAPolicy", env, n_steps=8, batch_size=8, n_epochs=1, policy_kwargs=eval(SMALL))
        if refused:
            with pytest.raises(ValueError, match="make the env with camera='corner'"):
                rl.learn(8, callback=InitFromModel(str(out)))
        else:
            rl.learn(8, callback=InitFromModel(str(out)))
            assert rl.init_from == str(out)
        env.close()


def test_the_rollout_buffer_keeps_images_as_uint8():
    from test_encoders import KWARGS, pixel_env

    model = PPO("DVLAPolicy", pixel_env(), n_steps=4, batch_size=8, n_epochs=1, seed=0, policy_kwargs=KWARGS)
    model.learn(8)
    stored = model.rollout_buffer.observations
    assert stored["image"].dtype == np.uint8 and stored["image"].shape == (8, 3, 64, 64)  # flattened by the update
    assert stored["image"].max() > 0 and stored["proprio"].dtype == np.float32  # frames, not zeros
