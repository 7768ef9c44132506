"""Paths shared by the benchmark scripts (run from anywhere: ``python benchmarks/<script>.py``)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  #: the repository
RESULTS = ROOT / "benchmarks" / "results"
RL_RESULTS = RESULTS / "rl"  #: rl_results.py's records, logs, curves and reports
SFT_RESULTS = RESULTS / "sft"  #: the committed SFT zips and their evaluations
