"""MT10 (or MT50) joint SFT against its per-task anchors, on the same demos and evaluation episodes.

For each task of ``--benchmark`` (MT10 by default, or MT50): ``--demos`` scripted-expert demos (``collect_demos``
on ``sb3_dvla/MetaWorld-<benchmark>-v3`` pinned to the task, reset seeds 0..demos-1, training pool, kept on
success; observations carry the one-hot task id). Models, for each ``--settings`` entry (``SETTINGS`` of
``benchmarks/sft_sweep.py``, ``SFTConfig`` overrides):

- **joint**: one ``train_sft`` run on all the tasks' datasets;
- **single-task** anchor: one ``train_sft`` run per task on its own dataset;

and once per task the **continuous BC anchor** (``sb3_dvla.bc`` defaults; ``--skip-bc``: none). Chunk 8, masks for K in
{1, 2, 4}, seed 0 everywhere. Evaluation: the shared harness on the evaluation pool, ``--episodes`` per task, 10 envs,
seed 0 (every model sees the same variations), K = 2 greedy (and sampled for DVLA); the anchor is greedy.
Cells already in ``cells.json`` are skipped, so the script resumes; a model zip already on disk without its cell (a
run cut during its evaluation) is evaluated, not trained again (its cell says ``reused_model``).

    python benchmarks/mt10_sft.py [--demos 50] [--settings default,...] [--episodes 50] [--seeds 0,1,2]
    python benchmarks/mt10_sft.py --benchmark MT50 --skip-single --skip-bc   # the MT50 joint model only

``--seeds``: SFT seeds of the joint models (seed ``s > 0``: cell ``<setting>@s<s>``); the anchors stay at seed 0.
A setting run at several seeds gets a section of its own: the joint model's average per seed, their mean and
std, and the paired difference against the defaults' joint model of the same seed on the same 500 episodes.

Writes ``benchmarks/results/<benchmark>_sft/<demos>demos/{cells.json,results.md}`` (``mt10_sft``, ``mt50_sft``):
per task and average, the joint model next to the better of its two anchors, and whether it is within 5 points
(or inside the anchor's 95 % Wilson interval); tasks are columns for MT10 and rows for MT50.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from common import machine  # benchmarks/common.py
from sft_sweep import (  # benchmarks/sft_sweep.py
    ANCHOR,
    DEFAULT_SETTING,
    SETTINGS,
    check_defaults,
    dart_tag,
    demos_kind,
    label,
    outcome_row,
    seeded,
    sft_config,
    split_seed,
)

ROOT = Path(__file__).resolve().parents[1]


def env_id(benchmark: str) -> str:
    """``sb3_dvla/MetaWorld-<benchmark>-v3``, the suite id of ``"MT10"`` or ``"MT50"``."""
    return f"sb3_dvla/MetaWorld-{benchmark}-v3"


def task_names(benchmark: str) -> list[str]:
    """The benchmark's task names without ``-v3``, in task-index order."""
    from sb3_dvla.envs.metaworld_tasks import BENCHMARKS

    return [name.removesuffix("-v3") for name in BENCHMARKS[benchmark]]


def datasets(root: Path, demos: int, action_noise: float = 0.0, benchmark: str = "MT10") -> list[str]:
    """The pinned-task datasets, one per task, collected once (DART demos, ``...-dart<100σ>-...``, with
    ``action_noise``)."""
    from sb3_dvla.data import collect_demos
    from sb3_dvla.data.collect import require_dataset

    ids = []
    dart = f"{dart_tag(action_noise)}-" if action_noise else ""
    for task in range(len(task_names(benchmark))):
        dataset_id = f"sb3_dvla/metaworld-{benchmark.lower()}-v3/task{task}-{demos}-{dart}expert-v0"
        try:
            require_dataset(root, dataset_id)
        except FileNotFoundError:
            result = collect_demos(env_id(benchmark), demos, seeds=range(demos), root=root, dataset_id=dataset_id,
                                   env_kwargs=dict(fixed_task=task), progress_bar=False,
                                   action_noise=action_noise)  # fmt: skip
            print(f"{benchmark} task {task}: kept {result.kept}/{result.attempted} expert demos", flush=True)
        ids.append(dataset_id)
    return ids


def evaluate(model: Any, tasks: list[int], episodes: int, dvla: bool, benchmark: str) -> dict[int, dict[str, Any]]:
    """Greedy (and, for DVLA, sampled) success per task at K = 2 on the evaluation pool."""
    from sb3_dvla.evaluation import TaskUnit, evaluate_model, evaluate_units

    units = [TaskUnit(env_id(benchmark), t) for t in tasks]
    kwargs: dict[str, Any] = dict(n_envs=10, seed=0)
    if dvla:
        rows = evaluate_model(model, units, [2], episodes, **kwargs)
    else:
        rows = evaluate_units(lambda _k: model, units, [0], episodes, modes=["deterministic"], chunk_size=8, **kwargs)
    out: dict[int, dict[str, Any]] = {t: {} for t in tasks}
    for row in rows:
        assert row.fixed_task is not None
        key = "greedy" if row.mode == "deterministic" else "sampled"
        out[row.fixed_task][key] = row.success_rate
        if key == "greedy":
            out[row.fixed_task] |= dict(ci_low=row.ci_low, ci_high=row.ci_high, outcomes=row.outcomes)
    return out


def sft(ids: list[str], setting: str, path: Path, root: Path) -> dict[str, Any]:
    from sb3_dvla.sft import train_sft

    result = train_sft(ids, path, root=root, config=sft_config(setting))
    kept = result.kept
    return dict(train_loss=round(kept["train_loss"], 4), val_loss=round(kept.get("val_loss", float("nan")), 4),
                best_epoch=result.best_epoch, epochs_run=len(result.history))  # fmt: skip


def run_cell(
    kind: str, setting: str, task: int | None, ids: list[str], root: Path, out: Path, episodes: int, benchmark: str
) -> list:
    """One trained model and its evaluation rows (one per task it is evaluated on)."""
    from stable_baselines3 import PPO

    from sb3_dvla.bc import train_bc

    start = time.perf_counter()
    tasks = list(range(len(ids))) if task is None else [task]
    name = ("bc" if kind == "bc" else f"{kind}-{setting}") + ("" if task is None else f"-task{task}")
    if kind == "bc":
        model: Any = train_bc([ids[tasks[0]]], out / "models" / f"{name}.pt", root=root)
        info: dict[str, Any] = {}
    else:
        path = out / "models" / f"{name}.zip"
        if path.exists():  # train_sft writes the zip last, atomically: a run cut during its evaluation
            model = PPO.load(path, device="cpu")
            kept = model.sft_info  # type: ignore[attr-defined]
            info = dict(best_epoch=kept["best_epoch"], epochs_run=kept["epochs_run"], reused_model=True)
            print(f"{name}: evaluating the finished model on disk ({path})", flush=True)
        else:
            info = sft(ids if task is None else [ids[task]], setting, path, root)
            model = PPO.load(path, device="cpu")
    scores = evaluate(model, tasks, episodes, kind != "bc", benchmark)
    seconds = round(time.perf_counter() - start, 1)
    stamp = machine()
    return [
        dict(kind=kind, setting=setting, task=t, **scores[t], **info, seconds=seconds, machine=stamp) for t in tasks
    ]


def table(cells: list[dict[str, Any]], settings: list[str], benchmark: str = "MT10") -> str:
    """Greedy success per model (BC anchor, and per setting its single-task anchors and joint model) and task, with
    the joint model's verdict against the better anchor; models are rows and tasks columns for MT10, transposed
    for MT50 (50 columns would not read)."""
    names = task_names(benchmark)
    n = len(names)
    entries: list[tuple[str, list[str], str]] = []  # (label, one text per task, the average's text)
    full: dict[str, list[float]] = {}  # label -> greedy per task, for the models run on every task

    def row(label: str, kind: str, setting: str) -> list[float | None]:
        values = []
        for t in range(n):
            found = [c for c in cells if c["kind"] == kind and c["setting"] == setting and c["task"] == t]
            values.append(found[0]["greedy"] if found else None)
        done = [v for v in values if v is not None]
        if len(done) == n:
            full[label] = done
        texts = ["-" if v is None else f"{v:.2f}" for v in values]
        entries.append((label, texts, f"**{np.mean(done):.2f}**" if len(done) == n else "-"))
        return values

    bc = row(ANCHOR, "bc", ANCHOR)
    for setting in settings:
        single = row(f"single-task SFT, {label(setting)}", "single", setting)
        joint = row(f"**joint SFT, {label(setting)}**", "joint", setting)
        marks = []
        for t in range(n):
            anchors = [v for v in (bc[t], single[t]) if v is not None]
            ours = joint[t]
            if ours is None or not anchors:
                marks.append("-")
                continue
            best = max(anchors)
            kind, key = ("bc", ANCHOR) if bc[t] == best else ("single", setting)
            low = next(c["ci_low"] for c in cells if c["kind"] == kind and c["setting"] == key and c["task"] == t)
            marks.append("ok" if ours >= best - 0.05 or ours >= low else f"{ours - best:+.2f}")
        entries.append((f"joint vs better anchor ({setting})", marks, ""))

    if n <= 10:
        lines = ["| model | " + " | ".join(names) + " | **avg** |", "|---" * (n + 2) + "|"]
        body = [f"| {lab} | " + " | ".join(texts) + (f" | {avg} |" if avg else " | |") for lab, texts, avg in entries]
        return "\n".join(lines + body)
    shown = [e for e in entries if any(x != "-" for x in e[1])]  # MT50: no empty columns
    lines = ["| task | " + " | ".join(e[0] for e in shown) + " |", "|---" * (len(shown) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(e[1][t] for e in shown) + " |" for t, name in enumerate(names)]
    lines.append("| **avg** | " + " | ".join(e[2] for e in shown) + " |")
    lowest = [f"{names[int(np.argmin(full[e[0]]))]} {min(full[e[0]]):.2f}" if e[0] in full else "" for e in shown]
    return "\n".join([*lines, "| lowest | " + " | ".join(lowest) + " |"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--benchmark", default="MT10", choices=("MT10", "MT50"))
    parser.add_argument("--demos", type=int, default=50)
    parser.add_argument("--settings", default=DEFAULT_SETTING)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--skip-single", action="store_true", help="no single-task DVLA anchors")
    parser.add_argument("--skip-bc", action="store_true", help="no continuous BC anchors")
    parser.add_argument("--seeds", default="0", help="SFT seeds of the joint models, comma separated")
    parser.add_argument("--action-noise", type=float, default=0.0, help="DART demos (collect_demos(action_noise=)), "
                        "stored under <demos>demos-dart<100 x noise>/")  # fmt: skip
    args = parser.parse_args()
    th.set_num_threads(1)
    check_defaults()
    bench = args.benchmark
    dart = f"-{dart_tag(args.action_noise)}" if args.action_noise else ""
    folder = ROOT / "benchmarks" / "results" / f"{bench.lower()}_sft"
    out = folder / f"{args.demos}demos{dart}"
    (out / "models").mkdir(parents=True, exist_ok=True)
    store = out / "cells.json"
    cells: list[dict[str, Any]] = json.loads(store.read_text()) if store.exists() else []
    ids = datasets(folder / "datasets", args.demos, args.action_noise, bench)
    tasks = range(len(ids))
    settings = args.settings.split(",")
    todo: list[tuple[str, str, int | None]] = [] if args.skip_bc else [("bc", ANCHOR, t) for t in tasks]
    for setting in settings:
        todo += [("joint", seeded(setting, int(seed)), None) for seed in args.seeds.split(",")]
        todo += [] if args.skip_single else [("single", setting, t) for t in tasks]
    for kind, setting, task in todo:
        want = tasks if task is None else [task]
        if all(any(c["kind"] == kind and c["setting"] == setting and c["task"] == t for c in cells) for t in want):
            continue
        new = run_cell(kind, setting, task, ids, folder / "datasets", out, args.episodes, bench)
        for c in new if args.action_noise else []:
            c["action_noise"] = args.action_noise
        cells += new
        print([{k: v for k, v in c.items() if k != "outcomes"} for c in new], flush=True)
        store.write_text(json.dumps(cells, indent=1))
    (out / "results.md").write_text(page(cells, args.demos, args.episodes, bench))
    print((out / "results.md").read_text())


def page(cells: list[dict[str, Any]], demos: int, episodes: int, benchmark: str = "MT10") -> str:
    """``results.md`` from every cell of the store: the anchors and each setting run, in ``SETTINGS`` order."""
    done = [s for s in SETTINGS if any(c["setting"] == s for c in cells)]
    header = (
        f"# {benchmark} joint SFT vs per-task anchors ({demos_kind(cells)}{demos} demos per task, {episodes} "
        "evaluation episodes per task, K = 2 greedy, seed 0; benchmarks/mt10_sft.py)\n\n"
        '"ok": the joint model is within 5 points of the better anchor, or inside its 95 % Wilson interval.\n\n'
    )
    return (
        header
        + table(cells, done, benchmark)
        + "\n"
        + seeds_section(cells, benchmark)
        + pairs_section(cells, benchmark)
    )


#: (setting, against) pairs of joint models compared on the same episodes: the pixel models against each other and
#: against the state model of the same demos (issue 45's "within 0.10")
TABLE = "pixels-instr-table"
COMPARED = ((TABLE, "pixels-instr"), ("pixels-instr", DEFAULT_SETTING), (TABLE, DEFAULT_SETTING),
            *((f"{TABLE}-{v}", TABLE) for v in ("noshift", "wordllama")),
            *((f"{TABLE}-{v}", f"{TABLE}-noshift") for v in ("kp", "effnet", "effnet-ft")))  # fmt: skip


def pairs_section(cells: list[dict[str, Any]], benchmark: str = "MT10") -> str:
    """The :data:`COMPARED` pairs whose joint models both ran: ``setting - against`` on the same greedy episodes of
    all tasks (:func:`sb3_dvla.evaluation.paired_difference`)."""
    from sb3_dvla.evaluation import paired_difference

    n_tasks = len(task_names(benchmark))
    lines = []
    for setting, against in COMPARED:
        a, b = joint_outcomes(cells, setting, n_tasks), joint_outcomes(cells, against, n_tasks)
        if a is not None and b is not None:
            d, se = paired_difference(outcome_row(benchmark, env_id(benchmark), b),
                                      outcome_row(benchmark, env_id(benchmark), a))  # fmt: skip
            lines.append(f"| {label(setting)} | {label(against)} | {a.count('1') / len(a):.3f} | "
                         f"{b.count('1') / len(b):.3f} | {d:+.3f} ± {se:.3f} |")  # fmt: skip
    if not lines:
        return ""
    head = ["", "## Settings compared on the same episodes", "",
            f"Joint models, greedy, every task's episodes ({n_tasks} tasks); Δ = setting - against, paired.", "",
            "| setting | against | setting avg | against avg | Δ (± s.e.) |", "|---|---|---|---|---|"]  # fmt: skip
    return "\n".join(head + lines) + "\n"


def joint_outcomes(cells: list[dict[str, Any]], setting: str, n_tasks: int) -> str | None:
    """The joint model's greedy outcomes on all tasks' episodes, task by task (None: not all run)."""
    joint = [c for c in cells if c["kind"] == "joint" and c["setting"] == setting]
    found = [[c for c in joint if c["task"] == t] for t in range(n_tasks)]
    return "".join(f[0]["outcomes"] for f in found) if all(found) else None


def seeds_section(cells: list[dict[str, Any]], benchmark: str = "MT10") -> str:
    """The settings whose joint model ran at several SFT seeds: average greedy success per seed, mean ± std over
    seeds, and the paired difference (:func:`sb3_dvla.evaluation.paired_difference`) against the defaults' joint
    model at the same seed, on the same tasks' episodes."""
    from sb3_dvla.evaluation import paired_difference

    n_tasks = len(task_names(benchmark))

    def as_row(outcomes: str) -> Any:  # every task's greedy episodes as one row
        return outcome_row(benchmark, env_id(benchmark), outcomes)

    runs: dict[str, dict[int, str]] = {}
    for name in {c["setting"] for c in cells if c["kind"] == "joint"}:
        if (outcomes := joint_outcomes(cells, name, n_tasks)) is not None:
            base, seed = split_seed(name)
            runs.setdefault(base, {})[seed] = outcomes
    several = [s for s in SETTINGS if len(runs.get(s, {})) > 1]
    if not several:
        return ""
    lines = ["", "## Joint model over SFT seeds (anchors at seed 0)", "",
             f"Paired: against the joint `{DEFAULT_SETTING}` model of the same seed, on the same evaluation episodes "
             f"of all {n_tasks} tasks.", "",
             "| setting | seeds | avg per seed | mean ± std | paired Δ vs defaults per seed (± s.e.) |",
             "|---|---|---|---|---|"]  # fmt: skip
    for setting in several:
        seeds = sorted(runs[setting])
        avgs = [runs[setting][s].count("1") / len(runs[setting][s]) for s in seeds]
        deltas = []
        for s in seeds:
            default = runs.get(DEFAULT_SETTING, {}).get(s)
            if setting == DEFAULT_SETTING or default is None:
                deltas.append("-")
                continue
            d, se = paired_difference(as_row(default), as_row(runs[setting][s]))
            deltas.append(f"s{s} {d:+.3f} ± {se:.3f}")
        lines.append(f"| {label(setting)} | {', '.join(map(str, seeds))} | {' / '.join(f'{a:.3f}' for a in avgs)} | "
                     f"{np.mean(avgs):.3f} ± {np.std(avgs):.3f} | {', '.join(deltas)} |")  # fmt: skip
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
