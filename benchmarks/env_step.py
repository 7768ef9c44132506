"""Meta-World step time: Meta-World's own per-step code against sb3_dvla's replacements (the same episodes to the bit).

Cumulative variants of one raw :class:`sb3_dvla.envs.metaworld.MetaWorldTask` per task
(:mod:`sb3_dvla.envs.metaworld_fast`), driven by Meta-World's scripted expert (so the gripper touches the object as
it does in demos and RL), episodes of ``--steps`` steps from variation seeds 0, 1, ...:

- ``meta-world``: Meta-World's ``touching_object`` (a Python loop over contacts), scipy's ``Rotation`` for the
  object quaternion, its ``_get_curr_obs_combined_no_goal`` and its reward shaping's ``reward_utils.tolerance``;
- ``+ touching_object``: the vectorised contact test;
- ``+ quaternion``: and ``DirectRotation`` for the quaternion;
- ``+ observation``: and ``combined_observation``;
- ``+ tolerance``: and the one-number ``tolerance`` (all four: what sb3_dvla envs use).

Rounds alternate the variants on the same env, each round replaying the same episodes, and every round checks that
all give the same observations, rewards and infos to the bit. Reported: the median over rounds of the time per env
step (ms) and each variant's ratio to ``meta-world``, measured in one process on one torch-free thread.

    python benchmarks/env_step.py [--tasks push-v3,pick-place-v3,reach-v3] [--rounds 5] [--episodes 2]

Writes ``benchmarks/results/env_step.json``. Run it on idle cores: it times wall clock.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import types
from collections.abc import Callable
from datetime import date
from typing import Any

import numpy as np
from common import RESULTS  # benchmarks/common.py
from efficiency import git_commit  # benchmarks/efficiency.py
from metaworld.utils import reward_utils
from scipy.spatial.transform import Rotation

from sb3_dvla.envs.metaworld import MetaWorldTask
from sb3_dvla.envs.metaworld_fast import (
    DirectRotation,
    combined_observation,
    meta_world_tolerance,
    tolerance,
    touching_object,
)
from sb3_dvla.experts.base import Expert
from sb3_dvla.experts.metaworld import MetaWorldExpert


def fingerprint(obs: Any) -> Any:
    """An observation's bytes (each entry's, for a ``Dict`` observation)."""
    return tuple((k, v.tobytes()) for k, v in obs.items()) if isinstance(obs, dict) else obs.tobytes()


def episodes(env: Any, expert: Expert, n: int, steps: int) -> tuple[float, list[Any]]:
    """Seconds per ``env.step`` over ``n`` expert episodes (variation seeds 0..n-1) and their trace (each step's
    observation bytes, reward and info)."""
    trace: list[Any] = []
    elapsed, count = 0.0, 0
    for seed in range(n):
        obs, _ = env.reset(seed=seed)
        expert.reset()
        for _ in range(steps):
            action = expert.act(obs)
            start = time.perf_counter()
            obs, reward, _, _, info = env.step(action)
            elapsed += time.perf_counter() - start
            count += 1
            trace.append((fingerprint(obs), reward, sorted(info.items())))
    return elapsed / count, trace


def alternate(
    env: Any, expert: Expert, variants: dict[str, Callable[[], None]], rounds: int, n: int, steps: int
) -> tuple[dict[str, float], bool]:
    """Rounds that bind each variant in turn (``variants[name]()``) and replay the same :func:`episodes`: the
    median over rounds of each variant's ms per step, and whether every round gave every variant the same trace."""
    times: dict[str, list[float]] = {v: [] for v in variants}
    identical = True
    for _ in range(rounds):
        traces = []
        for name, bind in variants.items():
            bind()
            seconds, trace = episodes(env, expert, n, steps)
            times[name].append(seconds)
            traces.append(trace)
        identical &= all(t == traces[0] for t in traces[1:])
    return {v: round(float(np.median(t)) * 1e3, 4) for v, t in times.items()}, identical


def measure(task: str, rounds: int, n: int, steps: int) -> dict[str, Any]:
    env, expert = MetaWorldTask(task), MetaWorldExpert([task])
    raw = env._env
    cls, module = type(raw), sys.modules[type(raw).__module__]
    fast_touch, fast_obs = types.MethodType(touching_object, raw), types.MethodType(combined_observation, raw)
    slow_touch, slow_obs = (
        types.MethodType(cls.touching_object, raw),
        types.MethodType(cls._get_curr_obs_combined_no_goal, raw),
    )

    def variant(touch: Any, rotation: Any, observation: Any, shaping: Any) -> Callable[[], None]:
        def bind() -> None:
            raw.touching_object, raw._get_curr_obs_combined_no_goal = touch, observation
            reward_utils.tolerance = shaping  # type: ignore[assignment]
            if hasattr(module, "Rotation"):
                setattr(module, "Rotation", rotation)  # noqa: B010

        return bind

    variants = {  # touching_object, the module's Rotation (if it uses one), _get_curr_obs_combined_no_goal, tolerance
        "meta-world": variant(slow_touch, Rotation, slow_obs, meta_world_tolerance),
        "+ touching_object": variant(fast_touch, Rotation, slow_obs, meta_world_tolerance),
        "+ quaternion": variant(fast_touch, DirectRotation, slow_obs, meta_world_tolerance),
        "+ observation": variant(fast_touch, DirectRotation, fast_obs, meta_world_tolerance),
        "+ tolerance": variant(fast_touch, DirectRotation, fast_obs, tolerance),
    }
    ms, identical = alternate(env, expert, variants, rounds, n, steps)
    ratios = {v: round(ms[v] / ms["meta-world"], 3) for v in variants if v != "meta-world"}
    return dict(task=task, ms_per_step=ms, ratios=ratios, identical=identical)


def cli(doc: str, row_of: Callable[[str, int, int, int], dict[str, Any]], record: str, tasks: str, n: int,
        steps: int) -> None:  # fmt: skip
    """The step-time scripts' command line (``--tasks --rounds --episodes --steps``, the given defaults): one
    ``row_of(task, rounds, episodes, steps)`` row per task, printed and written to ``benchmarks/results/<record>``
    with the commit and date; exits non-zero when a task's variants gave different episodes."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default=tasks)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=n)
    parser.add_argument("--steps", type=int, default=steps)
    args = parser.parse_args()
    rows = []
    for task in args.tasks.split(","):
        rows.append(row_of(task, args.rounds, args.episodes, args.steps))
        print(rows[-1], flush=True)
    out = dict(commit=git_commit(), date=str(date.today()), rounds=args.rounds, episodes=args.episodes,
               steps=args.steps, rows=rows)  # fmt: skip
    (RESULTS / record).write_text(json.dumps(out, indent=1) + "\n")
    if not all(r["identical"] for r in rows):
        raise SystemExit("the variants gave different episodes")


def main() -> None:
    cli(__doc__, measure, "env_step.json", "push-v3,pick-place-v3,reach-v3", 2, 500)


if __name__ == "__main__":
    main()
