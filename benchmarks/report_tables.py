"""The tables shared by the RL report pages (``report_rl.py``: results.md; ``report_scale.py``: scale.md).

A group's cell is the mean ± std over its seeds of the greedy success on the evaluation seed pool. SFT rows come
from benchmarks/results/sft/<model>/eval.json (the same harness and protocol), at the K the RL run decodes with.
"""

from __future__ import annotations

import glob
import json
from collections import defaultdict
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from common import ROOT, SFT_RESULTS  # benchmarks/common.py
from experiments import (  # benchmarks/experiments.py
    algorithm_folder_starts,
    continuation_groups,
    resumed_episodes,
    run_folders,
)

from sb3_dvla.evaluation import MODES, EvalRow, paired_difference
from sb3_dvla.zoo import zoo_entry

if TYPE_CHECKING:
    import pandas as pd

SFT = SFT_RESULTS
#: the banner of a page whose figures are all on the validation pool (issue 49): history, not a result
VALIDATION_NOTE = (
    "**Validation pool (history).** Every figure on this page was measured on the pool then called `eval`, where "
    "settings were chosen. The reported figures are on the test "
    "pool: [headline.md](headline.md) and [test_pool/results.md](../test_pool/results.md)."
)
Row = tuple[str, str, str | None, str, int]  # label, group ('' for an SFT row), SFT model or None, task, K
REACH_SWEEP = ("big", "big-detach", "huge-lr1e-4", "detach")  # rl_results.MT1_SWEEP labels
CURVES = {  # figure -> its groups (label = group)
    "mt10": (
        "mt10-hybrid",
        "mt10-k1",
        "mt10-k2",
        "mt10-hybrid-b2048",
        "mt10-hybrid-detach",
        "mt10-hybrid-lr1e-5",
        "mt10-hybrid-warmup20",
        "mt10-hybrid-critic",
        "gauss-mt10-dense",
        "gauss-mt10-sparse",
    ),
    "mt1-push": tuple(f"mt1-push-sft10-k2{v}" for v in ("", "-big", "-critic", "-dense")),
    "mt1-push-pinned": ("mt1-push-k2", "mt1-push-k2-big"),
    "mt1-reach-scale": tuple(
        f"mt1-reach-sft50-k2{v}" for v in ("-paper", "-paper-group", "-paper-group-mean", "-yaml")
    ),
    "mt1-reach-continue": continuation_groups("mt1-reach"),
    "mt1-push-continue": continuation_groups("mt1-push"),
    "mt1-push-scale": tuple(
        f"mt1-push-sft10-k2{v}"
        for v in ("-paper", "-paper-group", "-paper-group-mean", "-yaml", "-paper-group-T1.6", "-gaussrecipe")
    ),
    "mt1-reach": ("mt1-reach-k1", *(f"mt1-reach-k1-{label}" for label in REACH_SWEEP)),
    "fetchpush": ("fetchpush-k2", "gauss-fetchpush-dense", "gauss-fetchpush-sparse"),
    "fetchpickandplace": ("fetchpickandplace-k2", "gauss-fetchpickandplace-dense", "gauss-fetchpickandplace-sparse"),
    "ablation-push": (
        *(f"abl-push-k{k}-{m}" for k in (2, 4) for m in ("trajectory", "final_step")),
        "abl-push-k4-trajectory-lr1e-5",
    ),
    "ablation-pick-place": tuple(f"abl-pick-place-k{k}-{m}" for k in (2, 4) for m in ("trajectory", "final_step")),
}
RESUMABLE_FIGURES = ("mt1-reach-scale", "mt1-push-scale", "mt1-reach-continue", "mt1-push-continue")
UPDATE_KEYS = ("approx_kl_after_update", "ratio_clip_fraction", "ratio_std")  # DVLAMetrics' post-update statistics


@lru_cache
def sft_rows(model: str) -> tuple[dict, ...]:
    """The rows of an SFT model's eval.json (read once), or none if it was not evaluated."""
    path = SFT / model / "eval.json"
    return tuple(json.loads(path.read_text())["rows"]) if path.exists() else ()


def sft_success(model: str, task: str, k: int, mode: str = "deterministic") -> float | None:
    """Success of an SFT model's eval.json row for ``task`` at ``K = k`` in decoding ``mode``."""
    for row in sft_rows(model):
        if row["task"] == task and row["denoising_steps"] == k and row["mode"] == mode:
            return float(row["success_rate"])
    return None


def load_groups(out: Path) -> dict[str, list[dict]]:
    groups: dict[str, list[dict]] = defaultdict(list)
    for path in sorted((out / "runs").glob("*.json")):
        record = json.loads(path.read_text())
        groups[record["run"]["group"]].append(record)
    return groups


def per_task(records: list[dict], mode: str = "deterministic") -> dict[str, tuple[float, float, int]]:
    """task -> (mean, std, seeds) of the success in decoding ``mode``."""
    by_task: dict[str, list[float]] = defaultdict(list)
    for record in records:
        for row in record["rows"]:
            if row["mode"] == mode:
                by_task[row["task"]].append(row["success_rate"])
    return {t: (float(np.mean(v)), float(np.std(v)), len(v)) for t, v in by_task.items()}


def _cell(mean: float, std: float, n: int) -> str:
    return f"{mean:.2f} ± {std:.2f}" if n > 1 else f"{mean:.2f}"


def _budget(records: list[dict]) -> str:
    steps = np.mean([r["sim_steps"] for r in records])
    return f"{steps / 1e3:.0f}k"


def single_table(
    groups: dict[str, list[dict]], rows: list[tuple[str, str, str | None, str, int]]
) -> tuple[list[str], dict]:
    """rows: (label, group or '', sft model or None, task name, K) -> a task-per-row table, greedy and sampled."""
    lines = ["| task | method | seeds | sim steps | greedy | sampled |", "|---|---|---|---|---|---|"]
    summary: dict = {}
    for label, group, sft_model, task, k in rows:
        if sft_model is not None:
            values = [sft_success(sft_model, task, k, mode) for mode in ("deterministic", "stochastic")]
            if values[0] is not None:
                shown = " | ".join("-" if v is None else f"{v:.2f}" for v in values)
                lines.append(f"| {task} | {label} | - | 0 | {shown} |")
                summary[f"{task} | {label}"] = dict(greedy=values[0], sampled=values[1])
            continue
        records = groups.get(group)
        if not records:
            continue
        cells = [per_task(records, mode).get(task) for mode in ("deterministic", "stochastic")]
        shown = " | ".join("-" if c is None else _cell(*c) for c in cells)
        lines.append(f"| {task} | {label} | {len(records)} | {_budget(records)} | {shown} |")
        summary[f"{task} | {label}"] = dict(
            greedy=cells[0] and cells[0][:2], sampled=cells[1] and cells[1][:2], seeds=len(records)
        )
    return lines, summary


def paired_table(
    groups: dict[str, list[dict]], sft_model: str, task: str, k: int, rows: list[tuple[str, str]]
) -> tuple[list[str], dict]:
    """RL − SFT on the *same* evaluation episodes (``EvalRow.outcomes``; :func:`sb3_dvla.evaluation.paired_difference`)
    per seed, for the groups in ``rows`` (label, group) whose runs stored per-episode outcomes."""
    sft = {
        r["mode"]: EvalRow(**r)
        for r in sft_rows(sft_model)
        if r["task"] == task and r["denoising_steps"] == k and r.get("outcomes")
    }
    lines = [
        "| method | seeds | greedy Δ per seed (± paired s.e.) | greedy mean Δ | sampled Δ per seed | sampled mean Δ |",
        "|---|---|---|---|---|---|",
    ]
    summary: dict = {}
    for label, group in rows:
        cells, entry = [], {}
        records = sorted(groups.get(group, []), key=lambda r: r["run"]["seed"])
        for mode in MODES:
            if mode not in sft:
                break
            diffs = [
                (record["run"]["seed"], *paired_difference(sft[mode], EvalRow(**row)))
                for record in records
                for row in record["rows"]
                if row["mode"] == mode and row.get("outcomes")
            ]
            if not diffs:
                break
            per_seed = ", ".join(f"s{seed} {d:+.3f} ± {se:.3f}" for seed, d, se in diffs)
            deltas = [d for _, d, _ in diffs]
            spread = f" ± {np.std(deltas):.3f}" if len(deltas) > 1 else ""
            cells += [per_seed, f"{np.mean(deltas):+.3f}{spread}"]
            entry[mode] = dict(per_seed={f"s{s}": [d, se] for s, d, se in diffs}, mean=float(np.mean(deltas)))
        if len(cells) == 2 * len(MODES):
            lines.append(f"| {label} | {len(diffs)} | " + " | ".join(cells) + " |")
            summary[group] = entry
    return lines, summary


def update_stats(out: Path, records: list[dict]) -> dict[str, float]:
    """Mean of the post-update statistics DVLAMetrics printed in the runs' logs (empty for Gaussian runs)."""
    values: dict[str, list[float]] = defaultdict(list)
    for record in records:
        for key, logged in logged_values(job_log_lines(out, record), UPDATE_KEYS).items():
            values[key] += logged
    return {k: round(float(np.mean(v)), 4) for k, v in values.items()}


def job_log_lines(out: Path, record: dict) -> list[str]:
    """The lines of a run's ``logs/<run>/job.log`` (its stdout); empty when the log is not on disk."""
    log = out / "logs" / record["run"]["name"] / "job.log"
    return log.read_text().splitlines() if log.exists() else []


def logged_values(lines: list[str], keys: tuple[str, ...]) -> dict[str, list[float]]:
    """The values of ``keys`` in the SB3 stdout tables (``| key | value |``) of a job log's lines, in order."""
    values: dict[str, list[float]] = defaultdict(list)
    for line in lines:
        parts = [p.strip() for p in line.strip().strip("|").split("|")]
        if len(parts) == 2 and parts[0] in keys:
            values[parts[0]].append(float(parts[1]))
    return dict(values)


def run_episodes(out: Path, record: dict) -> pd.DataFrame | None:
    """A run's finished episodes from its monitor files, the folders of a resumed run joined (the gaps between
    processes and the redone part of an interrupted one excluded: ``resumed_episodes``); None when its logs are
    not on disk."""
    name = record["run"]["name"]
    folders = [f for f in run_folders(name, out) if any(f.glob("*.monitor.csv"))]
    return resumed_episodes(name, folders, out) if folders else None


def train_wall_seconds(episodes: pd.DataFrame) -> float:
    """Training wall time of a run: the monitors' time of its last finished episode (:func:`run_episodes`)."""
    return round(float(episodes["t"].iloc[-1]), 1)


def step_span(steps: np.ndarray, parts: int) -> np.ndarray:
    """For cumulative simulator steps ``steps`` (episodes,) ending at ``S``: the 0-based span ``j`` of ``parts``
    equal spans that each episode finished in, ``j S / parts < steps ≤ (j + 1) S / parts``."""
    return np.clip(np.ceil(steps * parts / steps[-1]).astype(int) - 1, 0, parts - 1)


def train_success_by_span(episodes: pd.DataFrame, parts: int = 4) -> list[float | None]:
    """A run's training success in ``parts`` equal spans of its simulator steps (:func:`step_span`): the mean
    ``is_success`` of the episodes that finished in each (None where none did)."""
    span = step_span(episodes["env_steps"].to_numpy(), parts)
    success = episodes["is_success"].to_numpy()
    return [round(float(success[span == j].mean()), 4) if (span == j).any() else None for j in range(parts)]


def train_success_by_task(episodes: pd.DataFrame | None, parts: int = 4) -> dict | None:
    """Each task's training success over ``parts`` equal spans of a multi-task run's simulator steps.

    With ``S`` the steps of the run's finished episodes (:func:`run_episodes`), span ``j`` (0-based) holds the
    episodes that finished after ``j S / parts`` and up to ``(j + 1) S / parts`` steps; a task's entry is the mean
    ``is_success`` of its episodes there (None where it finished none). Returns ``{"parts", "sim_steps": S,
    "by_task": {task_id: [rate per span]}, "sim_steps_by_task": {task_id: the simulator steps of its episodes}}``,
    or None when there are no logs or their monitors record fewer than two tasks.
    """
    if episodes is None or "task_id" not in episodes or episodes["task_id"].nunique() < 2:
        return None
    steps = episodes["env_steps"].to_numpy()  # (episodes,) cumulative, increasing
    span = step_span(steps, parts)  # (episodes,)
    success, task = episodes["is_success"].to_numpy(), episodes["task_id"].to_numpy()
    own = np.diff(steps, prepend=0.0)  # (episodes,) each episode's simulator steps
    tasks = sorted(set(task.tolist()))
    by_task = {
        str(t): [round(float(success[m].mean()), 4) if (m := (task == t) & (span == j)).any() else None
                 for j in range(parts)]
        for t in tasks
    }  # fmt: skip
    steps_by_task = {str(t): float(own[task == t].sum()) for t in tasks}
    return {"parts": parts, "sim_steps": float(steps[-1]), "by_task": by_task, "sim_steps_by_task": steps_by_task}


def store_log_facts(out: Path, records: list[dict]) -> None:
    """Keep in each run record, and its file, what only its git-ignored logs hold (the post-update statistics,
    the training wall time, a multi-task run's training success by task: None for a one-task run), so that a
    page rebuilds from the committed records alone; a run's monitor files are read once."""
    for record in records:
        facts: dict[str, object] = {}
        if "update_stats" not in record and (stats := update_stats(out, [record])):
            facts["update_stats"] = stats
        missing = {"train_wall_seconds", "train_success_by_task"} - set(record)
        if missing and (episodes := run_episodes(out, record)) is not None:
            if "train_wall_seconds" in missing:
                facts["train_wall_seconds"] = train_wall_seconds(episodes)
            if "train_success_by_task" in missing:
                facts["train_success_by_task"] = train_success_by_task(episodes)
        if facts:
            record.update(facts)
            (out / "runs" / f"{record['run']['name']}.json").write_text(json.dumps(record, indent=1))


def update_stats_rows(groups: dict[str, list[dict]], names: list[str]) -> tuple[list[str], dict[str, dict]]:
    """One table row per group of ``names`` whose records hold post-update statistics: the mean over its runs."""
    lines, summary = [], {}
    for group in names:
        per_run = [r["update_stats"] for r in groups.get(group, []) if r.get("update_stats")]
        keys = sorted({k for run in per_run for k in run})
        stats = {k: round(float(np.mean([run[k] for run in per_run if k in run])), 4) for k in keys}
        if stats:
            summary[group] = stats
            cells = [f"{stats.get(k, float('nan')):.4f}" for k in UPDATE_KEYS]
            lines.append(f"| {group} | {len(groups[group])} | " + " | ".join(cells) + " |")
    return lines, summary


UPDATE_HEADER = [
    "| group | seeds | " + " | ".join(f"mean {k}" for k in UPDATE_KEYS) + " |",
    "|---|---|---|---|---|",
]


CURVE_WINDOW = 500  #: the headline and scale figures' rolling window: thousands of episodes per run (≈ one update)


def figure_runs(groups: dict[str, list[dict]], names: tuple[str, ...]) -> dict[str, list[str]]:
    """The recorded groups among ``names`` and their runs' names (the finished runs only: a run in progress has logs
    but no record), as :func:`draw_figure` takes them."""
    return {g: [r["run"]["name"] for r in groups[g]] for g in names if g in groups}


def run_curve_file(out: Path, run: str) -> Path:
    """Where a run's compact curves are committed (``logs/`` is not): ``curves/by_run/<run>.json``, ``{window:
    {x: {x: grid, "success": values}}}`` for ``x`` in ``env_steps`` and ``t`` (:func:`sb3_dvla.curves.run_curve`),
    a window's entry with a ``"source"`` where it was not computed from the run's monitor files."""
    return out / "curves" / "by_run" / f"{run}.json"


def save_run_curves(out: Path, run: str, window: int, folder: str = "ppo") -> dict | None:
    """Compute a run's curves at ``window`` on both axes from its monitor files (``logs/<run>/<folder>``, a glob;
    resumed folders joined, redone work dropped) and store them in :func:`run_curve_file`; None (nothing written)
    when its logs are not on disk or hold fewer than ``window`` episodes (a smoke-scale run)."""
    from sb3_dvla.curves import load_run, run_curve

    matches = sorted(glob.glob(str(out / "logs" / run / folder)))
    try:
        if len(matches) != 1:
            raise FileNotFoundError(f"{len(matches)} folders match logs/{run}/{folder}")
        episodes = load_run(matches[0], algorithm_folder_starts(Path(matches[0])))
        curves = {x: run_curve(episodes, window, x) for x in ("env_steps", "t")}
    except (FileNotFoundError, ValueError):
        return None
    path = run_curve_file(out, run)
    stored = json.loads(path.read_text()) if path.exists() else {}
    stored[str(window)] = curves
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(stored, separators=(",", ":")))
    return stored[str(window)]


def committed_points(out: Path, name: str, window: int, x: str) -> dict[str, dict]:
    """The group points committed in ``curves/*.json`` at ``window`` on axis ``x``, by group: figure ``name``'s
    own, and for a group it lacks, another figure's (the one drawn from the most runs; ties: the first by file
    name), so a figure can show a group first drawn on another page."""

    def groups_of(path: Path) -> dict[str, dict]:
        figure = json.loads(path.read_text())
        return {g: p for g, p in figure["groups"].items() if x in p} if figure.get("window") == window else {}

    own = out / "curves" / f"{name}.json"
    others: dict[str, dict] = {}
    for path in sorted((out / "curves").glob("*.json")):
        for group, p in groups_of(path).items() if path != own else ():
            if group not in others or p["n_runs"] > others[group]["n_runs"]:
                others[group] = p
    return {**others, **(groups_of(own) if own.exists() else {})}


def draw_figure(
    out: Path, name: str, runs: dict[str, list[str]], *, window: int = 50, title: str,
    axes: tuple[str, ...] = ("env_steps",), folder: str = "ppo",
) -> None:  # fmt: skip
    """Draw ``curves/<name>.png`` (``axes`` with ``"env_steps"``) and ``curves/<name>-wall.png`` (with ``"t"``) of
    the groups ``runs`` (label -> run names; :func:`figure_runs`): the mean ± std over a group's runs
    (:func:`sb3_dvla.curves.mean_curve`) of each run's compact curve, recomputed from its monitor files where they
    are on disk (:func:`save_run_curves`, once for all axes), else read from its committed :func:`run_curve_file`.
    A group with a run that has neither keeps its committed points (:func:`committed_points`: its runs' logs were
    lost before runs kept their own curves; a warning names it), or is left out. Nothing is written for an axis on
    which no group has a curve."""
    import sys

    from sb3_dvla.curves import draw_curves, mean_curve

    curves: dict[str, dict] = {}  # run -> its curves at `window` on both axes (none: neither logs nor file)
    for run in {r for names in runs.values() for r in names}:
        curve = save_run_curves(out, run, window, folder)
        if curve is None and run_curve_file(out, run).exists():
            curve = json.loads(run_curve_file(out, run).read_text()).get(str(window))
        if curve is not None:
            curves[run] = curve
    for x in axes:
        figure, label_title = (name, title) if x == "env_steps" else (f"{name}-wall", f"{title} (wall time)")
        saved: dict[str, dict] | None = None  # read only for a group that needs it
        points = {}
        for label, names in runs.items():
            lost = [r for r in names if r not in curves]
            if not lost:
                points[label] = mean_curve([curves[r][x] for r in names], x)
                continue
            saved = committed_points(out, figure, window, x) if saved is None else saved
            if label in saved:
                points[label] = saved[label]
                print(f"{figure}: {label} keeps its committed points (no curve at window {window}, from logs or a "
                      f"curve file: {lost})", file=sys.stderr)  # fmt: skip
        if points:
            draw_curves(points, out / "curves" / f"{figure}.png", window=window, title=label_title)


def updates(record: dict) -> float:
    """PPO updates of a run: its decisions / (n_envs × n_steps) of its YAML entry and overrides."""
    run = record["run"]
    entry = {**zoo_entry(ROOT / run["config"], run["env_id"]), **run["hyperparams"]}
    return run["timesteps"] / (int(entry["n_envs"]) * int(entry["n_steps"]))


def write_page(page: Path, text: str, summary: dict, summary_path: Path) -> None:
    """Write a results page and its JSON summary (what the page-rebuild tests compare), and print the page."""
    page.write_text(text)
    summary_path.write_text(json.dumps(summary, indent=1))
    print(text)
