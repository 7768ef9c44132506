"""A Hugging Face Hub model folder for a ``DVLAPolicy`` zip, as ``huggingface_sb3.package_to_hub`` builds one.

:func:`package_folder` writes, into a local folder: the model zip, ``config.json`` (the zip's ``data`` and SB3's
system info), ``results.json`` (mean and std of the return, and the success rate with its episodes, pool and
``K``, from :mod:`sb3_dvla.evaluation`), ``replay.mp4`` (SB3's ``VecVideoRecorder``; skipped with
``video_length=0``), a model card ``README.md`` (``huggingface_hub.ModelCard``, with the metrics in its
``model-index`` and how to load the zip) and, with ``onnx=True``, the ``sb3-dvla export`` of it in ``onnx/``.
:func:`push_folder` uploads such a folder (``HfApi.create_repo`` + ``upload_folder``): the one step that needs the
network, untested here, as no hub is reachable. ``PPO.load`` restores the zip with only ``sb3_dvla`` installed.
"""

from __future__ import annotations

import datetime
import json
import tempfile
import zipfile
from pathlib import Path
from typing import Any, cast

TAGS = ["deep-reinforcement-learning", "reinforcement-learning", "stable-baselines3", "sb3_dvla", "discrete-diffusion"]
CARD = """
---
{{ card_data }}
---

# DVLAPolicy (PPO) on **{{ env_id }}**

A masked discrete-diffusion action policy trained with PPO by [sb3_dvla](https://github.com/) (dVLA-RL,
arXiv:2606.23623): action chunks of {{ chunk }} steps x {{ dims }} dims, {{ bins }} bins per dimension, decoded in
{{ steps }} denoising steps.

{{ results }}

## Usage

```python
import sb3_dvla  # registers DVLAPolicy and the sb3_dvla/... env ids
from huggingface_sb3 import load_from_hub
from stable_baselines3 import PPO

model = PPO.load(load_from_hub("{{ repo_id }}", "{{ model_file }}"))
chunk, _ = model.predict(obs, deterministic=True)
```

Without torch: the `onnx/` folder (when present) runs with numpy and onnxruntime,
`sb3_dvla.export.OnnxPolicy("onnx").predict(obs)` (or its single file `sb3_dvla/export/runner.py`).
"""


def write_config(model_zip: Path, folder: Path) -> None:
    """``config.json``: the zip's ``data`` entry with SB3's system info (huggingface_sb3's layout)."""
    import stable_baselines3

    with zipfile.ZipFile(model_zip) as archive:
        data = json.loads(archive.read("data"))
    data["system_info"] = stable_baselines3.get_system_info(print_info=False)[0]
    (folder / "config.json").write_text(json.dumps(data))


def evaluate(model: Any, env_id: str, episodes: int, pool: str, ledger: Any = None) -> dict[str, Any]:
    """``results.json``'s figures: the return by SB3's ``evaluate_policy`` and the success by the harness, greedy,
    on ``episodes`` episodes per task of the seed pool ``pool`` (10 envs, seed 0)."""
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_dvla.evaluation import TaskUnit, evaluate_model, make_eval_env, task_units

    units = task_units([env_id])
    rows = evaluate_model(model, units, None, episodes, modes=["deterministic"], n_envs=10, seed=0, pool=pool,
                          ledger=ledger)  # fmt: skip
    venv = make_eval_env(TaskUnit(env_id), 10, 0, model.policy.tokenizer.chunk_size, pool=pool)  # MT10: all tasks
    mean_reward, std_reward = cast(tuple[float, float], evaluate_policy(model, venv, episodes, deterministic=True))
    venv.close()
    outcomes = "".join(r.outcomes for r in rows)
    return dict(
        mean_reward=float(mean_reward), std_reward=float(std_reward), is_deterministic=True,
        n_eval_episodes=episodes, success_rate=outcomes.count("1") / len(outcomes), success_episodes=len(outcomes),
        pool=pool, denoising_steps={r.task: r.denoising_steps for r in rows},
        eval_datetime=datetime.datetime.now().isoformat(),
    )  # fmt: skip


def write_replay(model: Any, env_id: str, folder: Path, video_length: int) -> Path | None:
    """``replay.mp4`` of the greedy policy (SB3's ``VecVideoRecorder``, ``video_length`` chunk steps); None when
    the env cannot render (the package goes on without it)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecVideoRecorder

    chunk = model.policy.tokenizer.chunk_size
    with tempfile.TemporaryDirectory() as videos:
        try:
            venv = DummyVecEnv([lambda: gym.make(env_id, render_mode="rgb_array", chunk_size=chunk)])
            recorder = VecVideoRecorder(venv, videos, record_video_trigger=lambda step: step == 0,
                                        video_length=video_length, name_prefix="replay")  # fmt: skip
            obs = recorder.reset()
            for _ in range(video_length):
                obs = recorder.step(model.predict(obs, deterministic=True)[0])[0]
            recorder.close()
        except (TypeError, NotImplementedError, gym.error.Error) as error:  # no render_mode / chunk_size
            print(f"no replay video: {env_id} did not render ({error})")
            return None
        found = sorted(Path(videos).glob("*.mp4"))
        if not found:
            return None
        target = folder / "replay.mp4"
        target.write_bytes(found[0].read_bytes())
        return target


def model_card(env_id: str, repo_id: str, model_file: str, policy: Any, results: dict[str, Any]) -> Any:
    """The model card: metadata (library, tags, ``model-index`` with the return and the success rate) and text."""
    from huggingface_hub import ModelCard, ModelCardData
    from huggingface_hub.repocard_data import EvalResult

    metrics = [("mean_reward", f"{results['mean_reward']:.2f} +/- {results['std_reward']:.2f}"),
               ("success_rate", f"{results['success_rate']:.3f}")]  # fmt: skip
    results_of = [EvalResult(task_type="reinforcement-learning", dataset_type=env_id, dataset_name=env_id,
                             metric_type=name, metric_value=value) for name, value in metrics]  # fmt: skip
    data = ModelCardData(library_name="stable-baselines3", tags=[env_id, *TAGS], eval_results=results_of,
                         model_name=f"DVLAPolicy-PPO-{env_id.replace('/', '-')}")  # fmt: skip
    tokenizer = policy.tokenizer
    text = (f"Greedy on {results['success_episodes']} episodes of the `{results['pool']}` seed pool: success "
            f"{results['success_rate']:.3f}, return {results['mean_reward']:.2f} +/- {results['std_reward']:.2f} "
            f"({results['n_eval_episodes']} episodes).")  # fmt: skip
    return ModelCard.from_template(data, template_str=CARD, env_id=env_id, repo_id=repo_id, model_file=model_file,
                                   chunk=tokenizer.chunk_size, dims=tokenizer.action_dim, bins=tokenizer.n_bins,
                                   steps=policy.steps.to_spec(), results=text)  # fmt: skip


def package_folder(
    model: Any,
    env_id: str,
    out: str | Path,
    repo_id: str,
    episodes: int = 10,
    video_length: int = 200,
    pool: str = "validation",
    onnx: bool = False,
    ledger: Any = None,
) -> Path:
    """Write the Hub folder of ``model`` (an SB3 model or a zip path) on ``env_id`` into ``out``; returns it.

    :param repo_id: ``user/name`` on the Hub (written into the card's usage; nothing is uploaded).
    :param pool: the evaluation seed pool (``"test"`` needs a ``ledger``, as for any test-pool evaluation).
    :raises ValueError: for a policy that is not a ``DVLAPolicy`` (:func:`sb3_dvla.export.load_dvla`).
    """
    from sb3_dvla.export.exporter import export_policy, load_dvla

    model = load_dvla(model)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    model_file = f"ppo-dvla-{env_id.replace('/', '-')}.zip"
    model.save(folder / model_file)
    write_config(folder / model_file, folder)
    results = evaluate(model, env_id, episodes, pool, ledger)
    (folder / "results.json").write_text(json.dumps(results, indent=1))
    if video_length > 0:
        write_replay(model, env_id, folder, video_length)
    model_card(env_id, repo_id, model_file, model.policy, results).save(folder / "README.md")
    if onnx:
        export_policy(model, folder / "onnx")
    return folder


def push_folder(folder: str | Path, repo_id: str, token: str | None = None, commit_message: str | None = None) -> Any:
    """Upload a :func:`package_folder` folder to the Hub (the network step); returns the repo URL."""
    from huggingface_hub import HfApi

    api = HfApi(token=token)
    url = api.create_repo(repo_id=repo_id, exist_ok=True)
    api.upload_folder(repo_id=repo_id, folder_path=str(folder), commit_message=commit_message or "sb3_dvla model")
    return url
