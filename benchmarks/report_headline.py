"""The headline page (``benchmarks/results/rl/headline.md``, ``summary_headline.json``): the ``--only headline``
runs of ``benchmarks/rl_results.py`` (``experiments.headline_groups``) against their SFT starts and the Gaussian
baselines, with the issue's targets, the efficiency columns and the learning curves.

Every difference is paired on the same evaluation episodes (:func:`sb3_dvla.evaluation.paired_difference`): RL −
start against the start's rows on those episodes (on the test pool: its one test-pool evaluation; on the
validation pool: the rows the run recorded, ``benchmarks/sft_pairs.py``), trajectory − final-step and DVLA −
Gaussian seed by seed. A multi-task difference pairs the episodes of all tasks at once (the average's
difference). Cells are mean ± std over seeds; a difference with one seed shows its paired standard error.

    python benchmarks/report_headline.py        # also: rl_results.py --only headline, after its runs
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from common import RESULTS, RL_RESULTS, ROOT  # benchmarks/common.py
from experiments import ABLATION_UPDATES, MT10_DEFAULTS, headline_groups, start_of  # benchmarks/experiments.py
from report_tables import (  # benchmarks/report_tables.py
    CURVE_WINDOW,
    draw_figure,
    figure_runs,
    load_groups,
    sft_success,
    store_log_facts,
    updates,
    write_page,
)
from sft_pairs import sft_rows_for  # benchmarks/sft_pairs.py

from sb3_dvla.evaluation import (
    MODES,
    EvalRow,
    OneSidedTest,
    first_episodes,
    one_sided_test,
    paired_difference,
    wilson_interval,
)
from sb3_dvla.protocol import check_report_rows

TEST_POOL = RESULTS / "test_pool"  #: benchmarks/test_pool.py's records: the models evaluated once on the test pool

MT10_TASKS = tuple(json.loads((MT10_DEFAULTS[10].with_suffix("") / "hybrid_steps.json").read_text())["by_task"])
GREEDY, SAMPLED = MODES  # "deterministic", "stochastic"
DECODING = {GREEDY: "greedy", SAMPLED: "sampled"}
ONE_TASK_DVLA = {  # the DVLA side of "DVLA ≥ the BC-initialised Gaussian": from the defaults SFT zip of the anchor's
    # demos (observations standardised with their statistics, as the anchor's), paper-group recipe, 48 updates
    "reach": "hl-dvla-reach-sft50-k2",
    "push": "hl-dvla-push-sft10-k2",
}
GAUSSIAN_DVLA = {"mt10": "hl-mt10-sft50-hybrid", **ONE_TASK_DVLA}  #: task -> the DVLA group the Gaussians meet there
#: task -> [(label, group), ...]: other DVLA cells against the same Gaussian, each from another SFT zip of the same
#: demos, in a table per start with its DVLA − BC-Gaussian, and in a clause of the verdict (which they do not
#: decide): the earlier cells of scale.md (rl_at_scale.md), from issue 16's SFT zips, which feed the denoiser raw
#: observations (``normalize_observations=False``), and the ordinal-head SFT probe (sft_sweep.py), same decisions
OTHER_DVLA = {
    "reach": [("DVLA, issue 16's SFT (raw observations), paper-group recipe", "mt1-reach-sft50-k2-paper-group")],
    "push": [
        ("DVLA, issue 16's SFT (raw observations), paper-group recipe", "mt1-push-sft10-k2-paper-group"),
        (
            "DVLA, issue 16's SFT, at the BC-Gaussian's PPO step (1,536 updates of 512 decisions, 4 epochs of 2 "
            "minibatches, lr 1e-5)",
            "mt1-push-sft10-k2-gaussrecipe",
        ),
        (
            "DVLA, ordinal-head SFT (standardised observations), paper-group recipe",
            "mt1-push-sft10-ordinal-k2-paper-group",
        ),
    ],
}


def rows(record: dict, mode: str, key: str = "rows") -> list[EvalRow]:
    """A record's evaluation rows in decoding ``mode``, in task order; ``key="sft_rows"``: its SFT start's on the
    same episodes (see :func:`with_sft_rows`)."""
    return [EvalRow(**r) for r in record.get(key, []) if r["mode"] == mode]


def with_sft_rows(records: list[dict], out: Path) -> None:
    """Give each record from an SFT zip (or a BC anchor) that holds no ``sft_rows`` (made before runs recorded them)
    its start's rows on the same episodes, from the zip's published ``eval.json`` or ``out/sft_pairs`` (nothing is
    evaluated here; in memory only)."""
    for record in records:
        start = start_of(record["run"])
        if "sft_rows" not in record and start:
            rl_rows = [EvalRow(**r) for r in record["rows"]]
            found = sft_rows_for(ROOT / start[1], rl_rows, out / "sft_pairs", evaluate=False)
            record["sft_rows"] = [asdict(r) for r in found]


def subset(row: EvalRow, episodes: int, n_envs: int = 10) -> EvalRow:
    """``row`` as an ``episodes``-episode evaluation of the same protocol would have it
    (:func:`sb3_dvla.evaluation.first_episodes`): the same row when it has that many."""
    if row.episodes == episodes:
        return row
    outcomes = first_episodes(row.outcomes, episodes, n_envs)
    k = outcomes.count("1")
    low, high = wilson_interval(k, episodes)
    return replace(row, episodes=episodes, successes=k, success_rate=k / episodes, ci_low=low, ci_high=high,
                   outcomes=outcomes)  # fmt: skip


def start_records(folder: Path = TEST_POOL) -> dict[str, list[dict]]:
    """Each start's single test-pool evaluation (``folder/sft``): its path (as run records name it) -> its rows."""
    return {r["sft"]: r["rows"] for p in sorted((folder / "sft").glob("*.json")) if (r := json.loads(p.read_text()))}


def same_episodes(start: list[dict], rl_rows: list[EvalRow]) -> list[EvalRow]:
    """A start's rows (one longer evaluation) on the episodes of each of ``rl_rows``: the same task, K and mode,
    the first ``episodes`` of it; rows it lacks are left out (so :func:`vs_sft` skips that seed)."""
    found = {(r["task"], r["denoising_steps"], r["mode"]): EvalRow(**r) for r in start}
    keys = [(r.task, r.denoising_steps, r.mode) for r in rl_rows]
    return [subset(found[key], r.episodes) for key, r in zip(keys, rl_rows, strict=True) if key in found]


def on_test_pool(groups: dict[str, list[dict]], folder: Path = TEST_POOL) -> dict[str, list[dict]]:
    """The records as the test pool has them: each record with a test-pool evaluation (``folder/runs``) gets its
    rows from there and its start's rows on the same episodes from the start's single test-pool evaluation
    (``folder/sft``); a record without one is left out, and so is a group left with none.

    :raises ValueError: if a row comes from another pool (:func:`sb3_dvla.protocol.check_report_rows`).
    """
    starts = start_records(folder)
    found: dict[str, list[dict]] = {}
    for group, records in groups.items():
        for record in records:
            path = folder / "runs" / f"{record['run']['name']}.json"
            if not path.exists():
                continue
            tested = [EvalRow(**r) for r in json.loads(path.read_text())["rows"]]
            start = start_of(record["run"])
            sft = same_episodes(starts[start[1]], tested) if start and start[1] in starts else []
            check_report_rows([*tested, *sft], f"the test-pool headline's {record['run']['name']}")
            moved = {k: v for k, v in record.items() if k != "sft_rows"}
            found.setdefault(group, []).append(moved | dict(rows=[asdict(r) for r in tested],
                                                             sft_rows=[asdict(r) for r in sft]))  # fmt: skip
    return found


StartRate = Callable[[Path, str, int, str, int], "float | None"]  # (start zip, task, K, mode, episodes) -> success


def published_start(sft: Path, task: str, k: int, mode: str, _episodes: int) -> float | None:
    """A defaults SFT zip's success from its published ``eval.json`` (the validation pool)."""
    return sft_success(f"defaults/{sft.stem}", task, k, mode)


def tested_start(folder: Path = TEST_POOL) -> StartRate:
    """A start's success from its test-pool record in ``folder/sft``, on the first ``episodes`` of each task."""
    starts = start_records(folder)

    def rate(sft: Path, task: str, k: int, mode: str, episodes: int) -> float | None:
        key = str(sft.relative_to(ROOT))
        probe = EvalRow(task, "", None, k, mode, episodes, 0, 0.0, 0.0, 0.0)
        found = same_episodes(starts.get(key, []), [probe])
        return found[0].success_rate if found else None

    return rate


def joined(parts: list[EvalRow]) -> EvalRow:
    """Several tasks' rows as one row over all their episodes (its rate is the average of equal-size tasks)."""
    outcomes = "".join(r.outcomes for r in parts)
    n, k = len(outcomes), outcomes.count("1")
    return EvalRow("+".join(r.task for r in parts), parts[0].env_id, None, parts[0].denoising_steps, parts[0].mode,
                   n, k, k / max(n, 1), 0.0, 0.0, outcomes)  # fmt: skip


def by_seed(records: list[dict]) -> dict[int, dict]:
    return {r["run"]["seed"]: r for r in records}


def counted(n: int, noun: str) -> str:
    """``n`` and the noun, plural unless ``n`` is 1: ``counted(2, "seed")`` -> ``"2 seeds"``."""
    return f"{n} {noun}{'s' if n != 1 else ''}"


def n_seeds(n: int) -> str:
    return counted(n, "seed")


def spread(values: list[float], fmt: str = ".2f") -> str:
    """``mean ± std`` over seeds (just the value for one seed)."""
    mean = f"{np.mean(values):{fmt}}"
    return f"{mean} ± {np.std(values):{fmt}}" if len(values) > 1 else mean


def delta(pairs: list[tuple[float, float]]) -> str:
    """Paired differences of the seeds: ``+d ± se`` for one seed, else ``mean ± std`` over seeds."""
    if len(pairs) == 1:
        return f"{pairs[0][0]:+.3f} ± {pairs[0][1]:.3f}"
    return f"{np.mean([d for d, _ in pairs]):+.3f} ± {np.std([d for d, _ in pairs]):.3f}"


def vs_sft(records: list[dict], mode: str) -> list[tuple[float, float]]:
    """Per seed: RL − SFT on the episodes of all the run's tasks (seeds whose SFT rows are not all found: none)."""
    pairs = []
    for record in records:
        rl, sft = rows(record, mode), rows(record, mode, "sft_rows")
        if rl and len(sft) == len(rl):
            pairs.append(paired_difference(joined(sft), joined(rl)))
    return pairs


def between(a: list[dict], b: list[dict], mode: str) -> list[tuple[float, float]]:
    """Per seed that both groups ran: ``b − a`` on the same episodes."""
    seeds_a, seeds_b = by_seed(a), by_seed(b)
    return [
        paired_difference(joined(rows(seeds_a[s], mode)), joined(rows(seeds_b[s], mode)))
        for s in sorted(set(seeds_a) & set(seeds_b))
    ]


def efficiency_cells(records: list[dict]) -> list[str]:
    """Simulator steps, updates, wall time per update and per million simulator steps (means over seeds; the wall
    columns over the seeds whose record holds ``train_wall_seconds``)."""
    steps = float(np.mean([r["sim_steps"] for r in records]))
    n_updates = [updates(r) for r in records]  # one YAML read per record
    timed = [(r, n) for r, n in zip(records, n_updates, strict=True) if r.get("train_wall_seconds") is not None]
    if not timed:
        return [f"{steps / 1e6:.2f}M", f"{n_updates[0]:.0f}", "-", "-"]
    per_update = np.mean([r["train_wall_seconds"] / n for r, n in timed])
    per_million = np.mean([r["train_wall_seconds"] / r["sim_steps"] * 1e6 for r, _ in timed])
    return [f"{steps / 1e6:.2f}M", f"{n_updates[0]:.0f}", f"{per_update:.0f}", f"{per_million:.0f}"]


EFFICIENCY_HEADER = "sim steps | updates | wall s / update | wall s / 1M steps"
WALL_NOTE = (
    "Wall times are training time from the runs' monitor files (a resumed run's processes summed, the part an "
    "interrupted process did after its last checkpoint left out: it was redone), two runs sharing the two cores: "
    "they compare runs made alike; benchmarks/efficiency.py is the timed measurement."
)


def compute_line(records: list[dict]) -> str:
    """The recorded runs' training wall time summed by seed (hours of one core each, as :data:`WALL_NOTE` measures
    it), with how many runs each sum holds; a record without ``train_wall_seconds`` is left out."""
    hours: dict[int, list[float]] = {}
    for record in records:
        if (seconds := record.get("train_wall_seconds")) is not None:
            hours.setdefault(record["run"]["seed"], []).append(seconds / 3600)
    cells = [f"seed {seed} {sum(h):.1f} h over {counted(len(h), 'run')}" for seed, h in sorted(hours.items())]
    return "Training wall time of the recorded headline runs, summed by seed (one core each): " + ", ".join(cells) + "."


def short_task(task: str) -> str:
    """An MT10 unit's task name as the tables show it: ``MT10/pick-place-v3`` -> ``pick-place``."""
    return task.removeprefix("MT10/").removesuffix("-v3")


def mt10_section(
    groups: dict[str, list[dict]], demos: int, mode: str, summary: dict, start_rate: StartRate = published_start
) -> list[str]:
    """MT10 from the ``demos``-demo joint SFT: SFT and RL at K = 1, 2 and hybrid, per task, in decoding ``mode``;
    the SFT rows from ``start_rate`` (50 episodes per task, as the RL rows)."""
    hybrid = json.loads((MT10_DEFAULTS[demos].with_suffix("") / "hybrid_steps.json").read_text())["by_task"]
    short = [short_task(t) for t in MT10_TASKS]
    lines = [
        f"| method | seeds | {' | '.join(short)} | **avg** | min | Δ avg vs SFT | {EFFICIENCY_HEADER} |",
        "|---" * (len(short) + 10) + "|",
    ]
    out = summary.setdefault(f"MT10 {demos} demos {DECODING[mode]}", {})
    for k in ("k1", "k2", "hybrid"):
        k_of = {t: hybrid[t] if k == "hybrid" else int(k[1]) for t in MT10_TASKS}
        found = [start_rate(MT10_DEFAULTS[demos], t, k_of[t], mode, 50) for t in MT10_TASKS]
        if None not in found:
            values = [float(v) for v in found if v is not None]
            out[f"SFT {k}"] = dict(avg=float(np.mean(values)), per_task=dict(zip(MT10_TASKS, values, strict=True)))
            cells = " | ".join(f"{v:.2f}" for v in values)
            lines.append(
                f"| SFT {k} | - | {cells} | **{np.mean(values):.2f}** | {min(values):.2f} | - | 0 | - | - | - |"
            )
        records = groups.get(f"hl-mt10-sft{demos}-{k}")
        if not records:
            continue
        per_task = {
            t: [next(r.success_rate for r in rows(rec, mode) if r.task == t) for rec in records] for t in MT10_TASKS
        }
        avgs = [float(np.mean([per_task[t][i] for t in MT10_TASKS])) for i in range(len(records))]
        mins = [float(min(per_task[t][i] for t in MT10_TASKS)) for i in range(len(records))]
        pairs = vs_sft(records, mode)
        out[f"RL {k}"] = dict(avg=avgs, min=mins, delta=pairs, seeds=[r["run"]["seed"] for r in records])
        cells = " | ".join(spread(per_task[t]) for t in MT10_TASKS)
        lines.append(f"| SFT → RL {k} | {len(records)} | {cells} | **{spread(avgs)}** | {spread(mins)} | "
                     f"{delta(pairs) if pairs else '-'} | {' | '.join(efficiency_cells(records))} |")  # fmt: skip
    hybrid_records = groups.get(f"hl-mt10-sft{demos}-hybrid")
    for k in ("k1", "k2"):
        if hybrid_records and (fixed := groups.get(f"hl-mt10-sft{demos}-{k}")):
            out["RL hybrid"].setdefault("vs", {})[f"RL {k}"] = pairs = between(fixed, hybrid_records, mode)
            lines.append(f"\nHybrid - {k}, paired per seed: {delta(pairs)} ({n_seeds(len(pairs))}).")
    target = "≥ +0.15 average over SFT" if demos == 10 else "≥ 0.95 average, every task ≥ 0.85"
    return [f"### {demos} demos, {DECODING[mode]} (target: {target})", "", *lines, ""]


def mt10_training_section(groups: dict[str, list[dict]], summary: dict) -> list[str]:
    """Where the MT10 runs' training success moved, per task: its mean over seeds in the first and the last
    quarter of each run's simulator steps (``train_success_by_task`` of the records, rolled over each quarter's
    finished episodes of that task, sampled decoding as trained)."""
    names = [f"hl-mt10-sft{d}-{k}" for d in MT10_DEFAULTS for k in ("k1", "k2", "hybrid")]
    stored = {
        g: facts for g in names if (facts := [f for r in groups.get(g, []) if (f := r.get("train_success_by_task"))])
    }
    if not stored:
        return []
    head = [f"| task | {' | '.join(g.removeprefix('hl-mt10-') for g in stored)} |", "|---" * (len(stored) + 1) + "|"]
    lines = []
    for index, task in enumerate(MT10_TASKS):
        cells = []
        for group, facts in stored.items():
            spans = [f["by_task"].get(str(index)) for f in facts]
            first, before, last = (float(np.mean([s[j] for s in spans if s and s[j] is not None])) for j in (0, -2, -1))
            steps = [f["sim_steps_by_task"].get(str(index)) for f in facts]
            sim_steps = float(np.mean(steps)) if None not in steps else None
            summary.setdefault(group, {})[task] = dict(first_quarter=first, third_quarter=before, last_quarter=last,
                                                       seeds=len(spans), sim_steps=sim_steps)  # fmt: skip
            cells.append(f"{first:.2f} → {last:.2f}")
        lines.append(f"| {short_task(task)} | {' | '.join(cells)} |")
    return ["### Training success by task, first → last quarter of each run (mean over its recorded seeds)", "",
            *head, *lines, ""]  # fmt: skip


def one_task_section(
    groups: dict[str, list[dict]], labelled: list[tuple[str, str]], summary: dict, trained: dict[str, list[float]]
) -> list[str]:
    """Rows (label, group) on one task unit: greedy and sampled success, RL − start paired (runs from an SFT zip or
    a BC anchor), and the training success where the group's runs began and ended (``trained``:
    :func:`training_success`). Each kind of start has one row: the table's SFT start (a run from another SFT zip
    raises: give it its own table) and the BC anchor of a BC-initialised Gaussian."""
    head = (f"| method | seeds | greedy | sampled | greedy Δ vs start | sampled Δ vs start | training success, first → "
            f"last {CURVE_WINDOW} episodes | {EFFICIENCY_HEADER} |")  # fmt: skip
    lines = [head, "|---" * 11 + "|"]
    shown: dict[str, list[float]] = {}  # "SFT" / "BC anchor" -> that start's (greedy, sampled) success
    for label, group in labelled:
        records = groups.get(group)
        if not records:
            continue
        origin = start_of(records[0]["run"])
        if origin and rows(records[0], GREEDY, "sft_rows"):
            kind = origin[0]
            start = [joined(rows(records[0], m, "sft_rows")).success_rate for m in MODES]
            if kind not in shown:
                shown[kind] = start
                lines.append(f"| {kind} start | - | {start[0]:.3f} | {start[1]:.3f} | - | - | - | 0 | - | - | - |")
                summary.setdefault(kind, dict(zip(MODES, start, strict=True)))
            elif start != shown[kind]:
                raise ValueError(f"{group} starts from another {kind} ({start}) than the table's row "
                                 f"({shown[kind]}): give each start its own table")  # fmt: skip
        rates = {m: [joined(rows(r, m)).success_rate for r in records] for m in MODES}
        pairs = {m: vs_sft(records, m) for m in MODES}
        summary[group] = dict(success=rates, delta=pairs, seeds=[r["run"]["seed"] for r in records])
        cells = [spread(rates[m], ".3f") for m in MODES] + [delta(pairs[m]) if pairs[m] else "-" for m in MODES]
        if curve := trained.get(group):
            summary[group]["training_success_first_last"] = curve
        cells.append(f"{curve[0]:.2f} → {curve[1]:.2f}" if curve else "-")
        lines.append(f"| {label} | {len(records)} | {' | '.join(cells)} | {' | '.join(efficiency_cells(records))} |")
    return lines if len(lines) > 2 else ["No run recorded yet."]


def fetch_section(groups: dict[str, list[dict]], summary: dict, trained: dict[str, list[float]]) -> list[str]:
    """One table per Fetch task (each from its own SFT zip, so each has its own SFT start row): SFT → RL, K = 2."""
    sections = []
    for group in FIGURES["headline-fetch"]:
        task = group.removeprefix("hl-").split("-")[0]  # fetchpickandplace, fetchpush
        lines = one_task_section(groups, [("SFT → RL K=2", group)], summary.setdefault(task, {}), trained)
        sections += [f"### {task}", "", *lines, ""]
    return sections


def ablation_section(groups: dict[str, list[dict]], summary: dict, trained: dict[str, list[float]]) -> list[str]:
    """Trajectory vs final-step at K = 2 and 4 on push-v3 and pick-place-v3 (MT10 pinned, 10-demo SFT)."""
    sections = []
    for task in ("push", "pick-place"):
        for k in (2, 4):
            name = f"hl-{task}-sft10-k{k}"
            entry = summary.setdefault(f"{task} K={k}", {})
            labelled = [(f"RL K={k} {m}", f"{name}-{m}") for m in ("trajectory", "final_step")]
            lines = one_task_section(groups, labelled, entry, trained)
            pairs = between(groups.get(f"{name}-final_step", []), groups.get(f"{name}-trajectory", []), GREEDY)
            if pairs:
                entry["trajectory - final_step"] = pairs
                lines += [
                    "",
                    f"Trajectory - final-step, greedy, paired per seed: {delta(pairs)} ({n_seeds(len(pairs))}).",
                ]
            sections += [f"### {task}-v3, K = {k}", "", *lines, ""]
    return sections


def gaussian_section(groups: dict[str, list[dict]], summary: dict, trained: dict[str, list[float]]) -> list[str]:
    """DVLA against the Gaussian baselines on each task, and DVLA − Gaussian on the same episodes, greedy; under a
    one-task comparison, the recorded :data:`OTHER_DVLA` cells in a table per SFT start."""
    sections = []
    for task, ours in GAUSSIAN_DVLA.items():
        from_bc = f"hl-gauss-bc-{task}"
        gaussians = [("Gaussian PPO from the BC anchor", from_bc)] if task in ONE_TASK_DVLA else []
        gaussians += [(f"Gaussian PPO from scratch, {r} reward", f"hl-gauss-{task}-{r}") for r in ("dense", "sparse")]
        entry = summary.setdefault(task, {})
        lines = one_task_section(groups, [(f"DVLA ({ours})", ours), *gaussians], entry, trained)
        lines += paired_lines(groups, [("DVLA", "DVLA", ours, label, group) for label, group in gaussians], entry)
        starts: dict[str, list[tuple[str, str]]] = {}  # SFT zip -> its recorded other cells
        for label, group in OTHER_DVLA.get(task, []):
            if records := groups.get(group):
                starts.setdefault(str(records[0]["run"]["sft"]), []).append((label, group))
        other = entry.setdefault("other", {}) if starts else {}
        for start, cells in starts.items():
            lines += ["", f"Other DVLA starts against the same BC-Gaussian ({from_bc}): from `{start}`", ""]
            lines += one_task_section(groups, cells, other, trained)
            lines += paired_lines(groups, [(lab, g, g, "the BC-Gaussian", from_bc) for lab, g in cells], other)
        sections += [f"### {task}", "", *lines, ""]
    return sections


def paired_lines(groups: dict[str, list[dict]], compared: list[tuple[str, ...]], entry: dict) -> list[str]:
    """For each (DVLA label, its summary key, its group, Gaussian label, Gaussian group): DVLA − Gaussian on the
    same episodes, greedy, paired per seed (stored in ``entry`` as ``"<key> - <Gaussian group>"``)."""
    lines = []
    for name, key, row, label, group in compared:
        if pairs := between(groups.get(group, []), groups.get(row, []), GREEDY):
            entry[f"{key} - {group}"] = pairs
            lines.append(f"\n{name} - {label}, greedy, paired per seed: {delta(pairs)} ({n_seeds(len(pairs))}).")
    return lines


def mean_delta(pairs: list[tuple[float, float]]) -> float:
    return float(np.mean([d for d, _ in pairs]))


RECIPE_TIMING = RESULTS / "efficiency_recipe.json"  #: efficiency.py --update-only --batches recipe


def timed_update(steps: str) -> float | None:
    """Seconds of one timed paper-group update of the default model with K config ``steps`` on the recipe's MT10
    batches (:data:`RECIPE_TIMING`, one script run on idle cores), or None if that config was not timed."""
    rows = json.loads(RECIPE_TIMING.read_text())["rows"] if RECIPE_TIMING.exists() else []
    return next((float(r["update"]["total_s"]) for r in rows if r["arch"] == "default" and r["steps"] == steps), None)


def k_label(group: str) -> str | None:
    """The K of a headline DVLA group (from its name), or None for a Gaussian one."""
    for piece in group.split("-"):
        if piece in ("k1", "k2", "k4", "hybrid"):
            return "hybrid" if piece == "hybrid" else f"K={piece[1]}"
    return None


def efficiency_section(groups: dict[str, list[dict]], summary: dict) -> list[str]:
    """The paper's Table 4 columns for the headline runs, by K: wall time per update and per million simulator
    steps (the same runs' columns as above, side by side)."""
    lines = [f"| K | group | seeds | {EFFICIENCY_HEADER} |", "|---|---|---|---|---|---|---|"]
    order = {"K=1": 0, "K=2": 1, "K=4": 2, "hybrid": 3}
    found = sorted(((k, g) for g in groups if g.startswith("hl-") and (k := k_label(g))), key=lambda kg: order[kg[0]])
    for k, group in found:
        cells = efficiency_cells(groups[group])
        summary[group] = dict(k=k, cells=cells)
        lines.append(f"| {k} | {group} | {len(groups[group])} | {' | '.join(cells)} |")
    return lines if found else ["No run recorded yet."]


SEEDS_ASKED = 3  #: seeds per row that the issue asks for


ALPHA = 0.05  #: the level of every verdict's one-sided test


def level_test(values: list[float], threshold: float) -> OneSidedTest | None:
    """Per-seed levels (e.g. greedy success) against ``threshold``: the one-sided t over seeds that their mean is
    above it; ``None`` with one seed (no seed spread to test)."""
    if len(values) < 2:
        return None
    test = one_sided_test([(v, 0.0) for v in values], threshold, ALPHA)
    return replace(test, name=f"one-sample t over {len(values)} seeds")


def decided(test: OneSidedTest | None) -> bool | None:
    """A verdict from a test: met at ``p < ALPHA``, undecided without a test."""
    return None if test is None else test.passed


def stated(test: OneSidedTest | None) -> str:
    """The test's clause on a verdict line."""
    return f"test: {test}" if test is not None else "test: none with one seed (no seed spread)"


def both(a: bool | None, b: bool | None) -> bool | None:
    """Three-valued AND (None: undecided): False if either is False, else None if either is None, else True."""
    return False if False in (a, b) else None if None in (a, b) else True


def verdict(name: str, measured: str | None, met: bool | None, seeds: int = 0) -> str:
    """One target's line: not run yet (nothing measured), or met / not met / undecided (``met=None``: the
    criterion needs more seeds) with what was measured on how many seeds (provisional below
    :data:`SEEDS_ASKED`)."""
    if measured is None:
        return f"- {name}: not run yet"
    count = n_seeds(seeds) + (f", provisional: {SEEDS_ASKED} asked" if seeds < SEEDS_ASKED else "")
    state = "undecided" if met is None else "**met**" if met else "not met"
    return f"- {name}: {state} ({measured}; {count})"


def short_of_lift(summary: dict, best: str, decoding: str) -> str:
    """Why a 10-demo lift stayed under +0.15, as measured: the most the SFT start left to gain (``1 - SFT``
    average) and the tasks whose training success in the best run's last quarter stayed under 0.90, each with its
    third quarter's (still rising, or flat)."""
    sft = summary[f"MT10 10 demos {decoding}"].get(best.replace("RL", "SFT"))
    text = f", ceiling over its SFT start +{1 - sft['avg']:.3f}" if sft else ""
    trained = summary.get("MT10 training by task", {}).get(f"hl-mt10-sft10-{best.removeprefix('RL ')}", {})
    low = {t: v for t, v in trained.items() if v["last_quarter"] < 0.90}
    if low:
        cells = ", ".join(
            f"{short_task(t)} {v['last_quarter']:.2f} (third quarter {v['third_quarter']:.2f}"
            + (f"; {v['sim_steps'] / 1e6:.2f}M steps on it)" if v.get("sim_steps") else ")")
            for t, v in low.items()
        )
        text += f"; training success in its last quarter under 0.90 on {cells}"
    return text


def mt10_targets(summary: dict) -> list[str]:
    """MT10: the 10-demo lift and the 50-demo level in each decoding, and hybrid K against the best fixed K."""
    lines = []
    rl = {(d, m): {k: v for k, v in summary[f"MT10 {d} demos {m}"].items() if k.startswith("RL")}
          for d in MT10_DEFAULTS for m in DECODING.values()}  # fmt: skip
    for decoding in DECODING.values():
        lifts = {k: mean_delta(v["delta"]) for k, v in rl[10, decoding].items() if v["delta"]}
        best = max(lifts, key=lifts.__getitem__, default=None)
        measured = best and f"best {best}: {lifts[best]:+.3f}"
        lift_test = one_sided_test(rl[10, decoding][best]["delta"], 0.15, ALPHA) if best else None
        if best and lift_test is not None and not lift_test.passed:
            measured = f"{measured}{short_of_lift(summary, best, decoding)}"
        if best:
            measured = f"{measured}; {stated(lift_test)} (H0: lift ≤ +0.15; the best of {len(lifts)} K)"
        name = f"MT10 from 10 demos, ≥ +0.15 average over SFT ({decoding})"
        n = len(rl[10, decoding][best]["delta"]) if best else 0
        lines.append(verdict(name, measured, bool(best) and decided(lift_test), n))
        level = {k: (float(np.mean(v["avg"])), float(np.mean(v["min"]))) for k, v in rl[50, decoding].items()}
        top = max(level, key=lambda k: level[k][0], default=None)
        measured = top and f"best {top}: average {level[top][0]:.3f}, lowest task {level[top][1]:.3f}"
        level_met: bool | None = False
        if top:
            avg_test = level_test(rl[50, decoding][top]["avg"], 0.95)
            low_test = level_test(rl[50, decoding][top]["min"], 0.85)
            measured = (
                f"{measured}; average {stated(avg_test)} (H0: ≤ 0.95); lowest task {stated(low_test)} (H0: ≤ 0.85)"
            )
            level_met = both(decided(avg_test), decided(low_test))
        n = len(rl[50, decoding][top]["avg"]) if top else 0
        name = f"MT10 from 50 demos, ≥ 0.95 average and every task ≥ 0.85 ({decoding})"
        lines.append(verdict(name, measured, level_met, n))
    k4_s = timed_update("K=4")
    for demos in MT10_DEFAULTS:
        hybrid_s = timed_update(f"hybrid-sft{demos}")
        groups = rl[demos, "greedy"]
        avg = {k.removeprefix("RL "): float(np.mean(v["avg"])) for k, v in groups.items()}
        fixed = {k: v for k, v in avg.items() if k != "hybrid"}
        measured, n = None, 0
        met: bool | None = False
        if "hybrid" in avg and fixed:
            best_k = max(fixed, key=fixed.__getitem__)
            n = min(len(v["avg"]) for v in groups.values())
            spread_ = max(float(np.std(v["avg"])) for v in groups.values())
            paired = delta(groups["RL hybrid"]["vs"][f"RL {best_k}"])
            measured = f"hybrid {avg['hybrid']:.3f}, best fixed {best_k} {fixed[best_k]:.3f}, paired {paired}, "
            measured += f"seed std ≤ {spread_:.3f}" if n > 1 else "no seed spread with one seed"
            faster: bool | None = None
            if hybrid_s is None or k4_s is None:
                measured += f"; this map's update not timed yet ({RECIPE_TIMING.name})"
            else:
                measured += f"; timed update hybrid {hybrid_s:.1f} s, K=4 {k4_s:.1f} s ({RECIPE_TIMING.name})"
                faster = hybrid_s < k4_s
            # non-inferiority: hybrid - best fixed K above minus the largest seed std, by a one-sided test
            tie = one_sided_test(groups["RL hybrid"]["vs"][f"RL {best_k}"], -spread_, ALPHA) if n > 1 else None
            measured += f"; {stated(tie)} (H0: hybrid - {best_k} ≤ -{spread_:.3f})"
            met = both(decided(tie), faster)
        name = f"hybrid K within the best fixed K's seed spread, faster per update than K = 4 ({demos} demos, greedy)"
        lines.append(verdict(name, measured, met, n))
    return lines


def starts_and_lifts(entry: dict, ours: str, gaussian: str) -> str:
    """The starts of a DVLA − BC-Gaussian comparison on the same episodes, and each run's lift over its own start
    (greedy; from a one-task section's summary ``entry``); empty where a start's rows are not recorded."""
    if "SFT" not in entry or "BC anchor" not in entry:
        return ""
    lifts = [f"{name} {delta(pairs)}" for name, group in (("DVLA", ours), ("Gaussian", gaussian))
             if (pairs := entry[group]["delta"][GREEDY])]  # fmt: skip
    return (f"; starts on the same episodes: SFT {entry['SFT'][GREEDY]:.3f}, BC anchor "
            f"{entry['BC anchor'][GREEDY]:.3f}; lift over its own start: {', '.join(lifts)}")  # fmt: skip


def targets(summary: dict) -> list[str]:
    """The issue's targets, each met / not met from the summary's measured rows, or not run yet."""
    lines = mt10_targets(summary)
    pick = summary["Fetch"]["fetchpickandplace"].get("hl-fetchpickandplace-sft50-k2")
    rate = pick and float(np.mean(pick["success"][GREEDY]))
    n = len(pick["success"][GREEDY]) if pick else 0
    pick_test = level_test(pick["success"][GREEDY], 0.90) if pick else None
    measured = pick and f"greedy {rate:.3f}; {stated(pick_test)} (H0: ≤ 0.90)"
    lines.append(verdict("FetchPickAndPlace ≥ 0.90", measured, bool(pick) and decided(pick_test), n))
    for k in (2, 4):
        found = {t: summary["ablation"][f"{t} K={k}"].get("trajectory - final_step") for t in ("push", "pick-place")}
        done = {t: v for t, v in found.items() if v}
        counts = {len(v) for v in done.values()}  # per task where the tasks have different seed counts
        tests = {t: one_sided_test(v, 0.0, ALPHA) for t, v in done.items()}
        measured = ", ".join(f"{t} {delta(v)} ({n_seeds(len(v)) + '; ' if len(counts) > 1 else ''}{tests[t]})"
                             for t, v in done.items()) if len(done) == len(found) else None  # fmt: skip
        met = all(test.passed for test in tests.values())
        if measured:  # why a task fails over several seeds: each seed's paired difference ± its standard error
            measured += "".join(f"; {t} by seed: " + " / ".join(delta([pair]) for pair in done[t])
                                for t, test in tests.items() if not test.passed and len(done[t]) > 1)  # fmt: skip
        n = min(counts, default=0)
        name = f"trajectory > final-step at K = {k} on both tasks (one-sided test each, alpha {ALPHA})"
        lines.append(verdict(name, measured, met, n))
    for task, ours in ONE_TASK_DVLA.items():
        entry = summary["gaussian"][task]
        bc = entry.get(f"DVLA - hl-gauss-bc-{task}")
        bc_test = one_sided_test(bc, 0.0, ALPHA) if bc else None
        measured = bc and f"DVLA - Gaussian {delta(bc)}; {stated(bc_test)} (H0: difference ≤ 0)" + starts_and_lifts(
            entry, ours, f"hl-gauss-bc-{task}"
        )
        name = f"DVLA > the BC-initialised Gaussian on {task}-v3 (one-sided test, alpha {ALPHA})"
        line = verdict(name, measured, bool(bc) and decided(bc_test), len(bc) if bc else 0)
        other = entry.get("other", {})
        cells = [(label, pairs, group) for label, group in OTHER_DVLA.get(task, [])
                 if (pairs := other.get(f"{group} - hl-gauss-bc-{task}"))]  # fmt: skip
        if cells:
            clauses = [f"{label}: DVLA - Gaussian {delta(pairs)}, lift over its SFT start "
                       f"{delta(lift) if (lift := other[group]['delta'][GREEDY]) else '-'} ({n_seeds(len(pairs))})"
                       for label, pairs, group in cells]  # fmt: skip
            line += f"; other DVLA starts: {'; '.join(clauses)}"
        lines.append(line)
    return ["## The issue's targets", "", *lines, ""]


FIGURES: dict[str, tuple[str, ...]] = {  # figure -> its groups
    "headline-mt10-sft10": tuple(f"hl-mt10-sft10-{k}" for k in ("k1", "k2", "hybrid")),
    "headline-mt10-sft50": tuple(f"hl-mt10-sft50-{k}" for k in ("k1", "k2", "hybrid")),
    "headline-fetch": ("hl-fetchpickandplace-sft50-k2", "hl-fetchpush-sft50-k2"),
}
for _task in ("push", "pick-place"):
    FIGURES[f"headline-{_task}"] = tuple(
        f"hl-{_task}-sft10-k{k}-{m}" for k in (2, 4) for m in ("trajectory", "final_step")
    )
for _task, _dvla in GAUSSIAN_DVLA.items():  # the BC-Gaussian only where there is one (the one-task comparisons)
    FIGURES[f"headline-gauss-{_task}"] = (
        _dvla,
        *(group for _, group in OTHER_DVLA.get(_task, [])),
        *([f"hl-gauss-bc-{_task}"] if _task in ONE_TASK_DVLA else []),
        f"hl-gauss-{_task}-dense",
        f"hl-gauss-{_task}-sparse",
    )


def training_success(out: Path) -> dict[str, list[float]]:
    """Each drawn group's training success where its runs began and where they ended: the first and the last point
    of its mean curve over seeds (success of the last :data:`CURVE_WINDOW` finished training episodes, sampled
    decoding as trained) in the committed ``curves/<figure>.json`` of :data:`FIGURES`."""
    found = {}
    for figure in FIGURES:
        path = out / "curves" / f"{figure}.json"
        if path.exists():
            saved = json.loads(path.read_text())
            if saved["window"] != CURVE_WINDOW:
                raise ValueError(f"{path} holds curves over {saved['window']} episodes, not {CURVE_WINDOW}: redraw "
                                 "it with python benchmarks/report_headline.py")  # fmt: skip
            found.update({group: [curve["mean"][0], curve["mean"][-1]] for group, curve in saved["groups"].items()})
    return found


def headline_page(out: Path, update: bool = False, test_pool: Path | None = None) -> tuple[str, dict]:
    """The text of ``headline.md`` and its summary from the committed records and figures; ``update``: first store
    what only the logs hold in the records and redraw the curves (nothing is written without it).

    ``test_pool``: the figures of the models' single test-pool evaluations there (:func:`on_test_pool`), the
    result; None: the records' own validation-pool figures, where choices were made (the history page)."""
    groups = load_groups(out)
    recorded = [r for g in groups if g.startswith("hl-") for r in groups[g]]  # the headline runs' records
    if update:
        store_log_facts(out, recorded)
    other = [group for cells in OTHER_DVLA.values() for _, group in cells]
    on_page = [g for g in groups if g.startswith("hl-") or g in other]
    with_sft_rows([r for g in on_page for r in groups[g]], out)
    figures = {figure: runs for figure, names in FIGURES.items() if (runs := figure_runs(groups, names))}
    trained_groups = set(groups)
    start_rate: StartRate = published_start
    if test_pool is not None:
        groups = on_test_pool({g: groups[g] for g in on_page}, test_pool)
        start_rate = tested_start(test_pool)
    if update:
        for figure, runs in figures.items():
            draw_figure(out, figure, runs, title=figure, window=CURVE_WINDOW, axes=("env_steps", "t"))
    trained = training_success(out)
    summary: dict = {}
    sections = ["## MT10 (success, 50 evaluation episodes per task)", ""]
    for demos in MT10_DEFAULTS:
        for mode in MODES:
            sections += mt10_section(groups, demos, mode, summary, start_rate)
    sections += mt10_training_section(groups, summary.setdefault("MT10 training by task", {}))
    sections += ["## Fetch (200 evaluation episodes; target: FetchPickAndPlace ≥ 0.90)", ""]
    sections += fetch_section(groups, summary.setdefault("Fetch", {}), trained)
    sections += [f"## Trajectory vs final-step ({ABLATION_UPDATES} updates, 200 evaluation episodes; target: "
                 "trajectory ≥ final-step at K = 2 and > at K = 4 on both tasks)", ""]  # fmt: skip
    sections += ablation_section(groups, summary.setdefault("ablation", {}), trained)
    sections += ["## DVLA vs Gaussian PPO at equal simulator steps (target: DVLA ≥ the BC-initialised Gaussian)", "",
                 "On reach-v3 and push-v3 the DVLA row starts from the defaults SFT zip of the BC anchor's demos, "
                 "which standardises observations with their statistics as the anchor does. The other DVLA starts "
                 "are other SFT zips of the same demos: issue 16's, which feed the denoiser raw observations "
                 "(benchmarks/results/gradient_agreement.md measures what that does to the policy gradient), and "
                 "on push-v3 one with the ordinal output head (benchmarks/sft_sweep.py).",
                 ""]  # fmt: skip
    sections += gaussian_section(groups, summary.setdefault("gaussian", {}), trained)
    sections += ["## Efficiency by K (timed per K on idle cores: benchmarks/results/efficiency.md)", ""]
    sections += [*efficiency_section(groups, summary.setdefault("efficiency", {})), ""]
    sections += [f"## Learning curves (rolling training success over {CURVE_WINDOW} episodes)", ""]
    for figure in figures:
        sections += [
            f"![{n}]({'' if test_pool else '../'}curves/{n}.png)"  # the history page is a folder down
            for n in (figure, f"{figure}-wall")
            if (out / "curves" / f"{n}.png").exists()
        ]
    missing = [g.name for g in headline_groups() if g.name not in trained_groups]
    sections += (
        ["", f"Groups without a finished run yet ({len(missing)}): " + ", ".join(missing) + "."] if missing else []
    )
    untested = [g for g in on_page if g in trained_groups and g not in groups]
    sections += (
        ["", f"Recorded groups without a test-pool evaluation ({len(untested)}: not evaluated there yet, or their "
         "models were not committed; their figures stay on the validation page): " + ", ".join(untested) + "."]
        if untested else []
    )  # fmt: skip
    title = "# Headline results (benchmarks/rl_results.py --only headline; report: benchmarks/report_headline.py)"
    intro = [__doc__.split("\n\n")[1].replace("\n", " "), "", POOL_NOTE[test_pool is not None], "", WALL_NOTE, "",
             compute_line(recorded), ""]  # fmt: skip
    return "\n".join([title, "", *intro, *targets(summary), *sections, ""]), summary


POOL_NOTE = {
    True: "**Test pool.** Every figure here is a model's single evaluation on the test seed pool (variations "
    "`[2000000, 2001000)`, ledger-enforced: `benchmarks/test_pool.py`), and every SFT or BC start's row is the "
    "same episodes of its own single test-pool evaluation. No choice was made on these episodes. The records' "
    "validation-pool figures, on which the runs' settings were chosen, are history: "
    "[headline_validation.md](history/headline_validation.md).",
    False: "**History: the validation pool.** These are the records' own figures, on the pool then called `eval` "
    "(variations `[1000000, 1001000)`), where settings were chosen (select-k, continuation rounds, recipes). "
    "The result is the test-pool page, [headline.md](../headline.md).",
}


def write_headline_report(out: Path = RL_RESULTS, test_pool: Path = TEST_POOL) -> None:
    """The test-pool page ``headline.md`` and the validation-pool history ``history/headline_validation.md``."""
    history = out / "history"
    history.mkdir(exist_ok=True)
    validation = headline_page(out, update=True)
    write_page(history / "headline_validation.md", *validation, history / "summary_headline_validation.json")
    write_page(out / "headline.md", *headline_page(out, test_pool=test_pool), out / "summary_headline.json")


if __name__ == "__main__":
    write_headline_report()
