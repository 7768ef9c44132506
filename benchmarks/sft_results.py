"""SFT results: MT10 (all ten tasks, joint multi-task SFT) and FetchPickAndPlace, from 10 and 50 demos per task,
evaluated at K = 1, 2, 4 with greedy and sampled decoding, plus the hybrid-K mapping. Also SFT throughput.

Protocol:
- demos: ``collect_demos`` with the scripted expert, sparse reward, training seed pool, reset seeds 0..49 per task
  (MT10: ``sb3_dvla/MetaWorld-MT10-v3`` pinned to each task with ``fixed_task``, so observations carry the
  one-hot task id); "10 demos" uses the first 10 kept episodes of each task, "50" all 50;
- SFT: ``SFTConfig`` below (chunk 8, V = 64, masks covering K in {1, 2, 4}, AdamW lr 1e-3), seed 0;
- evaluation: the shared harness (``sb3_dvla.evaluation``), evaluation seed pool, ``--episodes`` per task and
  (K, mode), 10 parallel envs, seed 0, success = first success within the episode (sparse reward).

    python benchmarks/sft_results.py [--episodes 50] [--out benchmarks/results/sft]
    python benchmarks/sft_results.py --eval-only --denoising-steps 2,4 --modes stochastic   # re-evaluate the zips

``--eval-only`` re-evaluates the committed zips (no demos, no SFT) at the given K and modes and replaces just those
rows in each ``eval.json`` / ``summary.json``; the hybrid mapping is recomputed from the merged rows. It was used
after the sampler's position choice was fixed (docs/changelog.md): sampled rows at K > 1 change, greedy rows cannot.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from stable_baselines3 import PPO

from sb3_dvla.data import collect_demos, load_chunk_samples
from sb3_dvla.evaluation import EvalRow, evaluate_model, write_results
from sb3_dvla.select_k import write_mapping
from sb3_dvla.sft import SFTConfig, train_sft

MT10 = "sb3_dvla/MetaWorld-MT10-v3"
FETCH = "sb3_dvla/FetchPickAndPlace-v4"


def collect(root: Path, demos: int) -> dict[str, list[str]]:
    datasets: dict[str, list[str]] = {MT10: [], FETCH: []}
    for task in range(10):
        r = collect_demos(
            MT10,
            demos,
            root=root,
            dataset_id=f"sb3_dvla/metaworld-mt10-v3/task{task}-expert-v0",
            env_kwargs=dict(fixed_task=task),
            progress_bar=False,
        )
        print(f"MT10 task {task}: kept {r.kept}/{r.attempted}", flush=True)
        datasets[MT10].append(r.dataset_id)
    r = collect_demos(FETCH, demos, root=root, progress_bar=False)
    print(f"FetchPickAndPlace: kept {r.kept}/{r.attempted}", flush=True)
    datasets[FETCH].append(r.dataset_id)
    return datasets


def write_model_results(rows: list[EvalRow], out: Path, name: str, env_id: str) -> tuple[list[dict], dict | None]:
    """eval.json/csv/png under ``out/name`` (and hybrid_steps.json for MT10); returns the row dicts and mapping."""
    write_results(rows, out / name, title=name)
    records = [asdict(r) for r in rows]
    mapping = write_mapping(records, out / name / "hybrid_steps.json") if env_id == MT10 else None
    return records, mapping


def reevaluate(out: Path, steps: list[int], modes: tuple[str, ...], episodes: int, names: list[str] | None) -> None:
    """Re-run the harness on each ``<out>/<name>.zip`` that has an ``eval.json`` and merge the new rows in."""
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else []
    for zip_path in sorted(out.glob("*.zip")):
        name = zip_path.stem
        eval_path = out / name / "eval.json"
        if not eval_path.exists() or (names and name not in names):
            continue
        old = [EvalRow(**r) for r in json.loads(eval_path.read_text())["rows"]]
        env_id = old[0].env_id
        start = time.perf_counter()
        new = evaluate_model(PPO.load(zip_path), [env_id], steps, episodes, n_envs=10, seed=0, modes=modes)
        eval_s = time.perf_counter() - start
        fresh = {(r.task, r.denoising_steps, r.mode): r for r in new}
        rows = [fresh.pop((r.task, r.denoising_steps, r.mode), r) for r in old] + list(fresh.values())
        records, mapping = write_model_results(rows, out, name, env_id)
        for entry in summary:
            if entry["name"] == name:
                entry.update(rows=records, hybrid=mapping, reeval_seconds=round(eval_s, 1))
        summary_path.write_text(json.dumps(summary, indent=2))
        for r in new:
            print(f"{name}  {r.task:<32} K={r.denoising_steps} {r.mode:<13} {r.success_rate:.2f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--demos", type=int, nargs="*", default=[10, 50])
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "sft"))
    parser.add_argument("--data-root", default="datasets")
    parser.add_argument("--only", choices=("mt10", "fetch"), default=None, help="run one suite only")
    parser.add_argument(
        "--min-updates",
        type=int,
        default=0,
        help="raise the epoch count so SFT makes at least this many gradient updates",
    )
    parser.add_argument("--eval-only", action="store_true", help="re-evaluate the existing zips, replacing rows")
    parser.add_argument("--denoising-steps", default="1,2,4", help="with --eval-only: the K values to redo")
    parser.add_argument("--modes", default="deterministic,stochastic", help="with --eval-only: the modes to redo")
    parser.add_argument("--names", default=None, help="with --eval-only: these models only (comma separated)")
    args = parser.parse_args()
    out, root = Path(args.out), Path(args.data_root)
    if args.eval_only:
        steps = [int(k) for k in args.denoising_steps.split(",")]
        names = args.names.split(",") if args.names else None
        reevaluate(out, steps, tuple(args.modes.split(",")), args.episodes, names)
        return
    out.mkdir(parents=True, exist_ok=True)
    datasets = (
        collect(root, max(args.demos))
        if not (root / "sb3_dvla").exists()
        else {
            MT10: [f"sb3_dvla/metaworld-mt10-v3/task{t}-expert-v0" for t in range(10)],
            FETCH: ["sb3_dvla/fetchpickandplace-v4/expert-v0"],
        }
    )
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else []
    for env_id, ids in datasets.items():
        if args.only and args.only not in env_id.lower():
            continue
        for demos in args.demos:
            entry = train_and_evaluate(env_id, ids, demos, args, out, root)
            summary = [e for e in summary if e["name"] != entry["name"]] + [entry]
            (out / "summary.json").write_text(json.dumps(summary, indent=2))


def train_and_evaluate(
    env_id: str, ids: list[str], demos: int, args: argparse.Namespace, out: Path, root: Path
) -> dict[str, Any]:
    """SFT on ``demos`` episodes per dataset, then the harness at K = 1, 2, 4; returns the summary entry."""
    name = f"{env_id.split('/')[1]}-{demos}demos"
    epochs = max(8, 400 // demos)  # about the same number of updates for 10 and 50 demos (MT10)
    if args.min_updates:
        n_samples = len(load_chunk_samples(ids, 8, root=root, max_episodes=demos).chunks)
        epochs = max(epochs, math.ceil(args.min_updates * 256 / n_samples))
    config = SFTConfig(
        epochs=epochs, learning_rate=1e-3, max_episodes=demos, progress_bar=False, checkpoint_every=max(1, epochs // 10)
    )
    start = time.perf_counter()
    sft = train_sft(ids, out / f"{name}.zip", root=root, config=config, tensorboard_log=out / "tb" / name)
    sft_s = time.perf_counter() - start
    print(f"{name}: SFT {sft_s:.0f} s, last {sft.history[-1]}", flush=True)
    model = PPO.load(out / f"{name}.zip")
    start = time.perf_counter()
    rows = evaluate_model(model, [env_id], [1, 2, 4], args.episodes, n_envs=10, seed=0)
    eval_s = time.perf_counter() - start
    records, mapping = write_model_results(rows, out, name, env_id)
    for r in rows:
        print(f"  {r.task:<32} K={r.denoising_steps} {r.mode:<13} {r.success_rate:.2f}", flush=True)
    samples_per_s = sum(h["samples_per_second"] for h in sft.history) / len(sft.history)
    return dict(
        name=name,
        env_id=env_id,
        demos_per_task=demos,
        sft_config=asdict(config),
        min_updates=args.min_updates,
        n_train=sft.n_train,
        n_val=sft.n_val,
        sft_seconds=round(sft_s, 1),
        sft_samples_per_second=round(samples_per_s, 1),
        sft_seconds_per_epoch=round(sft_s / epochs, 2),
        last_epoch=sft.history[-1],
        eval_seconds=round(eval_s, 1),
        rows=records,
        hybrid=mapping,
    )


if __name__ == "__main__":
    main()
