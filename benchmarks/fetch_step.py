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

import argparse
import json
from datetime import date
from typing import Any

import numpy as np
from common import RESULTS  # benchmarks/common.py
from efficiency import git_commit  # benchmarks/efficiency.py
from env_step import episodes  # benchmarks/env_step.py
from gymnasium_robotics.utils import mujoco_utils

from sb3_dvla.envs import fetch_fast
from sb3_dvla.envs.fetch import EPISODE_STEPS, make_fetch
from sb3_dvla.experts import make_expert

VARIANTS = {"gymnasium-robotics": fetch_fast.robot_get_obs.__wrapped__, "+ robot_get_obs": fetch_fast.robot_get_obs}  # type: ignore[attr-defined]


def measure(task: str, rounds: int, n: int, steps: int) -> dict[str, Any]:
    env, expert = make_fetch(task).unwrapped, make_expert(f"{task}-v4")
    times: dict[str, list[float]] = {v: [] for v in VARIANTS}
    identical = True
    try:
        for _ in range(rounds):
            traces = []
            for name, function in VARIANTS.items():
                mujoco_utils.robot_get_obs = function
                seconds, trace = episodes(env, expert, n, steps)
                times[name].append(seconds)
                traces.append(trace)
            identical &= all(t == traces[0] for t in traces[1:])
    finally:
        fetch_fast.install()
    ms = {v: round(float(np.median(t)) * 1e3, 4) for v, t in times.items()}
    return dict(task=task, ms_per_step=ms, ratio=round(ms["+ robot_get_obs"] / ms["gymnasium-robotics"], 3),
                identical=identical)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="FetchReach,FetchPush,FetchPickAndPlace")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--steps", type=int, default=EPISODE_STEPS)
    args = parser.parse_args()
    rows = []
    for task in args.tasks.split(","):
        rows.append(measure(task, args.rounds, args.episodes, args.steps))
        print(rows[-1], flush=True)
    out = dict(commit=git_commit(), date=str(date.today()), rounds=args.rounds, episodes=args.episodes,
               steps=args.steps, rows=rows)  # fmt: skip
    (RESULTS / "fetch_step.json").write_text(json.dumps(out, indent=1) + "\n")
    if not all(r["identical"] for r in rows):
        raise SystemExit("the variants gave different episodes")


if __name__ == "__main__":
    main()
