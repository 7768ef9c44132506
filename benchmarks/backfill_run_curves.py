"""Per-run curve files for the headline runs recorded before runs kept their own curves (one-off, 2026-12-21).

The figures of ``report_headline.py`` average per-run curves (``report_tables.run_curve_file``), so that a new seed
joins a group whose older seeds' ``logs/`` are gone (``logs/`` is not committed; this checkout lost the logs of
the 19 headline runs recorded before). This script writes those 19 runs' files from the figure points committed at
:data:`DRAWN`, marking each window's entry with its ``"source"``:

- a group drawn from one run: that run's curve is the group's mean (its std is 0), on the figure's own grid;
- ``hl-mt10-sft10-k1`` and ``-k2`` (two seeds): at each point of the two-seed grid the two runs' values are
  exactly ``mean − std`` and ``mean + std`` (std with ``ddof=0``); which one is seed 0's is read from seed 0's own
  curve at commit :data:`SEED0` (before seed 1 landed), interpolated onto that grid: the nearer one. Both runs'
  files hold the two-seed grid, so their mean and std reproduce the committed figure; the largest distance from
  seed 0's interpolated curve to its assigned value is printed and kept in the file (``seed0_gap``). An average
  over more seeds needs each point's sum and sum of squares only, which the assignment does not change.

A group any of whose runs already has a file is skipped, so a re-run writes only what is missing (a group that has
since gained a seed drawn from its logs is left as it is).

    python benchmarks/backfill_run_curves.py    # writes benchmarks/results/rl/curves/by_run/<run>.json
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
from common import RL_RESULTS, ROOT  # benchmarks/common.py
from report_headline import FIGURES  # benchmarks/report_headline.py
from report_tables import CURVE_WINDOW, load_groups, run_curve_file  # benchmarks/report_tables.py

from sb3_dvla.curves import rounded_curve

SEED0 = "90b212b"  #: the commit whose hl-mt10-sft10 figures hold the k1 and k2 groups' seed 0 alone
DRAWN = "9f12a8f"  #: the last commit whose figures were drawn from the runs' logs (every group of the 19 runs)
AXES = {"env_steps": "", "t": "-wall"}  #: x -> the figure name's suffix


def committed(figure: str, rev: str = DRAWN) -> dict:
    """A figure's committed group points at ``rev``; empty where the figure did not exist there."""
    path = (RL_RESULTS / "curves" / f"{figure}.json").relative_to(ROOT)
    text = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True, text=True)
    return dict(json.loads(text.stdout)["groups"]) if text.returncode == 0 else {}


def main() -> None:
    groups = load_groups(RL_RESULTS)
    files: dict[str, dict] = {}
    for figure, names in FIGURES.items():
        for x, suffix in AXES.items():
            points = committed(figure + suffix)  # empty for a figure first drawn after DRAWN
            for group in names:
                runs = [r["run"]["name"] for r in groups.get(group, [])]
                if group not in points or any(run_curve_file(RL_RESULTS, r).exists() for r in runs):
                    continue
                p = points[group]
                if p["n_runs"] != len(runs):
                    raise ValueError(f"{figure}{suffix}: {group} drawn from {p['n_runs']} runs, {len(runs)} recorded")
                if len(runs) == 1:
                    source = f"the group's points in {figure} (one run)"
                    entry = files.setdefault(runs[0], {}).setdefault(str(CURVE_WINDOW), {"source": source})
                    entry[x] = rounded_curve(x, p[x], p["mean"])
                    continue
                first = committed(figure + suffix, SEED0)[group]
                if first["n_runs"] != 1 or len(runs) != 2:
                    raise ValueError(f"{group}: expected one run at {SEED0} and two now")
                s0 = np.interp(p[x], first[x], first["mean"])  # seed 0 on the two-seed grid
                low, high = np.asarray(p["mean"]) - p["std"], np.asarray(p["mean"]) + p["std"]
                zero_low = np.abs(s0 - low) <= np.abs(s0 - high)
                seeds = (np.where(zero_low, low, high), np.where(zero_low, high, low))
                gap = round(float(np.max(np.abs(seeds[0] - s0))), 5)
                print(f"{group} {x}: seed 0's values at most {gap} from its own curve interpolated")
                source = (
                    f"the two-seed points (mean ± std) of {figure}, each point's pair assigned by seed 0's own "
                    f"points at {SEED0}"
                )
                for i, (run, curve) in enumerate(zip(runs, seeds, strict=True)):
                    entry = files.setdefault(run, {}).setdefault(str(CURVE_WINDOW), {"source": source})
                    entry[x] = rounded_curve(x, p[x], curve)
                    if i == 0:
                        entry.setdefault("seed0_gap", {})[x] = gap
    for run, entry in files.items():
        path = run_curve_file(RL_RESULTS, run)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(entry, separators=(",", ":")))
        print(f"{path.relative_to(ROOT)}: {entry[str(CURVE_WINDOW)]['source']}")


if __name__ == "__main__":
    main()
