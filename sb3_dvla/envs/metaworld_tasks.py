"""The Meta-World v3 task names and benchmarks (MT10, MT50), shared by both simulators' envs."""

from __future__ import annotations

import metaworld
from metaworld import env_dict

TASKS: tuple[str, ...] = tuple(metaworld.ALL_V3_ENVIRONMENTS)
BENCHMARKS: dict[str, tuple[str, ...]] = {"MT10": tuple(env_dict.MT10_V3), "MT50": TASKS}


def check_task(task: str) -> str:
    """Return ``task`` if it is a Meta-World v3 task name.

    :raises ValueError: listing the valid names.
    """
    if task not in metaworld.ALL_V3_ENVIRONMENTS:
        raise ValueError(f"unknown Meta-World task {task!r}; valid tasks: {', '.join(TASKS)}")
    return task
