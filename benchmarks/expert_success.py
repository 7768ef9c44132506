"""Measured success of the scripted experts on the registered chunked envs.

Protocol: ``gym.make(id, chunk_size=8, reward="dense", seed_pool="eval")`` (dense: episodes run to the limit,
so success at the end is defined; Meta-World 500 inner steps, Fetch 50), the expert drives every inner step
closed loop through ``ActionChunkWrapper.step_with``; episode ``i`` resets with ``seed=i``; success *at any
step* (any inner step reported success) and *at the end* (the last inner step). Default: the MT10 tasks with
50 episodes and FetchReach/Push/PickAndPlace with 100.

    python benchmarks/expert_success.py [--episodes-metaworld 50] [--episodes-fetch 100] [--ids ID ...]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import unwrap_wrapper

import sb3_dvla
from sb3_dvla.envs import metaworld
from sb3_dvla.envs.wrappers import ActionChunkWrapper
from sb3_dvla.experts import expert_chunk, make_expert

FETCH_IDS = ["sb3_dvla/FetchReach-v4", "sb3_dvla/FetchPush-v4", "sb3_dvla/FetchPickAndPlace-v4"]


def measure(env_id: str, episodes: int, chunk_size: int) -> dict:
    env = gym.make(env_id, chunk_size=chunk_size, reward="dense", seed_pool="eval")
    chunked = unwrap_wrapper(env, ActionChunkWrapper)
    assert chunked is not None
    assert isinstance(chunked, ActionChunkWrapper)
    expert = make_expert(env_id)
    any_step, at_end = [], []
    start = time.perf_counter()
    for episode in range(episodes):
        env.reset(seed=episode)
        expert.reset()
        succeeded = False
        while True:
            _, _, _, terminated, truncated, info = expert_chunk(chunked, expert)
            succeeded |= bool(info["chunk_any_success"])
            if terminated or truncated:
                break
        any_step.append(succeeded)
        at_end.append(bool(info["is_success"]))
    env.close()
    row = dict(
        env_id=env_id,
        expert=expert.name,
        episodes=episodes,
        seeds=f"reset(seed=0..{episodes - 1}), eval pool",
        success_any_step=float(np.mean(any_step)),
        success_at_end=float(np.mean(at_end)),
        wall_s=round(time.perf_counter() - start, 1),
    )
    print(row, flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes-metaworld", type=int, default=50)
    parser.add_argument("--episodes-fetch", type=int, default=100)
    parser.add_argument("--chunk-size", type=int, default=8)
    parser.add_argument("--ids", nargs="*", default=None)
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "expert_success.json"))
    args = parser.parse_args()
    ids = args.ids or [f"sb3_dvla/MetaWorld-{t}" for t in metaworld.BENCHMARKS["MT10"]] + FETCH_IDS
    rows = [measure(i, args.episodes_fetch if "Fetch" in i else args.episodes_metaworld, args.chunk_size) for i in ids]
    Path(args.out).write_text(
        json.dumps(dict(version=sb3_dvla.__version__, chunk_size=args.chunk_size, rows=rows), indent=2)
    )
    print("\n| env id | episodes | success (any step) | success (at end) |\n|---|---|---|---|")
    for r in rows:
        print(f"| `{r['env_id']}` | {r['episodes']} | {r['success_any_step']:.2f} | {r['success_at_end']:.2f} |")


if __name__ == "__main__":
    main()
