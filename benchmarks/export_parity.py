"""Exported ONNX policies against their zips: the same chunks on 1,000 observations, the same episodes' success.

For each committed headline model (a Meta-World task, MT10 with its hybrid per-task ``K``, a Fetch task):
``sb3-dvla export`` to ONNX, then on observations collected along the zip's own greedy episodes on the
validation pool (10 envs, seed 0; MT10: an equal share per task):

- greedy: ``OnnxPolicy.predict`` against ``model.predict(deterministic=True)``: chunks that differ in any token, and
  the largest difference of the continuous actions;
- sampled: each ``K`` graph fed the Gumbel noise torch's RNG draws in ``predict``'s order
  (``FixedStepsDecoder.draw_noise``) against ``predict(deterministic=False)`` at the same seed, per ``K`` group;
- success: the harness (``sb3_dvla.evaluation``) on the validation pool with the exported policy and with the zip,
  greedy, the same episodes: the per-episode outcomes compared one by one.

Not a timing: it may run beside other jobs. Latency: ``benchmarks/export_latency.py`` (idle cores).

    python benchmarks/export_parity.py [--observations 1000] [--episodes 200]

Writes ``benchmarks/results/export_parity.{json,md}``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from typing import Any, cast

import numpy as np
import torch as th
from common import RL_RESULTS, machine, publish  # benchmarks/common.py

MODELS = {  # label -> committed headline model
    "Meta-World reach-v3 (K = 2)": "hl-dvla-reach-sft50-k2-s0",
    "MT10, hybrid K (50 demos)": "hl-mt10-sft50-hybrid-s0",
    "FetchPickAndPlace (K = 2)": "hl-fetchpickandplace-sft50-k2-s0",
}


def stack(observations: list[Any]) -> Any:
    """Batches of observations (arrays, or dicts of arrays) as one batch."""
    if isinstance(observations[0], dict):
        return {k: np.concatenate([o[k] for o in observations]) for k in observations[0]}
    return np.concatenate(observations)


def take(obs: Any, rows: np.ndarray) -> Any:
    return {k: v[rows] for k, v in obs.items()} if isinstance(obs, dict) else obs[rows]


def greedy_observations(model: Any, units: list[Any], total: int) -> Any:
    """``total`` observations the zip meets on its greedy episodes (validation pool), an equal share per unit."""
    from sb3_dvla.evaluation import make_eval_env

    chunk = model.policy.tokenizer.chunk_size
    found: list[Any] = []
    for unit in units:
        venv, share = make_eval_env(unit, 10, 0, chunk, pool="validation"), total // len(units)
        obs, seen = venv.reset(), 0
        while seen < share:
            found.append(take(obs, np.arange(min(10, share - seen))))
            seen += min(10, share - seen)
            obs = venv.step(model.predict(obs, deterministic=True)[0])[0]
        venv.close()
    return stack(found)


def sampled_mismatches(model: Any, runner: Any, obs: Any, seed: int = 0) -> int:
    """Chunks where a ``K`` graph fed torch's noise differs from ``predict(deterministic=False)``, per ``K``
    group (``predict`` draws one batch's noise across the rows of its group)."""
    from sb3_dvla.export.graph import FixedStepsDecoder

    policy = model.policy
    first = next(iter(obs.values())) if isinstance(obs, dict) else obs
    ks = policy.steps.for_obs(policy.obs_to_tensor(obs)[0], first.shape[0], th.device("cpu")).numpy()
    wrong = 0
    for k in np.unique(ks):
        rows = np.flatnonzero(ks == k)
        part = take(obs, rows)
        th.manual_seed(seed)
        token_noise, choice_noise = FixedStepsDecoder(policy, int(k), deterministic=False).draw_noise(rows.size)
        th.manual_seed(seed)
        expected, _ = model.predict(part, deterministic=False)
        session = runner.sessions[f"{k}/sampled"]
        feed = runner.feed(part)[0] | {"token_noise": token_noise.numpy(), "choice_noise": choice_noise.numpy()}
        actions = session.run(["actions"], feed)[0]
        wrong += int((actions.reshape(rows.size, -1) != expected.reshape(rows.size, -1)).any(axis=1).sum())
    return wrong


def check(name: str, observations: int, episodes: int) -> dict[str, Any]:
    from stable_baselines3 import PPO

    from sb3_dvla.diffusion.tokenizer import ActionTokenizer
    from sb3_dvla.evaluation import evaluate_model, evaluate_units, task_units
    from sb3_dvla.export import OnnxPolicy, export_policy

    record = json.loads((RL_RESULTS / "runs" / f"{name}.json").read_text())
    model = PPO.load(RL_RESULTS / "models" / f"{name}.zip", device="cpu")
    tokenizer = cast(ActionTokenizer, model.policy.tokenizer)
    units = task_units([record["run"]["env_id"]])  # MT10: its ten tasks
    per_unit = max(10, episodes // len(units) // 10 * 10)
    with tempfile.TemporaryDirectory() as folder:
        metadata = export_policy(model, folder)
        runner = OnnxPolicy(folder, threads=1)
        obs = greedy_observations(model, units, observations)
        expected, _ = model.predict(obs, deterministic=True)
        got, _ = runner.predict(obs, deterministic=True)
        batch = expected.shape[0]
        shape = (batch, tokenizer.chunk_size, tokenizer.action_dim)
        tokens_expected, tokens_got = (tokenizer.encode(a.reshape(shape)) for a in (expected, got))
        sampled = sampled_mismatches(model, runner, obs)
        kwargs: dict[str, Any] = dict(modes=["deterministic"], n_envs=10, seed=0, pool="validation")
        zip_rows = evaluate_model(model, units, None, per_unit, **kwargs)
        chunk = tokenizer.chunk_size
        onnx_rows = [row for unit, zrow in zip(units, zip_rows, strict=True)
                     for row in evaluate_units(lambda _k: runner, [unit], [zrow.denoising_steps], per_unit,
                                               chunk_size=chunk, **kwargs)]  # fmt: skip
    outcomes = "".join(r.outcomes for r in zip_rows), "".join(r.outcomes for r in onnx_rows)
    return dict(
        model=name, ks=metadata.ks(), observations=batch,
        greedy_chunks_differing=int((tokens_expected != tokens_got).any(axis=1).sum()),
        greedy_max_abs_action_difference=float(np.abs(expected - got).max()),
        sampled_chunks_differing=sampled,
        episodes=len(outcomes[0]), episodes_per_task=per_unit, zip_success=outcomes[0].count("1") / len(outcomes[0]),
        onnx_success=outcomes[1].count("1") / len(outcomes[1]),
        episodes_differing=sum(a != b for a, b in zip(*outcomes, strict=True)),
    )  # fmt: skip


def markdown(record: dict[str, Any]) -> str:
    lines = [
        "# Exported ONNX policies against their zips",
        "",
        "Generated by `benchmarks/export_parity.py`: each committed headline model exported by `sb3-dvla export` "
        "and run by `sb3_dvla.export.OnnxPolicy` (numpy + onnxruntime), against `model.predict` on observations "
        "from the zip's own greedy episodes on the validation pool; sampled: each K graph fed the Gumbel noise "
        "torch's RNG draws in `predict`'s order, against `predict(deterministic=False)` at the same seed; success: "
        "the evaluation harness, greedy, the same validation episodes for both.",
        "",
        "| model | K | observations | greedy chunks differing | max abs action difference | sampled chunks "
        "differing | episodes (per task) | success zip / ONNX | episodes differing |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, c in record["models"].items():
        lines.append(f"| {label} (`{c['model']}`) | {', '.join(map(str, c['ks']))} | {c['observations']} | "
                     f"{c['greedy_chunks_differing']} | {c['greedy_max_abs_action_difference']:.1e} | "
                     f"{c['sampled_chunks_differing']} | {c['episodes']} ({c['episodes_per_task']}) | "
                     f"{c['zip_success']:.3f} / {c['onnx_success']:.3f} | {c['episodes_differing']} |")  # fmt: skip
    m = record["machine"]
    lines += ["", f"torch {m['torch']}, onnxruntime {record['onnxruntime']}, opset {record['opset']}."]
    return "\n".join(lines) + "\n"


def main() -> None:
    import onnxruntime

    from sb3_dvla.export.exporter import DEFAULT_OPSET

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--observations", type=int, default=1000)
    parser.add_argument("--episodes", type=int, default=200, help="in all (MT10: split over its ten tasks)")
    args = parser.parse_args()
    th.set_num_threads(1)
    models = {label: check(name, args.observations, args.episodes) for label, name in MODELS.items()}
    record = dict(models=models, machine=machine(), onnxruntime=onnxruntime.__version__, opset=DEFAULT_OPSET)
    publish("export_parity", record, markdown)


if __name__ == "__main__":
    main()
