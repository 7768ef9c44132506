"""Every notebook runs top to bottom (with a tiny budget) against the installed package."""

from __future__ import annotations

import ast
import configparser
import importlib.metadata
import json
import re
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import torch as th

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    matplotlib.use("Agg")
    monkeypatch.setenv("SB3_DVLA_NB_TIMESTEPS", "256")
    monkeypatch.setenv("SB3_DVLA_NB_EVAL_EVERY", "128")
    monkeypatch.setenv("SB3_DVLA_NB_SEEDS", "0")
    monkeypatch.setenv("SB3_DVLA_NB_FAST", "1")
    monkeypatch.chdir(tmp_path)  # figures land here, not in the repository
    cells = json.loads(path.read_text())["cells"]
    namespace: dict = {}
    threads = th.get_num_threads()  # a notebook may set its own; later tests in this process must not inherit it
    try:
        for cell in cells:
            if cell["cell_type"] == "code":
                exec(compile("".join(cell["source"]), f"{path.name}", "exec"), namespace)
    finally:
        th.set_num_threads(threads)
    assert any(tmp_path.rglob("*.png")), "the notebook should save its figure"
    if "trace" in namespace:  # 01: a whole pipeline; the path picture and the before/after figure exist
        assert {"denoising_path.png", "before_after.png", "learning_curve.png"} <= {
            p.name for p in tmp_path.rglob("*.png")
        }
        assert namespace["model"].num_timesteps >= 32
    if "results" in namespace:  # 02: per (K, objective) and seed, a curve from 0 to the budget and the run's log
        assert set(namespace["results"]) == {(k, m) for k in (2, 4) for m in ("trajectory", "final_step")}
        for runs in namespace["results"].values():
            points, stats = runs[0]
            assert points[0, 0] == 0 and points[-1, 0] >= 256 and "time/total_timesteps" in stats
        assert {"ablation_committed.png", "ablation_live.png"} <= {p.name for p in tmp_path.rglob("*.png")}
        # the committed headline cells: one row per recorded objective, its mean greedy success over the seeds
        cells = json.loads((path.parents[1] / "benchmarks/results/rl/summary_headline.json").read_text())["ablation"]
        recorded = {
            (t, k, m): np.mean(runs["success"]["deterministic"])
            for t in ("push", "pick-place")
            for k in (2, 4)
            for m in ("trajectory", "final_step")
            if (runs := cells[f"{t} K={k}"].get(f"hl-{t}-sft10-k{k}-{m}"))
        }
        shown = {(r["task"], r["K"], r["objective"]): r["greedy_success"] for r in namespace["table"] if r["seeds"]}
        assert recorded and {key: shown[key] for key in recorded} == recorded


def _declared_distributions() -> set[str]:
    """The distributions ``setup.cfg`` installs (``install_requires``), names normalised as in PEP 503."""
    config = configparser.ConfigParser()
    config.read(Path(__file__).resolve().parents[1] / "setup.cfg")
    lines = config["options"]["install_requires"].split("\n")
    return {_normalise(re.split(r"[\[<>=!~; ]", line.strip(), maxsplit=1)[0]) for line in lines if line.strip()}


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebooks_import_only_what_the_package_installs(path):
    """A clean install (``.ci/run``) has no IPython or Jupyter: a notebook that imports a module no declared
    dependency provides runs here, where they happen to be installed, and fails there."""
    declared = _declared_distributions()
    providers = importlib.metadata.packages_distributions()  # top-level module -> distributions that ship it
    imported = set()
    for cell in json.loads(path.read_text())["cells"]:
        if cell["cell_type"] == "code":
            for node in ast.walk(ast.parse("".join(cell["source"]))):
                if isinstance(node, ast.Import):
                    imported |= {alias.name.split(".")[0] for alias in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    imported.add(node.module.split(".")[0])
    undeclared = {
        module
        for module in imported - set(sys.stdlib_module_names) - {"sb3_dvla"}
        if not declared & {_normalise(d) for d in providers.get(module, [])}
    }
    assert imported and not undeclared, f"{path.name} imports {sorted(undeclared)}: add them to setup.cfg or drop them"
