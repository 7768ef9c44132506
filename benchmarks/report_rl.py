"""Tables (results.md, summary.json) and learning curves (curves/*.png) for benchmarks/rl_results.py.

A group's cell is the mean ± std over its seeds of the greedy success on the evaluation seed pool. SFT rows come
from benchmarks/results/sft/<model>/eval.json (the same harness and protocol), at the K the RL run decodes with.

    python benchmarks/report_rl.py [--out benchmarks/results/rl]
"""

from __future__ import annotations

import argparse
import glob
import json
from collections import defaultdict
from functools import lru_cache
from pathlib import Path

import numpy as np
from common import RL_RESULTS, SFT_RESULTS  # benchmarks/common.py

from sb3_dvla.evaluation import MODES, EvalRow, paired_difference

SFT = SFT_RESULTS
MT10_TASKS = (
    "reach-v3",
    "push-v3",
    "pick-place-v3",
    "door-open-v3",
    "drawer-open-v3",
    "drawer-close-v3",
    "button-press-topdown-v3",
    "peg-insert-side-v3",
    "window-open-v3",
    "window-close-v3",
)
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
    "mt1-push-critic": tuple(
        f"mt1-push-sft10-k2{v}" for v in ("-critic", "-critic-lam1", "-critic-kl", "-critic-kl-replay")
    ),
    "mt1-push-pinned": ("mt1-push-k2", "mt1-push-k2-big"),
    "mt1-reach-scale": tuple(f"mt1-reach-sft50-k2{v}" for v in ("-paper", "-paper-group")),
    "mt1-reach-continue": tuple(f"mt1-reach-sft50-k2-paper-group-then-T{t}" for t in ("1.0", "0.5", "0.5-then-T0.5")),
    "mt1-push-continue": tuple(f"mt1-push-sft10-k2-paper-group-then-T{t}" for t in ("0.5", "0.5-then-T0.5")),
    "mt1-push-scale": tuple(f"mt1-push-sft10-k2{v}" for v in ("-paper", "-paper-group")),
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
CONTINUED = "-then-T"  # a continuation's group: <start group>-then-T<rollout temperature> (rl_results.continuation)
UPDATE_KEYS = ("approx_kl_after_update", "ratio_clip_fraction", "ratio_std")
SAMPLED = "-sampledconf"  # groups run before the position-choice fix (rl_results.with_sampled_confidence)
SAMPLED_LABEL = " [old choice: confidence='sampled']"


def with_sampled_rows(rows: list[tuple[str, str, str | None, str, int]]) -> list[tuple[str, str, str | None, str, int]]:
    """single_table rows, each RL row followed by its ``-sampledconf`` twin (SFT rows are not repeated)."""
    out = []
    for label, group, sft, task, k in rows:
        out.append((label, group, sft, task, k))
        if sft is None:
            out.append((label + SAMPLED_LABEL, group + SAMPLED, None, task, k))
    return out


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


def mt10_table(groups: dict[str, list[dict]], mode: str) -> tuple[list[str], dict]:
    hybrid = json.loads((SFT / "MetaWorld-MT10-v3-50demos" / "hybrid_steps.json").read_text())["by_task"]
    names = [f"MT10/{t}" for t in MT10_TASKS]
    lines = [
        "| method | seeds | sim steps | " + " | ".join(t.removesuffix("-v3") for t in MT10_TASKS) + " | **avg** |",
        "|---" * (len(MT10_TASKS) + 4) + "|",
    ]
    summary: dict = {}
    sft_ks = {"SFT K=1": lambda t: 1, "SFT K=2": lambda t: 2, "SFT hybrid": lambda t: hybrid[t]}
    for label, k_of in sft_ks.items():
        values = [sft_success("MetaWorld-MT10-v3-50demos", t, k_of(t), mode) for t in names]
        if None in values:
            continue
        avg = float(np.mean(values))  # type: ignore[arg-type]
        summary[label] = dict(per_task=dict(zip(names, values, strict=True)), avg=avg)
        lines.append(f"| {label} | - | 0 | " + " | ".join(f"{v:.2f}" for v in values) + f" | **{avg:.2f}** |")  # type: ignore[str-format]
    rl_rows = (
        ("mt10-hybrid", "SFT → RL hybrid"),
        ("mt10-k1", "SFT → RL K=1"),
        ("mt10-k2", "SFT → RL K=2"),
        ("mt10-hybrid-b2048", "SFT → RL hybrid, 2048 decisions x 4 epochs per update"),
        ("mt10-hybrid-detach", "SFT → RL hybrid, value input detached"),
        ("mt10-hybrid-lr1e-5", "SFT → RL hybrid, actor lr 1e-5"),
        ("mt10-hybrid-warmup20", "SFT → RL hybrid, 20 warm-up updates"),
        ("mt10-hybrid-critic", "SFT → RL hybrid, MLP critic, 4 epochs x 4 minibatches, target_kl 0.02, 10 warm-up"),
    )
    for group, label in (
        *rl_rows,
        *((group + SAMPLED, label + SAMPLED_LABEL) for group, label in rl_rows),
        ("gauss-mt10-dense", "Gaussian PPO, dense"),
        ("gauss-mt10-sparse", "Gaussian PPO, sparse"),
    ):
        records = groups.get(group)
        if not records:
            continue
        cells = per_task(records, mode)
        if set(cells) != set(names):
            continue  # not evaluated in this mode
        seed_avgs = [np.mean([r["success_rate"] for r in rec["rows"] if r["mode"] == mode]) for rec in records]
        avg, std = float(np.mean(seed_avgs)), float(np.std(seed_avgs))
        summary[label] = dict(
            per_task={t: cells[t][0] for t in names},
            avg=avg,
            avg_std=std,
            seeds=len(records),
            sim_steps=float(np.mean([r["sim_steps"] for r in records])),
        )
        lines.append(
            f"| {label} | {len(records)} | {_budget(records)} | "
            + " | ".join(_cell(*cells[t]) for t in names)
            + f" | **{_cell(avg, std, len(records))}** |"
        )
    return lines, summary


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
        log = out / "logs" / record["run"]["name"] / "job.log"
        if not log.exists():
            continue
        for line in log.read_text().splitlines():
            parts = [p.strip() for p in line.strip().strip("|").split("|")]
            if len(parts) == 2 and parts[0] in ("approx_kl_after_update", "ratio_clip_fraction", "ratio_std"):
                values[parts[0]].append(float(parts[1]))
    return {k: round(float(np.mean(v)), 4) for k, v in values.items()}


def scale_sections(groups: dict[str, list[dict]], summary: dict) -> list[str]:
    """The paper-scale one-task tables: success (greedy, sampled) and RL - SFT paired on the same episodes."""
    sections: list[str] = []
    push = "MetaWorld-push-v3"
    reach = "MetaWorld-reach-v3"
    paper = "paper-scale updates (16,384 decisions, 1 epoch of 512-minibatches)"
    scale_rows: list[tuple[str, str, str | None, str, int]] = [
        ("SFT K=2 (50 demos)", "", "MetaWorld-reach-v3-50demos", reach, 2),
        (f"SFT → RL K=2, {paper}, critic", "mt1-reach-sft50-k2-paper", None, reach, 2),
        (f"SFT → RL K=2, {paper}, group baseline (G = 8, RLOO)", "mt1-reach-sft50-k2-paper-group", None, reach, 2),
        *continuation_rows(groups, "mt1-reach-sft50-k2-paper-group", reach),
    ]
    push_scale = [
        ("SFT K=2 (10 demos)", "", "MetaWorld-push-v3-10demos", push, 2),
        (f"SFT → RL K=2, {paper}, critic", "mt1-push-sft10-k2-paper", None, push, 2),
        (f"SFT → RL K=2, {paper}, group baseline (G = 8, RLOO)", "mt1-push-sft10-k2-paper-group", None, push, 2),
        *continuation_rows(groups, "mt1-push-sft10-k2-paper-group", push),
    ]
    lines, summary["MT1_scale"] = single_table(groups, scale_rows + push_scale)
    sections += ["## Paper-scale updates on one Meta-World task (reach-v3: 50-demo SFT, push-v3: 10-demo SFT)", ""]
    sections += [*lines, ""]
    for rows, sft_model, task in ((scale_rows, "MetaWorld-reach-v3-50demos", reach),
                                  (push_scale, "MetaWorld-push-v3-10demos", push)):  # fmt: skip
        paired = [(label, group) for label, group, sft, _, _ in rows if sft is None]
        lines, summary[f"MT1_scale_paired {task}"] = paired_table(groups, sft_model, task, 2, paired)
        sections += [f"### {task}: RL - SFT on the same 200 evaluation episodes", "", *lines, ""]
    lines, summary["MT1_scale_continue"] = continuation_table(groups)
    if len(lines) > 2:
        sections += ["### 16 more updates of a finished run at rollout T, continued - started, same 200 episodes", ""]
        sections += [*lines, ""]
    lines = ["| run | decisions | simulator steps | training episodes | train wall (min) | eval episodes |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for _, group, sft, _, _ in scale_rows + push_scale:
        for r in sorted(groups.get(group, []) if sft is None else [], key=lambda r: r["run"]["seed"]):
            lines.append(f"| {r['run']['name']} | {r['decisions']} | {r['sim_steps']} | {r['train_episodes']} | "
                         f"{r['train_seconds'] / 60:.0f} | {r['run']['eval_episodes']} |")  # fmt: skip
    sections += ["### Budgets (wall time on the 2-core machine, one torch thread, two runs at a time)", "", *lines, ""]
    return sections


def continuation_rows(groups: dict[str, list[dict]], base: str, task: str) -> list[tuple[str, str, None, str, int]]:
    """Table rows of every continuation of ``base`` (chains included: ``base-then-T0.5-then-T0.5``), shortest first."""
    found = sorted((g for g in groups if g.startswith(base + CONTINUED)), key=lambda g: (g.count(CONTINUED), g))
    rows = []
    for group in found:
        temperatures = [t for t in group.removeprefix(base).split(CONTINUED) if t]  # 16 updates at each
        label = f"the group run + {16 * len(temperatures)} updates at rollout T = {' then '.join(temperatures)}"
        rows.append((label, group, None, task, 2))
    return rows


def continuation_table(groups: dict[str, list[dict]]) -> tuple[list[str], dict]:
    """Each continuation run (``rl_results.py --only continue``; group ``<start>-then-T<T>``) against the run it
    started from, per seed, on the same evaluation episodes (paired)."""
    lines = ["| continuation | seed | greedy: start → end (Δ ± paired s.e.) | sampled: start → end (Δ ± s.e.) |",
             "|---|---|---|---|"]  # fmt: skip
    summary: dict = {}
    for group in sorted((g for g in groups if CONTINUED in g), key=lambda g: (g.count(CONTINUED), g)):
        start_group, _, t = group.rpartition(CONTINUED)
        start = {r["run"]["seed"]: r for r in groups.get(start_group, [])}
        for record in sorted(groups[group], key=lambda r: r["run"]["seed"]):
            seed = record["run"]["seed"]
            if seed not in start:
                continue
            cells = []
            for mode in MODES:
                a = next(EvalRow(**r) for r in start[seed]["rows"] if r["mode"] == mode)
                b = next(EvalRow(**r) for r in record["rows"] if r["mode"] == mode)
                diff, se = paired_difference(a, b)
                cells.append(f"{a.success_rate:.3f} → {b.success_rate:.3f} ({diff:+.3f} ± {se:.3f})")
                summary.setdefault(group, {})[f"s{seed} {mode}"] = [a.success_rate, b.success_rate, diff, se]
            lines.append(f"| {start_group} → T = {t} | {seed} | " + " | ".join(cells) + " |")
    return lines, summary


def variation_section(out: Path, groups: dict[str, list[dict]], summary: dict) -> list[str]:
    """Never / sometimes / always solved evaluation variations before (SFT) and after RL, from the
    ``benchmarks/variation_outcomes.py --pool eval`` records ``<SFT zip name>-eval.json`` and ``<run>-eval.json``."""
    folder = out.parent / "variation_outcomes"
    names = ["MetaWorld-reach-v3-50demos", "MetaWorld-push-v3-10demos"]
    names += [r["run"]["name"] for f in RESUMABLE_FIGURES for g in CURVES[f] for r in groups.get(g, [])]
    lines = ["| model | variations x sampled episodes | success | never | sometimes | always |", "|---" * 6 + "|"]
    for name in names:
        path = folder / f"{name}-eval.json"
        if path.exists():
            rec = json.loads(path.read_text())
            count = f"{len(rec['outcomes'])} x {rec['episodes_per_variation']}"
            cells = [f"{rec['success']:.3f}", str(rec["never"]), str(rec["sometimes"]), str(rec["always"])]
            lines.append(f"| {name} | {count} | " + " | ".join(cells) + " |")
            counts = {k: rec[k] for k in ("success", "never", "sometimes", "always")}
            summary.setdefault("variations", {})[name] = counts
    if len(lines) == 2:
        return []
    title = "## Evaluation variations never / sometimes / always solved (sampled decoding), before and after RL"
    return [title, "", *lines, ""]


def write_scale_report(out: Path) -> None:
    """``scale.md`` / ``summary_scale.json``: the paper-scale runs (``rl_results.py --only scale``) with their
    curves (against simulator steps and wall time) and post-update statistics."""
    from sb3_dvla.curves import plot_learning_curves

    groups = load_groups(out)
    summary: dict = {}
    sections = scale_sections(groups, summary)
    lines = ["| group | seeds | mean approx_kl_after_update | mean ratio_clip_fraction | mean ratio_std |",
             "|---|---|---|---|---|"]  # fmt: skip
    for figure in RESUMABLE_FIGURES:
        for group in CURVES[figure]:
            for record in groups.get(group, []):  # keep each run's statistics in its committed record
                if "update_stats" not in record and (stats := update_stats(out, [record])):
                    record["update_stats"] = stats
                    path = out / "runs" / f"{record['run']['name']}.json"
                    path.write_text(json.dumps(record, indent=1))
            per_run = [r["update_stats"] for r in groups.get(group, []) if r.get("update_stats")]
            keys = sorted({k for run in per_run for k in run})
            stats = {k: round(float(np.mean([run[k] for run in per_run if k in run])), 4) for k in keys}
            if stats:
                summary.setdefault("update_stats", {})[group] = stats
                cells = [f"{stats.get(k, float('nan')):.4f}" for k in UPDATE_KEYS]
                lines.append(f"| {group} | {len(groups[group])} | " + " | ".join(cells) + " |")
        present = [g for g in CURVES[figure] if g in groups]
        # the finished runs only (a run in progress has logs but no record); a resumed run's folders are joined
        specs = [f"{g}=" + ",".join(f"{out}/logs/{r['run']['name']}/ppo" for r in groups[g]) for g in present]
        if specs and all(glob.glob(p) for spec in specs for p in spec.partition("=")[2].split(",")):
            # thousands of episodes per run: a 500-episode window (≈ one update) instead of 50
            plot_learning_curves(specs, out / "curves" / f"{figure}.png", title=figure, window=500)
            plot_learning_curves(specs, out / "curves" / f"{figure}-wall.png", title=f"{figure} (wall time)", x="t",
                                 window=500)  # fmt: skip
        for name in (figure, f"{figure}-wall"):
            if specs and (out / "curves" / f"{name}.png").exists():
                sections.append(f"![{name}](curves/{name}.png)")
    sections += ["", "## How far each update moved the policy (DVLAMetrics, mean over updates)", "", *lines, ""]
    sections += variation_section(out, groups, summary)
    title = "# RL at paper scale (benchmarks/rl_results.py --only scale; report: benchmarks/report_rl.py --only scale)"
    (out / "scale.md").write_text("\n".join([title, "", *sections, ""]))
    (out / "summary_scale.json").write_text(json.dumps(summary, indent=1))
    print((out / "scale.md").read_text())


Row = tuple[str, str, str | None, str, int]  # label, group ('' for an SFT row), SFT model or None, task, K
PUSH_TASK = "MetaWorld-push-v3"
MT1_ROWS: tuple[Row, ...] = (
    ("SFT K=2 (10 demos)", "", "MetaWorld-push-v3-10demos", PUSH_TASK, 2),
    ("SFT → RL K=2 (YAML recipe)", "mt1-push-sft10-k2", None, PUSH_TASK, 2),
    ("SFT → RL K=2, 2048 decisions x 4 epochs x 4 minibatches, target_kl 0.02", "mt1-push-sft10-k2-big", None,
     PUSH_TASK, 2),
    ("SFT → RL K=2, dense reward (diagnostic)", "mt1-push-sft10-k2-dense", None, PUSH_TASK, 2),
    ("SFT → RL K=2, MLP critic, 4 epochs x 4 minibatches, target_kl 0.02, 10 warm-up", "mt1-push-sft10-k2-critic",
     None, PUSH_TASK, 2),
    ("SFT → RL K=2, MLP critic, λ = 1, 20 warm-up, 2x budget", "mt1-push-sft10-k2-critic-lam1", None, PUSH_TASK, 2),
    ("SFT → RL K=2, MLP critic, 2048 decisions x 4 epochs x 4 minibatches, target_kl 0.01, 2x budget",
     "mt1-push-sft10-k2-critic-kl", None, PUSH_TASK, 2),
    ("SFT → RL K=2, the same + ValueReplay (16 rollouts)", "mt1-push-sft10-k2-critic-kl-replay", None, PUSH_TASK, 2),
    ("SFT K=2", "", "MetaWorld-MT10-v3-50demos", "MT10/push-v3", 2),
    ("SFT → RL K=2", "mt1-push-k2", None, "MT10/push-v3", 2),
    ("SFT → RL K=2, 2048 decisions x 4 epochs x 4 minibatches, target_kl 0.02", "mt1-push-k2-big", None,
     "MT10/push-v3", 2),
    ("SFT K=1", "", "MetaWorld-MT10-v3-50demos", "MT10/reach-v3", 1),
    ("SFT → RL K=1", "mt1-reach-k1", None, "MT10/reach-v3", 1),
    *((f"SFT → RL K=1, {label}", f"mt1-reach-k1-{label}", None, "MT10/reach-v3", 1) for label in REACH_SWEEP),
)  # fmt: skip


def fetch_rows() -> list[Row]:
    rows: list[Row] = []
    for env, model in (
        ("FetchPush-v4", "FetchPush-v4-50demos"),
        ("FetchPickAndPlace-v4", "FetchPickAndPlace-v4-50demos"),
    ):
        short = env.removesuffix("-v4").lower()
        rows += [
            ("SFT K=2", "", model, env, 2),
            ("SFT → RL K=2", f"{short}-k2", None, env, 2),
            ("Gaussian PPO, dense", f"gauss-{short}-dense", None, env, 0),
            ("Gaussian PPO, sparse", f"gauss-{short}-sparse", None, env, 0),
        ]
    return rows


def ablation_rows() -> list[Row]:
    rows: list[Row] = []
    for task in ("push-v3", "pick-place-v3"):
        name = task.removesuffix("-v3")
        for k in (2, 4):
            rows.append((f"SFT K={k}", "", "MetaWorld-MT10-v3-50demos", f"MT10/{task}", k))
            for mode in ("trajectory", "final_step"):
                rows.append((f"RL K={k} {mode}", f"abl-{name}-k{k}-{mode}", None, f"MT10/{task}", k))
            variant = f"abl-{name}-k{k}-trajectory-lr1e-5"
            rows.append((f"RL K={k} trajectory, actor lr 1e-5", variant, None, f"MT10/{task}", k))
    return rows


def update_stats_section(out: Path, groups: dict[str, list[dict]], summary: dict) -> list[str]:
    """Mean post-update statistics per group (the paper-scale groups are on the scale page)."""
    lines = [
        "| group | seeds | mean approx_kl_after_update | mean ratio_clip_fraction | mean ratio_std |",
        "|---|---|---|---|---|",
    ]
    summary["update_stats"] = {}
    for group, records in sorted(groups.items()):
        if any(group in CURVES[f] for f in RESUMABLE_FIGURES):
            continue  # on the scale page
        stats = update_stats(out, records)
        if stats:
            summary["update_stats"][group] = stats
            lines.append(
                f"| {group} | {len(records)} | {stats.get('approx_kl_after_update', float('nan')):.4f} | "
                f"{stats.get('ratio_clip_fraction', float('nan')):.3f} | {stats.get('ratio_std', float('nan')):.3f} |"
            )
    return ["## How far each update moved the policy (DVLAMetrics, mean over updates)", "", *lines, ""]


def figure_links(out: Path, groups: dict[str, list[dict]]) -> list[str]:
    """Redraw each figure whose runs' logs are all on disk, and link every figure that exists."""
    from sb3_dvla.curves import plot_learning_curves

    curves, links = out / "curves", []
    figures = [*CURVES.items(), *((f + SAMPLED, tuple(g + SAMPLED for g in names)) for f, names in CURVES.items())]
    for figure, names in figures:
        if figure in RESUMABLE_FIGURES:
            continue  # on the scale page
        present = [g for g in names if g in groups]
        # -s<digit>: "g-s*" would also match the group's "-sampledconf-s0" twin and mix its runs into the curve
        specs = [f"{g}={out}/logs/{g}-s[0-9]*/ppo/*_1" for g in present]
        if specs and all(glob.glob(spec.partition("=")[2]) for spec in specs):
            plot_learning_curves(specs, curves / f"{figure}.png", title=figure)
        elif specs:  # logs/ is not committed: keep the committed figure rather than drop some of its curves
            print(f"{figure}: training logs missing for some of {present}; kept the existing figure")
        if specs and (curves / f"{figure}.png").exists():
            links.append(f"![{figure}](curves/{figure}.png)")
    return links


def write_report(out: Path) -> None:
    """``results.md`` / ``summary.json``: MT10, Fetch, the ablation, the one-task runs and their paired
    differences, post-update statistics and the learning curves."""
    groups = load_groups(out)
    sections: list[str] = []
    summary: dict = {}
    for mode, name in (("deterministic", "greedy"), ("stochastic", "sampled")):
        lines, summary[f"MT10 {name}"] = mt10_table(groups, mode)
        sections += [f"## MT10, {name} decoding (success, 50 evaluation episodes per task)", "", *lines, ""]
    lines, summary["Fetch"] = single_table(groups, with_sampled_rows(fetch_rows()))
    sections += ["## Fetch", "", *lines, ""]
    lines, summary["ablation"] = single_table(groups, with_sampled_rows(ablation_rows()))
    sections += ["## Trajectory vs final-step log-prob (one seed)", "", *lines, ""]
    lines, summary["MT1"] = single_table(groups, list(MT1_ROWS))
    title = "## One task (MetaWorld-push-v3 from its own 10-demo SFT; MT10 pinned with fixed_task: push = 1, reach = 0)"
    sections += [title, "", *lines, ""]
    paired = [(label, group) for label, group, sft, task, _ in MT1_ROWS if task == PUSH_TASK and sft is None]
    lines, summary["MT1_paired"] = paired_table(groups, "MetaWorld-push-v3-10demos", PUSH_TASK, 2, paired)
    title = "### MetaWorld-push-v3: RL - SFT on the same 200 evaluation episodes (runs with per-episode outcomes)"
    sections += [title, "", *lines, ""]
    sections += update_stats_section(out, groups, summary)
    sections += figure_links(out, groups)
    (out / "results.md").write_text("\n".join(["# RL results (benchmarks/rl_results.py)", "", *sections, ""]))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print((out / "results.md").read_text())


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(RL_RESULTS))
    parser.add_argument("--only", default=None, help="'scale': write only the paper-scale page (scale.md)")
    args = parser.parse_args()
    (write_scale_report if args.only == "scale" else write_report)(Path(args.out))
