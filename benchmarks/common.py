"""Paths shared by the benchmark scripts (run from anywhere: ``python benchmarks/<script>.py``)."""

from __future__ import annotations

import json
import platform
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  #: the repository
RESULTS = ROOT / "benchmarks" / "results"
RL_RESULTS = RESULTS / "rl"  #: rl_results.py's records, logs, curves and reports
#: ``sb3_dvla.callbacks.resume.CHECKPOINT_FILE``, not imported: that loads torch and SB3 into every script that
#: needs only paths (``inflight.py``: 0.14 s -> 2.9 s); ``tests/test_inflight.py`` keeps the two equal
CHECKPOINT_FILE = "checkpoint.pt"
SFT_RESULTS = RESULTS / "sft"  #: the committed SFT zips and their evaluations


def checkpoint_folder(log_dir: Path) -> Path:
    """Where a resumable run keeps ``checkpoint.pt`` and its start log (``sb3-dvla train --checkpoint``): inside its
    log folder ``logs/<run>/``, beside rl-zoo's ``ppo/``."""
    return log_dir / "checkpoint"


def checkpoint_file(log_dir: Path) -> Path:
    """A resumable run's checkpoint: ``checkpoint_folder(log_dir) / CHECKPOINT_FILE``."""
    return checkpoint_folder(log_dir) / CHECKPOINT_FILE


def machine() -> dict[str, str]:
    """What a record needs to say about where it ran: SFT is bit-reproducible given seed, data and code on one
    machine, but torch's CPU kernels dispatch on the instruction set (AVX2 / AVX512), so another CPU can give
    another model."""
    import torch as th

    return dict(torch=th.__version__, cpu=th.backends.cpu.get_cpu_capability(), processor=platform.processor(),
                platform=platform.platform())  # fmt: skip


def publish(name: str, record: dict, page: Callable[[dict], str]) -> None:
    """A benchmark's output: ``record`` as ``results/<name>.json``, ``page(record)`` as ``results/<name>.md``
    (``tests/test_results_pages.py`` rebuilds the page from the JSON), the page printed."""
    (RESULTS / f"{name}.json").write_text(json.dumps(record, indent=1))
    text = page(record)
    (RESULTS / f"{name}.md").write_text(text)
    print(text)
