"""Export: the ONNX / TorchScript graphs decode exactly as ``model.predict`` does, greedy token for token and sampled
with the same noise; the numpy + onnxruntime runner needs no torch; the metadata round-trips; bad input says what
to change."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

import sb3_dvla
from sb3_dvla.export import ExportMetadata, OnnxPolicy, export_policy
from sb3_dvla.export.graph import FixedStepsDecoder

pytest.importorskip("onnxruntime")
TARGET = "sb3_dvla/TargetChunk-v0"


def _env(env_id: str) -> gym.Env:
    """The env; TargetChunk as the quickstart runs it (4 x 2 chunks, 8 tokens)."""
    if env_id == TARGET:
        return sb3_dvla.ActionChunkWrapper(gym.make(TARGET, horizon=4), chunk_size=4)
    return gym.make(env_id)


def _model(env_id: str, seed: int = 0, **policy_kwargs: object) -> tuple[PPO, gym.Env]:
    env = _env(env_id)
    model = PPO("DVLAPolicy", env, policy_kwargs=policy_kwargs, n_steps=64, device="cpu", seed=seed)
    # an untrained denoiser's logits are nearly flat; perturb the weights so the decode depends on the observation
    gen = th.Generator().manual_seed(seed)
    with th.no_grad():
        for p in model.policy.denoiser.parameters():
            p.add_(0.5 * th.randn(p.shape, generator=gen))
    return model, env


def _observations(env: gym.Env, n: int) -> np.ndarray | dict[str, np.ndarray]:
    """``n`` reset observations of evaluation-pool variations (seeds from the validation pool)."""
    from sb3_dvla.envs.seeding import NAMED_POOLS

    obs = [env.reset(seed=NAMED_POOLS["validation"][i])[0] for i in range(n)]
    if isinstance(obs[0], dict):
        return {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    return np.stack(obs)


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        (TARGET, dict(denoising_steps=4)),
        ("sb3_dvla/MetaWorld-reach-v3", dict(denoising_steps=2, normalize_observations=True)),
        ("sb3_dvla/MetaWorld-MT10-v3", dict(denoising_steps={0: 4, 1: 2, "default": 1}, task_slice=(39, 49))),
        # its perturbed precision saturates many positions (confidence exactly 0): ties in the reveal choice
        ("sb3_dvla/MetaWorld-reach-v3", dict(denoising_steps=4, output_head="ordinal")),
    ],
    ids=["TargetChunk", "reach-v3", "MT10-hybrid", "reach-v3-ordinal-ties"],
)
def test_the_onnx_greedy_decode_is_predict_token_for_token(tmp_path, env_id, kwargs):
    model, env = _model(env_id, **kwargs)
    export_policy(model, tmp_path)
    runner = OnnxPolicy(tmp_path)
    obs = _observations(env, 64)
    expected, _ = model.predict(obs, deterministic=True)
    got, _ = runner.predict(obs, deterministic=True)
    assert got.shape == expected.shape and got.dtype == expected.dtype
    np.testing.assert_array_equal(got, expected)  # bin centres: equal tokens give equal actions, to the bit
    single = {k: v[0] for k, v in obs.items()} if isinstance(obs, dict) else obs[0]
    np.testing.assert_array_equal(runner.predict(single)[0], model.predict(single, deterministic=True)[0])


def test_the_sampled_graph_with_given_noise_is_predict_s_own_sample(tmp_path):
    """Noise drawn from torch's RNG in predict's order makes the graph give predict's sample at that seed."""
    import onnxruntime as ort

    model, env = _model("sb3_dvla/MetaWorld-reach-v3", denoising_steps=2, temperature=1.6)
    export_policy(model, tmp_path)
    obs = _observations(env, 32)
    decoder = FixedStepsDecoder(model.policy, 2, deterministic=False)
    th.manual_seed(7)
    token_noise, choice_noise = decoder.draw_noise(32)
    th.manual_seed(7)
    expected, _ = model.predict(obs, deterministic=False)
    session = ort.InferenceSession(str(tmp_path / "2-sampled.onnx"), providers=["CPUExecutionProvider"])
    feed = {"obs": obs.astype(np.float32), "token_noise": token_noise.numpy(), "choice_noise": choice_noise.numpy()}
    _, actions = session.run(["tokens", "actions"], feed)
    np.testing.assert_array_equal(actions, expected)
    greedy, _ = model.predict(obs, deterministic=True)
    assert not np.array_equal(actions, greedy)  # the noise mattered
    runner = OnnxPolicy(tmp_path, seed=3)
    again = OnnxPolicy(tmp_path, seed=3)
    np.testing.assert_array_equal(
        runner.predict(obs, deterministic=False)[0], again.predict(obs, deterministic=False)[0]
    )


def test_a_fetch_dict_observation_exports_one_input_per_key(tmp_path):
    model, env = _model("sb3_dvla/FetchPush-v4", denoising_steps=2)
    metadata = export_policy(model, tmp_path)
    assert metadata.inputs == [f"obs.{k}" for k in env.observation_space.spaces]
    obs = _observations(env, 16)
    np.testing.assert_array_equal(OnnxPolicy(tmp_path).predict(obs)[0], model.predict(obs, deterministic=True)[0])


def test_torchscript_export_decodes_as_predict(tmp_path):
    model, env = _model("sb3_dvla/MetaWorld-reach-v3", denoising_steps=2)
    metadata = export_policy(model, tmp_path, fmt="torchscript")
    graph = th.jit.load(str(tmp_path / metadata.graphs["2/greedy"]))
    obs = _observations(env, 8)
    _, actions = graph(th.as_tensor(obs, dtype=th.float32))
    np.testing.assert_array_equal(actions.numpy(), model.predict(obs, deterministic=True)[0])


def test_the_metadata_round_trips_and_says_what_a_runner_needs(tmp_path):
    model, _ = _model("sb3_dvla/MetaWorld-MT10-v3", denoising_steps={0: 4, "default": 1}, task_slice=(39, 49))
    written = export_policy(model, tmp_path)
    loaded = ExportMetadata.load(tmp_path)
    assert loaded == written
    assert loaded.steps == {"0": 4, "default": 1} and loaded.ks() == [1, 4] and loaded.task_slice == [39, 49]
    assert loaded.chunk_size * loaded.action_dim == model.policy.tokenizer.n_tokens == len(loaded.bin_low)
    assert sorted(loaded.graphs) == ["1/greedy", "1/sampled", "4/greedy", "4/sampled"]
    assert all((tmp_path / name).is_file() for name in loaded.graphs.values())
    data = json.loads((tmp_path / "dvla_export.json").read_text())
    data["version"] = 99
    (tmp_path / "dvla_export.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="export format 99"):
        ExportMetadata.load(tmp_path)


def test_the_runner_imports_neither_torch_nor_sb3(tmp_path):
    """``runner.py`` alone, loaded by path in a fresh interpreter, runs an export with numpy and onnxruntime."""
    model, env = _model(TARGET, denoising_steps=2)
    export_policy(model, tmp_path / "export")
    obs = _observations(env, 4)
    np.save(tmp_path / "obs.npy", obs)
    runner = Path(sb3_dvla.__file__).parent / "export" / "runner.py"
    code = (
        "import importlib.util, sys, numpy as np\n"
        f"spec = importlib.util.spec_from_file_location('runner', {str(runner)!r})\n"
        "module = importlib.util.module_from_spec(spec); spec.loader.exec_module(module)\n"
        f"policy = module.OnnxPolicy({str(tmp_path / 'export')!r})\n"
        f"actions, _ = policy.predict(np.load({str(tmp_path / 'obs.npy')!r}))\n"
        f"np.save({str(tmp_path / 'actions.npy')!r}, actions)\n"
        "assert not {'torch', 'stable_baselines3', 'sb3_dvla', 'gymnasium'} & set(sys.modules), sorted(sys.modules)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=120)
    np.testing.assert_array_equal(np.load(tmp_path / "actions.npy"), model.predict(obs, deterministic=True)[0])


def test_export_refuses_what_it_does_not_support(tmp_path):
    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match="supports models whose policy is a DVLAPolicy"):
        export_policy(PPO("MlpPolicy", env, device="cpu"), tmp_path)
    model, _ = _model(TARGET, denoising_steps=2)
    with pytest.raises(ValueError, match="choose one of"):
        export_policy(model, tmp_path, fmt="tflite")  # type: ignore[arg-type]
    with pytest.raises(FileNotFoundError, match=r"no dvla_export\.json"):
        OnnxPolicy(tmp_path / "nothing")


def test_the_cli_exports_a_zip(tmp_path, capsys):
    from sb3_dvla.cli import main

    model, env = _model(TARGET, denoising_steps=2)
    model.save(tmp_path / "model.zip")
    assert main(["export", str(tmp_path / "model.zip"), "--out", str(tmp_path / "onnx")]) == 0
    assert "wrote 2 onnx graphs (K = [2]" in capsys.readouterr().out
    obs = _observations(env, 4)
    np.testing.assert_array_equal(
        OnnxPolicy(tmp_path / "onnx").predict(obs)[0], model.predict(obs, deterministic=True)[0]
    )
    assert main(["export", str(tmp_path / "missing.zip"), "--out", str(tmp_path / "x")]) == 1
    assert "no model zip at" in capsys.readouterr().err


def test_a_hub_folder_holds_what_huggingface_sb3_uploads_and_loads_with_sb3_dvla(tmp_path):
    """``package_folder``: zip, config, results (return and success), model card with its metrics, replay video,
    ONNX export; the packaged zip loads with ``PPO.load`` and decodes as the original."""
    from huggingface_hub import ModelCard

    from sb3_dvla.export.hub import package_folder

    model, env = _model("sb3_dvla/MetaWorld-reach-v3", denoising_steps=1)
    folder = package_folder(model, "sb3_dvla/MetaWorld-reach-v3", tmp_path / "hub", repo_id="me/dvla-reach",
                            episodes=10, video_length=4, onnx=True)  # fmt: skip
    names = {p.name for p in folder.iterdir()}
    assert {"ppo-dvla-sb3_dvla-MetaWorld-reach-v3.zip", "config.json", "results.json", "README.md",
            "replay.mp4", "onnx"} <= names  # fmt: skip
    results = json.loads((folder / "results.json").read_text())
    assert results["success_episodes"] == 10 and results["pool"] == "validation" and 0 <= results["success_rate"] <= 1
    card = ModelCard.load(folder / "README.md")
    metrics = {r.metric_type: r.metric_value for r in card.data.eval_results}
    assert metrics["success_rate"] == f"{results['success_rate']:.3f}" and "sb3_dvla" in card.data.tags
    assert 'load_from_hub("me/dvla-reach", "ppo-dvla-sb3_dvla-MetaWorld-reach-v3.zip")' in card.text
    assert json.loads((folder / "config.json").read_text())["policy_class"]  # the zip's data entry
    loaded = PPO.load(folder / "ppo-dvla-sb3_dvla-MetaWorld-reach-v3.zip", device="cpu")
    obs = _observations(env, 8)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(
        OnnxPolicy(folder / "onnx").predict(obs)[0], model.predict(obs, deterministic=True)[0]
    )


def test_huggingface_sb3_packages_a_dvla_model_up_to_the_upload(tmp_path, monkeypatch):
    """``huggingface_sb3.package_to_hub`` itself on a DVLAPolicy model, with the two network calls (create the
    repo, upload the folder) replaced by a recorder: the folder it would upload, and its zip loads."""
    hub = pytest.importorskip("huggingface_sb3.push_to_hub")
    uploaded = tmp_path / "uploaded"

    class OfflineApi:
        def __init__(self, token: object = None) -> None:
            pass

        def create_repo(self, repo_id: str, exist_ok: bool = False) -> object:
            return type("Url", (), {"repo_id": repo_id})()

        def upload_folder(self, repo_id: str, folder_path: object, commit_message: object = None) -> None:
            import shutil

            shutil.copytree(folder_path, uploaded)

    monkeypatch.setattr(hub, "HfApi", OfflineApi)
    reach = "sb3_dvla/MetaWorld-reach-v3"
    model, env = _model(reach, denoising_steps=1)
    from stable_baselines3.common.vec_env import DummyVecEnv

    # its replay step needs a rendering env (it writes the mp4 with an ffmpeg binary, absent here: no replay.mp4)
    venv = DummyVecEnv([lambda: gym.make(reach, render_mode="rgb_array", max_episode_steps=16)])
    hub.package_to_hub(model, "dvla-reach", "PPO", reach, venv, "me/dvla-reach", n_eval_episodes=1, video_length=2)
    assert {"dvla-reach.zip", "config.json", "results.json", "README.md"} <= {p.name for p in uploaded.iterdir()}
    loaded = PPO.load(uploaded / "dvla-reach.zip", device="cpu")
    obs = _observations(env, 4)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_the_cli_packages_a_hub_folder(tmp_path, capsys):
    from sb3_dvla.cli import main

    model, _ = _model("sb3_dvla/MetaWorld-reach-v3", denoising_steps=1)
    model.save(tmp_path / "model.zip")
    args = ["package", str(tmp_path / "model.zip"), "--env", "sb3_dvla/MetaWorld-reach-v3", "--repo-id", "me/x",
            "--out", str(tmp_path / "hub"), "--episodes", "10", "--video-length", "0"]  # fmt: skip
    assert main(args) == 0 and "wrote the Hub folder" in capsys.readouterr().out
    assert (tmp_path / "hub" / "README.md").is_file() and not (tmp_path / "hub" / "replay.mp4").exists()
