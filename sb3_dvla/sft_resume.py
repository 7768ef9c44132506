"""Resuming an interrupted :func:`sb3_dvla.sft.train_sft` run where it stopped, exactly.

At every checkpoint, ``<out>.checkpoints/resume.pt`` (written atomically) holds all that the next epoch depends on:
the epochs done, the policy's weights (standardisation statistics included), the AdamW state, both random streams
(the run's numpy ``Generator`` and torch's global one), the history rows, the early-stopping record (best score,
epoch and weights), the weight-average window and the seconds trained. Started again with the same datasets, init
and settings (:func:`run_key`), ``train_sft`` loads it and trains from the next epoch on: the epochs that follow
are those the uninterrupted run trains (``tests/test_sft_eval.py``: equal weights and history). A file of another
run is refused, saying what to do. The file is removed when the run ends.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_dvla.checkpoints import atomic_write_bytes

RESUME_FILE = "resume.pt"
#: settings that change nothing a run computes (how it reports), left out of :func:`run_key`
UNKEYED = ("progress_bar", "report_every", "checkpoint_every", "keep_checkpoints", "max_minutes")


def run_key(datasets: Sequence[str], config: Any, init: str | Path | None) -> dict[str, Any]:
    """What must match for a resume file to continue a run: datasets, init and the settings."""
    settings = {k: v for k, v in asdict(config).items() if k not in UNKEYED}
    return dict(datasets=list(datasets), init=None if init is None else str(init), config=repr(settings))


@dataclass
class SFTState:
    """An SFT run after ``epoch`` epochs (module docstring)."""

    epoch: int
    seconds: float
    history: list[dict[str, float]]
    policy: dict[str, th.Tensor]
    optimizer: dict[str, Any]
    numpy_rng: dict[str, Any]
    torch_rng: th.Tensor
    best: tuple[float, int, dict[str, th.Tensor]] | None
    window: list[dict[str, th.Tensor]] | None


def save_state(path: Path, key: dict[str, Any], state: SFTState) -> None:
    """Write ``state`` with the run's ``key`` to ``path``, atomically."""
    buffer = io.BytesIO()
    th.save(dict(key=key, **asdict(state)), buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_state(path: Path, key: dict[str, Any]) -> SFTState | None:
    """The state saved at ``path``, ``None`` if there is none.

    :raises ValueError: if it belongs to another run (datasets, init or settings differ), saying what to do.
    """
    if not path.exists():
        return None
    saved = th.load(path, weights_only=False)
    if saved.pop("key") != key:
        raise ValueError(f"{path} is the resume state of another SFT run (other datasets, init or settings): delete "
                         "it to start this run afresh, or write this run's model to another --out")  # fmt: skip
    return SFTState(**saved)


def restore_rngs(state: SFTState, rng: np.random.Generator) -> None:
    """Put both random streams back where ``state`` left them."""
    rng.bit_generator.state = state.numpy_rng
    th.random.set_rng_state(state.torch_rng)
