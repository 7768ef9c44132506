"""Fetch step time: gymnasium-robotics' own ``robot_get_obs`` against sb3_dvla's (the same episodes to the bit).

Two variants of one raw gymnasium-robotics env per task (``make_fetch(task).unwrapped``: no chunking, no time
limit), driven by the task's scripted expert (:mod:`sb3_dvla.experts.fetch`), ``--episodes`` episodes of
``--steps`` steps from seeds 0, 1, ...:

- ``gymnasium-robotics``: its ``mujoco_utils.robot_get_obs`` (each joint's id, type and address looked up on
  every call);
- ``+ robot_get_obs``: :func:`sb3_dvla.envs.fetch_fast.robot_get_obs` (what sb3_dvla Fetch envs use).

Rounds alternate the variants on the same env, each round replaying the same episodes, and every round checks that
both give the same observations, rewards and infos to the bit. Reported: the median over rounds of the time per
env step (ms) and the ratio to ``gymnasium-robotics``, in one process on one torch-free thread.

    python benchmarks/fetch_step.py [--tasks FetchReach,FetchPush,FetchPickAndPlace] [--rounds 5] [--episodes 10]

Writes ``benchmarks/results/fetch_step.json``. Run it on idle cores: it times wall clock.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from env_step import alternate, cli  # benchmarks/env_step.py
from gymnasium_robotics.utils import mujoco_utils

from sb3_dvla.envs import fetch_fast
from sb3_dvla.envs.fetch import EPISODE_STEPS, make_fetch
from sb3_dvla.experts import make_expert

VARIANTS = {"gymnasium-robotics": fetch_fast.robot_get_obs.__wrapped__, "+ robot_get_obs": fetch_fast.robot_get_obs}  # type: ignore[attr-defined]


def measure(task: str, rounds: int, n: int, steps: int) -> dict[str, Any]:
    env, expert = make_fetch(task).unwrapped, make_expert(f"{task}-v4")

    def variant(function: Any) -> Callable[[], None]:
        def bind() -> None:
            mujoco_utils.robot_get_obs = function

        return bind

    try:
        ms, identical = alternate(env, expert, {v: variant(f) for v, f in VARIANTS.items()}, rounds, n, steps)
    finally:
        fetch_fast.install()
    return dict(task=task, ms_per_step=ms, ratio=round(ms["+ robot_get_obs"] / ms["gymnasium-robotics"], 3),
                identical=identical)  # fmt: skip


def main() -> None:
    cli(__doc__, measure, "fetch_step.json", "FetchReach,FetchPush,FetchPickAndPlace", 10, EPISODE_STEPS)


if __name__ == "__main__":
    main()
