"""Meta-World step time with Meta-World's own ``touching_object`` against the vectorised one sb3_dvla binds.

For each task: one raw :class:`sb3_dvla.envs.metaworld.MetaWorldTask`, driven by Meta-World's scripted expert
(so the gripper touches the object as it does in demos and RL), episodes of ``--steps`` steps from variation
seeds 0, 1, ... Rounds alternate the two methods on the same env (Meta-World's class method, then the bound
:func:`sb3_dvla.envs.metaworld.touching_object`), each round replaying the same episodes, and every round checks
that both give the same observations, rewards and infos to the bit. Reported: the median over rounds of the
time per env step (ms) and the ratio vectorised / original, measured in one process on one torch-free thread.

    python benchmarks/env_step.py [--tasks push-v3,pick-place-v3,reach-v3] [--rounds 5] [--episodes 2]

Writes ``benchmarks/results/env_step.json``. Run it on idle cores: it times wall clock.
"""

from __future__ import annotations

import argparse
import json
import time
import types
from datetime import date
from typing import Any

import numpy as np
from common import RESULTS  # benchmarks/common.py
from efficiency import git_commit  # benchmarks/efficiency.py

from sb3_dvla.envs.metaworld import MetaWorldTask, touching_object
from sb3_dvla.experts.metaworld import MetaWorldExpert


def episodes(env: MetaWorldTask, expert: MetaWorldExpert, n: int, steps: int) -> tuple[float, list[Any]]:
    """Seconds per step over ``n`` expert episodes (variation seeds 0..n-1) and their trace."""
    trace: list[Any] = []
    elapsed, count = 0.0, 0
    for seed in range(n):
        obs, _ = env.reset(seed=seed)
        for _ in range(steps):
            action = expert.act(obs)
            start = time.perf_counter()
            obs, reward, _, _, info = env.step(action)
            elapsed += time.perf_counter() - start
            count += 1
            trace.append((obs.tobytes(), reward, sorted(info.items())))
    return elapsed / count, trace


def measure(task: str, rounds: int, n: int, steps: int) -> dict[str, Any]:
    env, expert = MetaWorldTask(task), MetaWorldExpert([task])
    raw = env._env
    methods = {
        "original": types.MethodType(type(raw).touching_object, raw),
        "vectorised": types.MethodType(touching_object, raw),
    }
    times: dict[str, list[float]] = {m: [] for m in methods}
    identical = True
    for _ in range(rounds):
        traces = []
        for name, method in methods.items():
            raw.touching_object = method
            seconds, trace = episodes(env, expert, n, steps)
            times[name].append(seconds)
            traces.append(trace)
        identical &= traces[0] == traces[1]
    ms = {m: round(float(np.median(t)) * 1e3, 4) for m, t in times.items()}
    return dict(task=task, ms_per_step=ms, ratio=round(ms["vectorised"] / ms["original"], 3), identical=identical)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="push-v3,pick-place-v3,reach-v3")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--steps", type=int, default=500)
    args = parser.parse_args()
    rows = []
    for task in args.tasks.split(","):
        rows.append(measure(task, args.rounds, args.episodes, args.steps))
        print(rows[-1], flush=True)
    out = dict(commit=git_commit(), date=str(date.today()), rounds=args.rounds, episodes=args.episodes,
               steps=args.steps, rows=rows)  # fmt: skip
    (RESULTS / "env_step.json").write_text(json.dumps(out, indent=1) + "\n")
    if not all(r["identical"] for r in rows):
        raise SystemExit("the two methods gave different episodes")


if __name__ == "__main__":
    main()
