"""The page of the BC-Gaussian re-tuning runs (``experiments.BC_TUNE``): ``results/bc_tune/results.md``.

Each group is ``zoo_configs/ppo_gaussian_bc.yml`` from the push-v3 10-demo BC anchor with one change, 192 updates
of 512 decisions (``-n 98304``, about 0.79M simulator steps), evaluated on 200 episodes (greedy and sampled). The
anchor's rows on the same episodes come from ``benchmarks/sft_pairs.py`` (``results/rl/sft_pairs``), so each
run's greedy success is paired with the anchor's (``paired_difference``). From the git-ignored logs each record
keeps (``tune_facts``): its training success in the four quarters of its simulator steps, how many of its
updates ``target_kl`` stopped early (SB3's "Early stopping at step {epoch}" lines) and the approx KL of every
tenth update (SB3's log interval). A recipe passes when its greedy success is not below the anchor's by more than
one paired standard error and its training success never falls below its first quarter's by more than 0.05.
These groups ran the unclipped policy (``clip_mean=None``): at the full budget lr 1e-5 alone drifted after about
250 updates (``benchmarks/probes/bc_saturation.py``, ``saturation.json``), so the YAML also clips the mean (5).

    python benchmarks/rl_results.py --only bctune --seeds 0 --workers 1 --out benchmarks/results/bc_tune
    python benchmarks/report_bc_tune.py          # the page again from the records (and logs, where on disk)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from common import ROOT  # benchmarks/common.py
from experiments import BC_TUNE  # benchmarks/experiments.py
from report_tables import (  # benchmarks/report_tables.py
    draw_figure,
    figure_runs,
    job_log_lines,
    load_groups,
    logged_values,
    run_episodes,
    train_success_by_span,
    updates,
    write_page,
)
from sft_pairs import PAIRS, sft_rows_for  # benchmarks/sft_pairs.py

from sb3_dvla.evaluation import EvalRow, paired_difference

BC_TUNE_OUT = ROOT / "benchmarks" / "results" / "bc_tune"
GROUPS = tuple(f"bct-push-{label}" for label, _params in BC_TUNE)
EARLY_STOP = "Early stopping at step"


def tune_facts(out: Path, record: dict) -> dict | None:
    """What only a run's logs hold: training success by quarter, early stops, logged approx KL; None without
    logs."""
    episodes = run_episodes(out, record)
    if episodes is None:
        return None
    lines = job_log_lines(out, record)
    logged = logged_values(lines, ("approx_kl", "std"))
    return dict(
        train_success_by_quarter=train_success_by_span(episodes),
        train_episodes=len(episodes),
        early_stops=sum(line.startswith(EARLY_STOP) for line in lines),
        updates=int(updates(record)),
        approx_kl_logged=[round(v, 5) for v in logged.get("approx_kl", [])],
        std_last=logged["std"][-1] if logged.get("std") else None,
    )


def passes(greedy: tuple[float, float], quarters: list[float | None]) -> bool:
    """The page's test of a recipe: greedy success within one paired standard error of the anchor's (or above)
    and training success never more than 0.05 below its first quarter's."""
    held = [q for q in quarters if q is not None]
    return greedy[0] >= -greedy[1] and bool(held) and min(held) >= held[0] - 0.05


def bc_tune_page(out: Path = BC_TUNE_OUT, update: bool = False, pairs: Path = PAIRS) -> tuple[str, dict]:
    """The text of ``results.md`` and its summary from the committed records and the anchor's rows in ``pairs``
    (``benchmarks/sft_pairs.py``); ``update``: first store the log facts in the records, evaluate the anchor where
    ``pairs`` lacks its rows and redraw the curve (nothing is written without it)."""
    groups = load_groups(out)
    params = dict(BC_TUNE)
    lines = [
        "| group | -params over the YAML | anchor greedy | greedy (Δ paired ± SE) | sampled | training success "
        "by quarter | early-stopped updates | median logged approx KL | std at the end | passes |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary: dict = {}
    for group in GROUPS:
        for record in groups.get(group, []):
            if update and "tune_facts" not in record and (facts := tune_facts(out, record)):
                record["tune_facts"] = facts
                (out / "runs" / f"{record['run']['name']}.json").write_text(json.dumps(record, indent=1))
            facts = record.get("tune_facts")
            rows = {r["mode"]: EvalRow(**r) for r in record["rows"]}
            found = sft_rows_for(ROOT / record["run"]["bc"], [rows["deterministic"]], pairs, evaluate=update)
            if facts is None or not found:
                continue
            anchor = found[0]
            greedy = paired_difference(anchor, rows["deterministic"])
            quarters = facts["train_success_by_quarter"]
            kl = float(np.median(facts["approx_kl_logged"])) if facts["approx_kl_logged"] else float("nan")
            ok = passes(greedy, quarters)
            over = ", ".join(f"{k} {v}" for k, v in params[group.removeprefix("bct-push-")].items()) or "none"
            cells = [
                f"{record['run']['name']}",
                over,
                f"{anchor.success_rate:.3f}",
                f"{rows['deterministic'].success_rate:.3f} ({greedy[0]:+.3f} ± {greedy[1]:.3f})",
                f"{rows['stochastic'].success_rate:.3f}",
                " → ".join("n/a" if q is None else f"{q:.2f}" for q in quarters),
                f"{facts['early_stops']} of {facts['updates']}",
                f"{kl:.3g}",
                f"{facts['std_last']:.3f}" if facts["std_last"] is not None else "n/a",
                "yes" if ok else "no",
            ]
            lines.append("| " + " | ".join(cells) + " |")
            summary[record["run"]["name"]] = dict(
                greedy=rows["deterministic"].success_rate, sampled=rows["stochastic"].success_rate,
                anchor_greedy=anchor.success_rate, greedy_vs_anchor=list(greedy), train_success_by_quarter=quarters,
                early_stops=facts["early_stops"], updates=facts["updates"], median_logged_approx_kl=kl, passes=ok,
            )  # fmt: skip
    runs = figure_runs(groups, GROUPS)
    if update and runs:
        draw_figure(out, "bc-tune", runs, title="BC-Gaussian on push-v3 from its anchor", window=200)
    figure = ["", "![training success](curves/bc-tune.png)"] if (out / "curves" / "bc-tune.png").exists() else []
    title = "# BC-Gaussian recipe re-tuning (rl_results.py --only bctune; report: benchmarks/report_bc_tune.py)"
    intro = __doc__.split("\n\n")[1].replace("\n", " ")
    return "\n".join([title, "", intro, "", *lines, *figure, ""]), summary


def write_bc_tune_report(out: Path = BC_TUNE_OUT) -> None:
    write_page(out / "results.md", *bc_tune_page(out, update=True), out / "summary.json")


if __name__ == "__main__":
    write_bc_tune_report()
