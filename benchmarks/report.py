"""The one reporter: every generated results page, rebuilt from the committed records.

Each :data:`PAGES` entry names the files it writes (a page and, for the RL pages, the JSON summary the docs
quote) and the function that makes their text from committed records only: no run, no evaluation, no log. The
runners call the same functions after their runs (``rl_results.py`` also stores what only the logs hold and redraws
the curves first); this script rebuilds the text, and ``tests/test_results_pages.py`` checks that every committed
page is what it builds, byte for byte.

    python benchmarks/report.py            # write every page
    python benchmarks/report.py --check    # exit 1 and name the pages that differ from their records
    python benchmarks/report.py --list     # each page, its files and the runner that makes its records
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from common import RESULTS, RL_RESULTS  # benchmarks/common.py

#: the SFT scripts' evaluation episodes per task (their ``--episodes`` default), which their pages state
EPISODES = 50


@dataclass(frozen=True)
class Page:
    """A generated page: ``files`` (relative to ``benchmarks/results``) and ``build``, which returns their texts in
    that order; ``runner``: the script whose records it reads."""

    name: str
    files: tuple[str, ...]
    build: Callable[[], tuple[str, ...]]
    runner: str


def _summary(summary: dict) -> str:
    return json.dumps(summary, indent=1)


def _cells(folder: Path) -> list[dict]:
    return list(json.loads((folder / "cells.json").read_text()))


def _sft_sweep(store: str) -> Page:
    def build() -> tuple[str, ...]:
        from sft_sweep import page

        return (page(_cells(RESULTS / store), EPISODES),)

    return Page(f"sft sweep {store}", (f"{store}/results.md",), build, "sft_sweep.py")


def _mt10_sft(demos: int, store: str, benchmark: str = "MT10") -> Page:
    folder = f"{benchmark.lower()}_sft"

    def build() -> tuple[str, ...]:
        from mt10_sft import page

        return (page(_cells(RESULTS / folder / store), demos, EPISODES, benchmark),)

    return Page(f"{benchmark} SFT {store}", (f"{folder}/{store}/results.md",), build, "mt10_sft.py")


def _sft_defaults() -> tuple[str, ...]:
    from sft_results import page

    summary = json.loads((RESULTS / "sft" / "defaults" / "summary.json").read_text())
    return (page(summary, EPISODES),)


def _rl_results() -> tuple[str, ...]:
    from report_rl import results_page

    text, summary = results_page(RL_RESULTS)
    return text, _summary(summary)


def _rl_scale() -> tuple[str, ...]:
    from report_scale import scale_page

    text, summary = scale_page(RL_RESULTS)
    return text, _summary(summary)


def _headline() -> tuple[str, ...]:
    from report_headline import TEST_POOL, headline_page

    text, summary = headline_page(RL_RESULTS, test_pool=TEST_POOL)
    history, history_summary = headline_page(RL_RESULTS)
    return text, _summary(summary), history, _summary(history_summary)


def _mt50() -> tuple[str, ...]:
    from report_mt50 import mt50_page

    return (mt50_page(RL_RESULTS),)


def _pixels() -> tuple[str, ...]:
    from report_pixels import pixels_page

    return (pixels_page(RL_RESULTS),)


def _bc_tune() -> tuple[str, ...]:
    from report_bc_tune import BC_TUNE_OUT, bc_tune_page

    text, summary = bc_tune_page(BC_TUNE_OUT)
    return text, _summary(summary)


def _test_pool() -> tuple[str, ...]:
    from report_test_pool import page, planned_runs, rows_of

    return (page(rows_of(), planned_runs()),)


def _markdown(script: str, record: str) -> Page:
    """A benchmark or probe page that is its script's ``markdown()`` of its JSON record."""

    def build() -> tuple[str, ...]:
        import importlib

        return (importlib.import_module(script).markdown(json.loads((RESULTS / f"{record}.json").read_text())),)

    return Page(record, (f"{record}.md",), build, f"{script}.py")


HEADLINE_FILES = ("rl/headline.md", "rl/summary_headline.json", "rl/history/headline_validation.md",
                  "rl/history/summary_headline_validation.json")  # fmt: skip
PAGES: tuple[Page, ...] = (
    *(_sft_sweep(store) for store in ("sft_sweep", "sft_fetch", "sft_dart", "sft_dart_fetch")),
    *(_mt10_sft(d, s) for d, s in ((10, "10demos"), (50, "50demos"), (10, "10demos-dart10"), (50, "50demos-dart10"))),
    _mt10_sft(50, "50demos", "MT50"),
    Page("SFT defaults", ("sft/defaults/results.md",), _sft_defaults, "sft_results.py"),
    Page("RL results", ("rl/results.md", "rl/summary.json"), _rl_results, "rl_results.py"),
    Page("RL at paper scale", ("rl/scale.md", "rl/summary_scale.json"), _rl_scale, "rl_results.py --only scale"),
    Page(
        "headline (test pool) and its validation-pool history",
        HEADLINE_FILES,
        _headline,
        "rl_results.py --only headline, test_pool.py",
    ),
    Page("MT50 RL from the joint SFT", ("rl/mt50.md",), _mt50, "rl_results.py --only mt50"),
    Page("RL from pixels + instruction", ("rl/pixels.md",), _pixels, "rl_results.py --only px"),
    Page("BC-Gaussian re-tuning", ("bc_tune/results.md", "bc_tune/summary.json"), _bc_tune, "rl_results.py"),
    Page("published figures against the test pool", ("test_pool/results.md",), _test_pool, "test_pool.py"),
    *(
        _markdown(script, record)
        for script, record in (
            ("throughput", "throughput"),
            ("efficiency", "efficiency"),
            ("efficiency", "efficiency_recipe"),
            ("rollout_throughput", "rollout_throughput"),
            ("sft_budget", "sft_budget"),
            ("whole_run", "whole_run"),
            ("export_parity", "export_parity"),
            ("export_latency", "export_latency"),
            ("expert_success", "expert_success"),
            ("envpool_throughput", "envpool_throughput"),
            ("envpool_verify", "envpool_verify"),
            ("ray_throughput", "ray_throughput"),
            ("sweep", "sweep"),
            ("render_cost", "render_cost"),
            ("pixel_cost", "pixel_cost"),
            ("pixel_language", "pixel_language"),
            ("pixel_language", "pixel_language_wordllama"),
            ("pixel_language", "pixel_language_10demos_wordllama_phrasings"),
            ("sampler_bias", "sampler_bias"),  # probes/
            ("exploration_spread", "exploration_spread"),  # probes/
            ("gradient_agreement", "gradient_agreement"),  # probes/
            ("goal_ambiguity", "goal_ambiguity"),  # probes/
        )
    ),
)


def stale(page: Page) -> list[str]:
    """The files of ``page`` whose committed text is not what it builds."""
    texts = page.build()
    return [f for f, text in zip(page.files, texts, strict=True) if (RESULTS / f).read_text() != text]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    parser.add_argument("--list", action="store_true", help="list the pages")
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent / "probes"))  # the probes' pages
    if args.list:
        for page in PAGES:
            print(f"{page.name}: {', '.join(page.files)} (records: {page.runner})")
        return
    if args.check:
        differ = [f for page in PAGES for f in stale(page)]
        print("\n".join(f"differs from its records: {f}" for f in differ) or f"all {len(PAGES)} pages rebuild")
        raise SystemExit(1 if differ else 0)
    for page in PAGES:
        for file, text in zip(page.files, page.build(), strict=True):
            (RESULTS / file).parent.mkdir(parents=True, exist_ok=True)
            (RESULTS / file).write_text(text)
        print(f"wrote {', '.join(page.files)}")


if __name__ == "__main__":
    main()
