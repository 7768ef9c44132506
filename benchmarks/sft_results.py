"""The SFT zips that RL starts from, made with the ``sb3-dvla sft`` defaults, evaluated at K = 1, 2, 4.

Each published model is the model of the defaults' setting (``sft_sweep.DEFAULT_SETTING``) that an anchor script
trained and scored next to its anchors on the same demos and evaluation episodes (so no second training run can
differ from the scored one):

- MT10 joint models from 10 and 50 demos per task: ``benchmarks/mt10_sft.py --demos N``;
- the MT50 joint model from 50 demos per task: ``benchmarks/mt10_sft.py --benchmark MT50 --skip-single --skip-bc``
  (evaluated at K = 2 only: 50 tasks x 50 episodes per (K, mode));
- single-task reach-v3 (50 demos), push-v3 (10 demos): ``benchmarks/sft_sweep.py`` (``--demos 10,50,200``);
- FetchPickAndPlace and FetchPush (50 demos): ``benchmarks/sft_sweep.py --tasks FetchPickAndPlace-v4,FetchPush-v4
  --out benchmarks/results/sft_fetch``.

This script copies each into ``benchmarks/results/sft/defaults/<name>.zip`` (and a single-task source's continuous
BC anchor, when its model is on disk, into ``<name>-bc.pt``: the start of ``zoo_configs/ppo_gaussian_bc.yml``) and
runs the shared harness at K = 1, 2, 4, greedy and sampled (evaluation pool, ``--episodes`` per task and (K, mode),
10 envs, seed 0: the anchor scripts' episodes), writing ``<name>/eval.{json,csv,png}``, the hybrid mapping for MT10
(``hybrid_steps.json``, ``sb3-dvla select-k``'s rule) and ``summary.json``: per model and task the success at each
(K, mode), the continuous BC anchor's greedy success on the same demos and episodes (from the anchor script's
record), the SFT epochs, and a check that the K = 2 greedy rate equals the one the anchor script recorded. Models
whose source is missing are listed and skipped; ones already in ``summary.json`` from the same source zip are
skipped too (a model from an earlier defaults' source is replaced), unless ``--force`` (a source zip rebuilt by
``sft_sweep.py --rebuild-models``; the entry's ``k2_greedy_matches_record`` then says whether it scores what the
anchor script recorded for the original).

    python benchmarks/sft_results.py [--episodes 50] [--names MetaWorld-MT10-v3-50demos,...] [--force]

The zips in ``benchmarks/results/sft/`` itself are the earlier recipe's (lr 1e-3 for a fixed epoch count on raw
observations); the RL records under ``benchmarks/results/rl/`` started from them, so they stay as they are.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from common import RESULTS  # benchmarks/common.py
from sft_sweep import ANCHOR, DEFAULT_SETTING, check_defaults, greedy, model_path  # benchmarks/sft_sweep.py

MT10, MT50 = "sb3_dvla/MetaWorld-MT10-v3", "sb3_dvla/MetaWorld-MT50-v3"
OUT = RESULTS / "sft" / "defaults"
STEPS = (1, 2, 4)  #: the K a published model is evaluated at (a source's ``steps`` where set)


def joint_source(demos: int, benchmark: str = "MT10", **extra: Any) -> dict[str, Any]:
    """An MT10 / MT50 joint model of ``benchmarks/mt10_sft.py``."""
    cells = RESULTS / f"{benchmark.lower()}_sft" / f"{demos}demos" / "cells.json"
    zip_path = cells.parent / "models" / f"joint-{DEFAULT_SETTING}.zip"
    return dict(env_id=f"sb3_dvla/MetaWorld-{benchmark}-v3", zip=zip_path, cells=cells, demos=demos, **extra)


def sweep_source(env_id: str, task: str, demos: int, folder: str = "sft_sweep") -> dict[str, Any]:
    cells = RESULTS / folder / "cells.json"
    zip_path = model_path(cells.parent, task, demos, DEFAULT_SETTING)
    bc = model_path(cells.parent, task, demos, ANCHOR)
    return dict(env_id=env_id, zip=zip_path, cells=cells, demos=demos, task=task, bc=bc)


SOURCES: dict[str, dict[str, Any]] = {
    "MetaWorld-MT10-v3-50demos": joint_source(50),
    "MetaWorld-MT10-v3-10demos": joint_source(10),
    "MetaWorld-reach-v3-50demos": sweep_source("sb3_dvla/MetaWorld-reach-v3", "reach-v3", 50),
    "MetaWorld-push-v3-10demos": sweep_source("sb3_dvla/MetaWorld-push-v3", "push-v3", 10),
    "FetchPickAndPlace-v4-50demos": sweep_source(
        "sb3_dvla/FetchPickAndPlace-v4", "FetchPickAndPlace-v4", 50, "sft_fetch"
    ),
    "FetchPush-v4-50demos": sweep_source("sb3_dvla/FetchPush-v4", "FetchPush-v4", 50, "sft_fetch"),
    "MetaWorld-MT50-v3-50demos": joint_source(50, "MT50", steps=(2,)),
}
MULTI = (MT10, MT50)  #: the ids whose models are per-task joint models


def recorded(source: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per task label: the anchor script's K = 2 greedy rate of the default model and the BC anchor's rate."""
    cells = json.loads(Path(source["cells"]).read_text())
    out: dict[str, dict[str, float]] = {}
    if source["env_id"] in MULTI:
        from sb3_dvla.envs.metaworld import benchmark_tasks

        names = [str(n) for n in (benchmark_tasks(source["env_id"]) or [])]
        suite = source["env_id"].split("-")[1]  # MT10 / MT50
        for c in cells:
            key = {"joint": "sft", "bc": "bc"}.get(c["kind"])
            if key and c["setting"] in (DEFAULT_SETTING, ANCHOR):
                out.setdefault(f"{suite}/{names[c['task']]}", {})[key] = c["greedy"]
        return out
    rates = {key: greedy(cells, source["task"], setting, source["demos"])
             for key, setting in (("sft", DEFAULT_SETTING), ("bc", ANCHOR))}  # fmt: skip
    return {source["task"]: {key: rate for key, rate in rates.items() if rate is not None}}


def publish(name: str, source: dict[str, Any], episodes: int) -> dict[str, Any]:
    from stable_baselines3 import PPO

    from sb3_dvla.evaluation import evaluate_model, write_results
    from sb3_dvla.select_k import write_mapping

    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.zip"
    shutil.copyfile(source["zip"], path)
    model = PPO.load(path, device="cpu")
    start = time.perf_counter()
    steps = source.get("steps", STEPS)
    rows = evaluate_model(model, [source["env_id"]], list(steps), episodes, n_envs=10, seed=0)
    eval_s = time.perf_counter() - start
    write_results(rows, OUT / name, title=f"{name} (sb3-dvla sft defaults)")
    records = [asdict(r) for r in rows]
    hybrid = source["env_id"] in MULTI and tuple(steps) == STEPS  # select-k's map needs every K
    mapping = write_mapping(records, OUT / name / "hybrid_steps.json") if hybrid else None
    anchors = recorded(source)
    by_task: dict[str, dict[str, Any]] = {}
    for r in rows:
        label = r.task if source["env_id"] in MULTI else source["task"]
        mode = "greedy" if r.mode == "deterministic" else "sampled"
        by_task.setdefault(label, dict(anchors.get(label, {})))[f"K{r.denoising_steps}_{mode}"] = r.success_rate
    for entry in by_task.values():  # the harness is deterministic given the seed: the same rate again
        entry["k2_greedy_matches_record"] = entry.get("sft") == entry["K2_greedy"]
    info = getattr(model, "sft_info", {}) or {}
    return dict(name=name, env_id=source["env_id"], demos_per_task=source["demos"], source=str(source["zip"]),
                best_epoch=info.get("best_epoch"), epochs_run=info.get("epochs_run"), eval_seconds=round(eval_s, 1),
                by_task=by_task, hybrid=mapping, rows=records)  # fmt: skip


def table(summary: list[dict[str, Any]]) -> str:
    lines = [
        "| model | task | K=1 | K=2 | K=4 | K=2 sampled | BC anchor | epochs (kept / run) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for entry in summary:
        for label, e in entry["by_task"].items():
            rates = [e.get(key) for key in ("K1_greedy", "K2_greedy", "K4_greedy", "K2_sampled", "bc")]
            texts = " | ".join("-" if rate is None else f"{rate:.2f}" for rate in rates)
            lines.append(f"| {entry['name']} | {label} | {texts} | {entry['best_epoch']} / {entry['epochs_run']} |")
    return "\n".join(lines)


def page(summary: list[dict[str, Any]], episodes: int) -> str:
    """``results.md``: the table of every published model."""
    header = (
        f"# The SFT zips RL starts from (`sb3-dvla sft` defaults; greedy unless marked; {episodes} evaluation "
        "episodes per task and K, seed 0; benchmarks/sft_results.py)\n\n"
    )
    return header + table(summary) + "\n"


def main() -> None:
    import torch as th

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--names", default=",".join(SOURCES), help="models to publish, comma separated")
    parser.add_argument("--force", action="store_true", help="publish again from an unchanged source path")
    args = parser.parse_args()
    th.set_num_threads(1)
    check_defaults()
    store = OUT / "summary.json"
    summary: list[dict[str, Any]] = json.loads(store.read_text()) if store.exists() else []
    for name in args.names.split(","):
        source = SOURCES[name]
        bc, bc_copy = source.get("bc"), OUT / f"{name}-bc.pt"  # the BC anchor, for zoo_configs/ppo_gaussian_bc.yml
        if bc is not None and Path(bc).is_file() and not bc_copy.exists():
            shutil.copyfile(bc, bc_copy)
            print(f"{name}: BC anchor copied to {bc_copy}", flush=True)
        if not args.force and any(e["name"] == name and e["source"] == str(source["zip"]) for e in summary):
            continue  # published from this source already (a new defaults' setting has another source)
        if not Path(source["zip"]).exists():
            print(f"{name}: no {source['zip']} yet (run the anchor script named in this file's docstring)")
            continue
        entry = publish(name, source, args.episodes)
        summary = sorted(
            [e for e in summary if e["name"] != name] + [entry], key=lambda e: list(SOURCES).index(e["name"])
        )
        store.write_text(json.dumps(summary, indent=1))
        print(f"{name}: published, {entry['eval_seconds']} s of evaluation", flush=True)
    (OUT / "results.md").write_text(page(summary, args.episodes))
    print((OUT / "results.md").read_text())


if __name__ == "__main__":
    main()
