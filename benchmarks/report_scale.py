"""``scale.md`` / ``summary_scale.json``: the paper-scale runs (``rl_results.py --only scale,continue``) with their
continuations, curves against simulator steps and wall time, post-update statistics and evaluation variations.

    python benchmarks/report_rl.py --only scale
"""

from __future__ import annotations

import json
from pathlib import Path

from experiments import VARIANTS  # benchmarks/experiments.py
from report_tables import (  # benchmarks/report_tables.py
    CURVE_WINDOW,
    CURVES,
    RESUMABLE_FIGURES,
    UPDATE_HEADER,
    VALIDATION_NOTE,
    EvalRow,
    draw_figure,
    figure_runs,
    load_groups,
    paired_difference,
    paired_table,
    single_table,
    store_log_facts,
    update_stats_rows,
    write_page,
)

from sb3_dvla.evaluation import MODES

CONTINUED = "-then-T"  # a continuation's group: <start group>-then-T<rollout temperature> (rl_results.continuation)


def scale_sections(groups: dict[str, list[dict]], summary: dict) -> list[str]:
    """The paper-scale one-task tables: success (greedy, sampled) and RL - SFT paired on the same episodes."""
    sections: list[str] = []
    push = "MetaWorld-push-v3"
    reach = "MetaWorld-reach-v3"
    paper = "paper-scale updates (16,384 decisions, 1 epoch of 512-minibatches)"
    methods = (  # (label, group suffix): the same cells on both tasks
        (f"SFT → RL K=2, {paper}, critic", "-paper"),
        (f"SFT → RL K=2, {paper}, group baseline (G = 8, RLOO)", "-paper-group"),
        (f"SFT → RL K=2, {paper}, group baseline, mean path log-prob, lr 1e-5", "-paper-group-mean"),
        ("SFT → RL K=2, the suite's YAML recipe (512 decisions per update), same decisions", "-yaml"),
        (f"SFT → RL K=2, {paper}, group baseline, rollout T = 1.6 from the start", "-paper-group-T1.6"),
        (
            "SFT → RL K=2, the BC-Gaussian's PPO step (512 decisions per update, 4 epochs of 2 minibatches, lr 1e-5, "
            "target_kl 0.02, normalised reward), same decisions",
            "-gaussrecipe",
        ),
    )

    Row = tuple[str, str, str | None, str, int]  # label, group, SFT model, task, K

    def task_rows(prefix: str, sft_label: str, sft_model: str, task: str) -> list[Row]:
        """The SFT row, one row per method and the continuations of the task's group run."""
        rows: list[Row] = [(sft_label, "", sft_model, task, 2)]
        rows += [(label, prefix + suffix, None, task, 2) for label, suffix in methods]
        return rows + continuation_rows(groups, f"{prefix}-paper-group", task)

    scale_rows = task_rows("mt1-reach-sft50-k2", "SFT K=2 (50 demos)", "MetaWorld-reach-v3-50demos", reach)
    push_scale = task_rows("mt1-push-sft10-k2", "SFT K=2 (10 demos)", "MetaWorld-push-v3-10demos", push)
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
            wall = r.get("train_wall_seconds", r["train_seconds"])  # older records: the last process's time only
            lines.append(f"| {r['run']['name']} | {r['decisions']} | {r['sim_steps']} | {r['train_episodes']} | "
                         f"{wall / 60:.0f} | {r['run']['eval_episodes']} |")  # fmt: skip
    title = ("### Budgets (training wall time summed over a resumed run's processes, from its monitor files; "
             "the 2-core machine, one torch thread, two runs at a time)")  # fmt: skip
    sections += [title, "", *lines, ""]
    return sections


def continuation_rows(groups: dict[str, list[dict]], base: str, task: str) -> list[tuple[str, str, None, str, int]]:
    """Table rows of every continuation of ``base`` (chains included: ``base-then-T0.5-then-T0.5``), shortest first."""
    found = sorted((g for g in groups if g.startswith(base + CONTINUED)), key=lambda g: (g.count(CONTINUED), g))
    rows = []
    for group in found:
        temperatures = [t for t in group.removeprefix(base).split(CONTINUED) if t]  # 16 updates at each
        label = f"the group run + {16 * len(temperatures)} updates at rollout T = " + " then ".join(
            map(temperature_label, temperatures))  # fmt: skip
        rows.append((label, group, None, task, 2))
    return rows


def temperature_label(piece: str) -> str:
    """``"0.5"`` -> ``"0.5"``; ``"1.0-dense"`` -> ``"1.0 (dense reward)"`` (a continuation's T and its
    ``experiments.VARIANTS`` suffix, shown by the variant's label)."""
    temperature, _, variant = piece.partition("-")
    return f"{temperature} ({VARIANTS[variant]['label']})" if variant else temperature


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
            lines.append(f"| {start_group} → T = {temperature_label(t)} | {seed} | " + " | ".join(cells) + " |")
    return lines, summary


#: the SFT zips of the variation table (its first rows) and the prefix of the runs that start from each
SFT_PREFIX = {"MetaWorld-reach-v3-50demos": "mt1-reach-", "MetaWorld-push-v3-10demos": "mt1-push-"}
TRADE_MARGIN = 3  #: a variation counts as gained / lost when its successes (of 8) move by at least this much


def traded(before: dict[str, str], after: dict[str, str], margin: int = TRADE_MARGIN) -> tuple[int, int]:
    """``(gained, lost)``: the variations (keys of both records' per-variation outcome strings) whose success
    count rose / fell by at least ``margin`` from ``before`` to ``after``."""
    moves = [after[v].count("1") - before[v].count("1") for v in before if v in after]
    return sum(m >= margin for m in moves), sum(m <= -margin for m in moves)


def variation_section(out: Path, groups: dict[str, list[dict]], summary: dict) -> list[str]:
    """Never / sometimes / always solved evaluation variations before (SFT) and after RL, from the
    ``benchmarks/variation_outcomes.py --pool eval`` records ``<SFT zip name>-eval.json`` and ``<run>-eval.json``."""
    folder = out.parent / "variation_outcomes"
    names = [*SFT_PREFIX]
    names += [r["run"]["name"] for f in RESUMABLE_FIGURES for g in CURVES[f] for r in groups.get(g, [])]
    header = "| model | variations x sampled episodes | success | never | sometimes | always | gained / lost vs SFT |"
    lines = [header, "|---" * 7 + "|"]
    records = {n: json.loads(p.read_text()) for n in names if (p := folder / f"{n}-eval.json").exists()}
    for name, rec in records.items():
        count = f"{len(rec['outcomes'])} x {rec['episodes_per_variation']}"
        cells = [f"{rec['success']:.3f}", str(rec["never"]), str(rec["sometimes"]), str(rec["always"])]
        counts = {k: rec[k] for k in ("success", "never", "sometimes", "always")}
        sft = next((records[n] for n, prefix in SFT_PREFIX.items() if n in records and name.startswith(prefix)), None)
        if sft is not None and sft is not rec:
            gained, lost = traded(sft["outcomes"], rec["outcomes"])
            cells.append(f"+{gained} / -{lost}")
            counts |= dict(gained=gained, lost=lost)
        else:
            cells.append("-")
        lines.append(f"| {name} | {count} | " + " | ".join(cells) + " |")
        summary.setdefault("variations", {})[name] = counts
    if len(lines) == 2:
        return []
    title = "## Evaluation variations never / sometimes / always solved (sampled decoding), before and after RL"
    note = (
        "Each model samples at its own rollout temperature (stored in its zip): T = 1 for the SFT zips and the "
        "runs from SFT, a continuation's last T for a continuation (`-then-T0.25`: T = 0.25). Gained / lost: "
        f"variations that the model solves at least {TRADE_MARGIN} times more / fewer (of 8) than the task's SFT zip."
    )
    return [title, "", note, "", *lines, ""]


def write_scale_report(out: Path) -> None:
    """``scale.md`` / ``summary_scale.json``: the paper-scale runs (``rl_results.py --only scale``) with their
    curves (against simulator steps and wall time) and post-update statistics."""
    write_page(out / "scale.md", *scale_page(out, update=True), out / "summary_scale.json")


def scale_page(out: Path, update: bool = False) -> tuple[str, dict]:
    """The text of ``scale.md`` and its summary from the committed run records, variation records and figures.

    ``update``: first store each finished run's post-update statistics and training wall time in its record
    (read from its logs, when on disk) and redraw the curves from the logs; without it nothing is written, so a
    clean clone rebuilds the committed page from the committed files alone.
    """
    groups = load_groups(out)
    summary: dict = {}
    sections = scale_sections(groups, summary)
    lines = list(UPDATE_HEADER)
    for figure in RESUMABLE_FIGURES:
        if update:  # keep each run's statistics and wall time in its record
            store_log_facts(out, [r for g in CURVES[figure] for r in groups.get(g, [])])
        rows, stats = update_stats_rows(groups, list(CURVES[figure]))
        lines += rows
        if stats:
            summary.setdefault("update_stats", {}).update(stats)
        runs = figure_runs(groups, CURVES[figure])  # a resumed run's folders are joined
        if update:  # thousands of episodes per run: a CURVE_WINDOW-episode window (≈ one update) instead of 50
            draw_figure(out, figure, runs, title=figure, window=CURVE_WINDOW, axes=("env_steps", "t"))
        for name in (figure, f"{figure}-wall"):
            if runs and (out / "curves" / f"{name}.png").exists():
                sections.append(f"![{name}](curves/{name}.png)")
    sections += ["", "## How far each update moved the policy (DVLAMetrics, mean over updates)", "", *lines, ""]
    sections += variation_section(out, groups, summary)
    title = "# RL at paper scale (benchmarks/rl_results.py --only scale; report: benchmarks/report_rl.py --only scale)"
    return "\n".join([title, "", VALIDATION_NOTE, "", *sections, ""]), summary
