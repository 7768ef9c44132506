"""Every generated results page rebuilds, byte for byte, from the committed records by its own script's code.

A page that a script writes from records must not drift from them: a record lost, edited by hand or committed
without its page shows up here.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
RESULTS = BENCHMARKS / "results"
EPISODES = 50  # the SFT scripts' evaluation episodes per task (their --episodes default, used for every page)


@pytest.fixture(scope="module", autouse=True)
def benchmarks_on_path():
    sys.path.insert(0, str(BENCHMARKS))
    yield
    sys.path.remove(str(BENCHMARKS))


def cells(folder: Path) -> list[dict]:
    return json.loads((folder / "cells.json").read_text())


@pytest.mark.parametrize("folder", ["sft_sweep", "sft_fetch", "sft_dart", "sft_dart_fetch"])
def test_sft_sweep_pages_rebuild(folder):
    from sft_sweep import page

    assert page(cells(RESULTS / folder), EPISODES) == (RESULTS / folder / "results.md").read_text()


@pytest.mark.parametrize(
    ("demos", "store"), [(10, "10demos"), (50, "50demos"), (10, "10demos-dart10"), (50, "50demos-dart10")]
)
def test_mt10_sft_pages_rebuild(demos, store):
    from mt10_sft import page

    folder = RESULTS / "mt10_sft" / store
    assert page(cells(folder), demos, EPISODES) == (folder / "results.md").read_text()


def test_rl_scale_page_rebuilds():
    from report_scale import scale_page

    out = RESULTS / "rl"
    text, summary = scale_page(out)  # reads the committed records only, writes nothing
    assert text == (out / "scale.md").read_text()
    assert json.dumps(summary, indent=1) == (out / "summary_scale.json").read_text()


def test_rl_results_page_rebuilds():
    from report_rl import results_page

    out = RESULTS / "rl"
    text, summary = results_page(out)  # reads the committed records only, writes nothing
    assert text == (out / "results.md").read_text()
    assert json.dumps(summary, indent=1) == (out / "summary.json").read_text()


def test_every_published_sft_zip_is_committed():
    """Each model on the SFT defaults page is in the repository (RL starts from these zips)."""
    defaults = RESULTS / "sft" / "defaults"
    names = [entry["name"] for entry in json.loads((defaults / "summary.json").read_text())]
    assert names, "no published SFT models"
    assert [n for n in names if not (defaults / f"{n}.zip").is_file()] == []


@pytest.mark.parametrize(
    ("script", "record"),
    [("throughput", "throughput"), ("efficiency", "efficiency"), ("rollout_throughput", "rollout_throughput"),
     ("sampler_bias", "sampler_bias")],
)  # fmt: skip
def test_benchmark_pages_rebuild(script, record):
    """Each benchmark's markdown page is its ``markdown()`` of the committed JSON record."""
    import importlib

    markdown = importlib.import_module(script).markdown
    data = json.loads((RESULTS / f"{record}.json").read_text())
    assert markdown(data) == (RESULTS / f"{record}.md").read_text()


def test_sft_defaults_page_rebuilds():
    from sft_results import page

    defaults = RESULTS / "sft" / "defaults"
    assert page(json.loads((defaults / "summary.json").read_text()), EPISODES) == (defaults / "results.md").read_text()


def test_a_figure_keeps_the_committed_curve_of_a_group_whose_logs_are_gone(tmp_path):
    """``draw_figure``: groups with monitor files are drawn from them, the others from the figure's committed
    points, so a new run's curve joins a figure whose older runs' logs were never committed."""
    from report_tables import draw_figure

    header = '#{"t_start": 0.0, "env_id": "x"}\nr,l,t,is_success,inner_steps\n'
    for name in ("old", "new"):
        (tmp_path / "logs" / name).mkdir(parents=True)
        rows = "\n".join(f"{i % 2},8,{i}.0,{bool(i % (3 if name == 'old' else 2))},8" for i in range(40))
        (tmp_path / "logs" / name / "0.monitor.csv").write_text(header + rows)
    specs = [f"{name}={tmp_path}/logs/{name}" for name in ("old", "new")]
    draw_figure(tmp_path, "fig", specs, window=10, title="fig")
    both = json.loads((tmp_path / "curves" / "fig.json").read_text())["groups"]
    (tmp_path / "logs" / "old" / "0.monitor.csv").unlink()  # the old run's logs are gone
    (tmp_path / "logs" / "new" / "0.monitor.csv").write_text(header + "1,8,1.0,True,8\n" * 40)  # the new one changed
    draw_figure(tmp_path, "fig", specs, window=10, title="fig")
    again = json.loads((tmp_path / "curves" / "fig.json").read_text())["groups"]
    assert again["old"] == both["old"]  # kept from the committed points
    assert again["new"] != both["new"] and again["new"]["mean"][-1] == 1.0  # redrawn from its logs
    (tmp_path / "logs" / "new" / "0.monitor.csv").unlink()
    draw_figure(tmp_path, "fig", [*specs, f"none={tmp_path}/logs/none"], window=10, title="fig")
    assert set(json.loads((tmp_path / "curves" / "fig.json").read_text())["groups"]) == {"old", "new"}
