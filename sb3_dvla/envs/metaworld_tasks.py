"""The Meta-World v3 task names, benchmarks (MT10, MT50) and sizes, shared by both simulators' envs."""

from __future__ import annotations

import metaworld
from metaworld import env_dict

TASKS: tuple[str, ...] = tuple(metaworld.ALL_V3_ENVIRONMENTS)
BENCHMARKS: dict[str, tuple[str, ...]] = {"MT10": tuple(env_dict.MT10_V3), "MT50": TASKS}
STATE_DIM = 39  #: the state floats of an observation (hand, gripper, two object poses, the previous 18, goal)
EPISODE_STEPS = 500  #: Meta-World's max_path_length; its step() raises past it


def check_episode_limit(episode_steps: int) -> int:
    """``episode_steps`` if it is within Meta-World's limit.

    :raises ValueError: past :data:`EPISODE_STEPS`.
    """
    if episode_steps > EPISODE_STEPS:
        raise ValueError(f"Meta-World episodes end after {EPISODE_STEPS} steps; got episode_steps={episode_steps}")
    return episode_steps


def check_task(task: str) -> str:
    """Return ``task`` if it is a Meta-World v3 task name.

    :raises ValueError: listing the valid names.
    """
    if task not in metaworld.ALL_V3_ENVIRONMENTS:
        raise ValueError(f"unknown Meta-World task {task!r}; valid tasks: {', '.join(TASKS)}")
    return task
