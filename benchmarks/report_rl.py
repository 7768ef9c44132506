"""Tables (results.md, summary.json) and learning curves (curves/*.png) for benchmarks/rl_results.py; with
``--only scale``, the paper-scale page instead (``report_scale.py``). The shared tables: ``report_tables.py``.

    python benchmarks/report_rl.py [--out benchmarks/results/rl] [--only scale]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from common import RL_RESULTS  # benchmarks/common.py
from experiments import headline_groups  # benchmarks/experiments.py
from report_tables import (  # benchmarks/report_tables.py
    CURVES,
    REACH_SWEEP,
    RESUMABLE_FIGURES,
    SFT,
    UPDATE_HEADER,
    VALIDATION_NOTE,
    Row,
    _budget,
    _cell,
    draw_figure,
    figure_runs,
    load_groups,
    paired_table,
    per_task,
    sft_success,
    single_table,
    store_log_facts,
    update_stats_rows,
    write_page,
)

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


PUSH_TASK = "MetaWorld-push-v3"
MT1_ROWS: tuple[Row, ...] = (
    ("SFT K=2 (10 demos)", "", "MetaWorld-push-v3-10demos", PUSH_TASK, 2),
    ("SFT → RL K=2 (YAML recipe)", "mt1-push-sft10-k2", None, PUSH_TASK, 2),
    ("SFT → RL K=2, 2048 decisions x 4 epochs x 4 minibatches, target_kl 0.02", "mt1-push-sft10-k2-big", None,
     PUSH_TASK, 2),
    ("SFT → RL K=2, dense reward (diagnostic)", "mt1-push-sft10-k2-dense", None, PUSH_TASK, 2),
    ("SFT → RL K=2, MLP critic, 4 epochs x 4 minibatches, target_kl 0.02, 10 warm-up", "mt1-push-sft10-k2-critic",
     None, PUSH_TASK, 2),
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


def on_this_page(groups: dict[str, list[dict]]) -> list[str]:
    """The groups of this page: every recorded group but those of the paper-scale and headline pages."""
    headline = {g.name for g in headline_groups()}
    return [g for g in sorted(groups) if g not in headline and not any(g in CURVES[f] for f in RESUMABLE_FIGURES)]


def update_stats_section(groups: dict[str, list[dict]], summary: dict) -> list[str]:
    """Mean post-update statistics per group, from the run records (the paper-scale groups are on the scale page)."""
    lines, summary["update_stats"] = update_stats_rows(groups, on_this_page(groups))
    if not lines:  # the records before 2026-12-17 never held them, and their logs are gone
        lines = ["No run on this page holds its post-update statistics in its record."]
    else:
        lines = [*UPDATE_HEADER, *lines]
    return ["## How far each update moved the policy (DVLAMetrics, mean over updates)", "", *lines, ""]


def figures() -> list[tuple[str, tuple[str, ...]]]:
    """This page's figures and their groups: each figure of ``CURVES`` but the paper-scale page's."""
    return [(f, names) for f, names in CURVES.items() if f not in RESUMABLE_FIGURES]


def draw_figures(out: Path, groups: dict[str, list[dict]]) -> None:
    """Redraw each figure from its runs' logs when all are on disk, else from its committed points."""
    for figure, names in figures():
        draw_figure(out, figure, figure_runs(groups, names), title=figure, folder="ppo/*_1")


def figure_links(out: Path, groups: dict[str, list[dict]]) -> list[str]:
    """A link to every figure that exists and has a recorded group."""
    return [
        f"![{figure}](curves/{figure}.png)"
        for figure, names in figures()
        if any(g in groups for g in names) and (out / "curves" / f"{figure}.png").exists()
    ]


HISTORY_NOTE = (
    "Superseded: these runs used the small-update entries of zoo_configs/ppo.yml (8 envs x 64 decisions per "
    "update on Meta-World, 8 x 32 on Fetch) and the earlier recipe's SFT zips. The current results, at the "
    "paper-group recipe from the sb3-dvla sft defaults, are on headline.md and scale.md."
)


def results_page(out: Path) -> tuple[str, dict]:
    """The text of ``results.md`` and its summary (MT10, Fetch, the ablation, the one-task runs and their paired
    differences, post-update statistics, figure links) from the committed records alone; writes nothing."""
    groups = load_groups(out)
    sections: list[str] = []
    summary: dict = {}
    for mode, name in (("deterministic", "greedy"), ("stochastic", "sampled")):
        lines, summary[f"MT10 {name}"] = mt10_table(groups, mode)
        sections += [f"## MT10, {name} decoding (success, 50 evaluation episodes per task)", "", *lines, ""]
    lines, summary["Fetch"] = single_table(groups, fetch_rows())
    sections += ["## Fetch", "", *lines, ""]
    lines, summary["ablation"] = single_table(groups, ablation_rows())
    sections += ["## Trajectory vs final-step log-prob (one seed)", "", *lines, ""]
    lines, summary["MT1"] = single_table(groups, list(MT1_ROWS))
    title = "## One task (MetaWorld-push-v3 from its own 10-demo SFT; MT10 pinned with fixed_task: push = 1, reach = 0)"
    sections += [title, "", *lines, ""]
    paired = [(label, group) for label, group, sft, task, _ in MT1_ROWS if task == PUSH_TASK and sft is None]
    lines, summary["MT1_paired"] = paired_table(groups, "MetaWorld-push-v3-10demos", PUSH_TASK, 2, paired)
    title = "### MetaWorld-push-v3: RL - SFT on the same 200 evaluation episodes (runs with per-episode outcomes)"
    sections += [title, "", *lines, ""]
    sections += update_stats_section(groups, summary)
    sections += figure_links(out, groups)
    title = "# History: RL at the 512-decision YAML recipe (benchmarks/rl_results.py; report: benchmarks/report_rl.py)"
    return "\n".join([title, "", HISTORY_NOTE, "", VALIDATION_NOTE, "", *sections, ""]), summary


def write_report(out: Path) -> None:
    """``results.md`` / ``summary.json`` (:func:`results_page`), after storing in each record what only its logs
    hold and redrawing the curves."""
    groups = load_groups(out)
    store_log_facts(out, [r for g in on_this_page(groups) for r in groups[g]])
    draw_figures(out, groups)
    write_page(out / "results.md", *results_page(out), out / "summary.json")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(RL_RESULTS))
    parser.add_argument("--only", default=None, help="'scale': write only the paper-scale page (scale.md)")
    args = parser.parse_args()
    if args.only == "scale":
        from report_scale import write_scale_report  # benchmarks/report_scale.py

        write_scale_report(Path(args.out))
    else:
        write_report(Path(args.out))
