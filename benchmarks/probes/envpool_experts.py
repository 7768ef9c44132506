"""Does EnvPool's C++ Meta-World behave like Farama's for the scripted experts? (issue 50, first look)

For each of the 50 Meta-World v3 tasks, Meta-World's own scripted policy runs ``--episodes`` episodes of 500 steps
(no chunking, actions clipped to [-1, 1]) on

- EnvPool (``envpool.make_gymnasium("MetaWorld/<Task>-v3", partially_observable=False)``, one env per episode,
  ``seed = i``), and
- this package's Farama env (``sb3_dvla.envs.metaworld.MetaWorldTask``, variation seed ``i``),

and records per backend the share of episodes that succeed at any step and at the last step, the first success
step, and the observation shape. EnvPool seeds its variations with its own RNG, so seed ``i`` is a different
variation on each backend: the comparison is of success rates over equally drawn variations, not episode by
episode. It also records, per task, whether EnvPool's variation for a seed is reproducible (two envs of the same
seed start from the same observation).

    python benchmarks/probes/envpool_experts.py [--episodes 10] [--tasks reach-v3,push-v3]

Writes ``benchmarks/results/envpool_experts.json``.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
from common import RESULTS, machine  # benchmarks/common.py

STEPS = 500


def envpool_id(task: str) -> str:
    """``"pick-place-v3"`` -> ``"MetaWorld/PickPlace-v3"``."""
    return "MetaWorld/" + "".join(p.capitalize() for p in task.removesuffix("-v3").split("-")) + "-v3"


def rollout(reset: Any, step: Any, expert: Any) -> dict[str, Any]:
    """One expert episode: success at any step / at the end, the first success step, the observation shape."""
    obs = reset()
    first, success = None, False
    for t in range(STEPS):
        obs, success = step(expert.act(obs))
        if success and first is None:
            first = t + 1
    return dict(any=first is not None, end=bool(success), first=first, shape=list(np.shape(obs)))


def envpool_episode(task: str, seed: int, expert: Any) -> dict[str, Any]:
    import envpool

    env = envpool.make_gymnasium(envpool_id(task), num_envs=1, seed=seed, partially_observable=False)

    def reset() -> np.ndarray:
        return np.asarray(env.reset()[0][0])

    def step(action: np.ndarray) -> tuple[np.ndarray, bool]:
        obs, _, _, _, info = env.step(action[None])
        return np.asarray(obs[0]), bool(np.asarray(info["success"]).reshape(-1)[0])

    return rollout(reset, step, expert)


def farama_episode(task: str, seed: int, expert: Any) -> dict[str, Any]:
    from sb3_dvla.envs.metaworld import MetaWorldTask

    env = MetaWorldTask(task)

    def reset() -> np.ndarray:
        return env.reset(seed=seed)[0]

    def step(action: np.ndarray) -> tuple[np.ndarray, bool]:
        obs, _, _, _, info = env.step(action)
        return obs, bool(info["success"])

    return rollout(reset, step, expert)


def reproducible(task: str) -> bool:
    """Two EnvPool envs of one seed start from the same observation."""
    import envpool

    starts = [envpool.make_gymnasium(envpool_id(task), num_envs=1, seed=3, partially_observable=False).reset()[0]
              for _ in range(2)]  # fmt: skip
    return bool(np.array_equal(*starts))


def summary(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    firsts = [e["first"] for e in episodes if e["first"] is not None]
    return dict(success_any=float(np.mean([e["any"] for e in episodes])),
                success_end=float(np.mean([e["end"] for e in episodes])),
                median_first_success=float(np.median(firsts)) if firsts else None,
                obs_shape=episodes[0]["shape"])  # fmt: skip


def main() -> None:
    import envpool

    from sb3_dvla.envs.metaworld import TASKS
    from sb3_dvla.experts.metaworld import MetaWorldExpert

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--tasks", default=None, help="comma separated (default: all 50)")
    args = parser.parse_args()
    tasks = args.tasks.split(",") if args.tasks else list(TASKS)
    rows = {}
    for task in tasks:
        expert = MetaWorldExpert([task])
        pool = [envpool_episode(task, i, expert) for i in range(args.episodes)]
        farama = [farama_episode(task, i, expert) for i in range(args.episodes)]
        rows[task] = dict(envpool=summary(pool), farama=summary(farama), envpool_seed_reproducible=reproducible(task))
        print(task, rows[task], flush=True)
    record = dict(episodes=args.episodes, steps=STEPS, envpool=envpool.__version__, machine=machine(), tasks=rows)
    (RESULTS / "envpool_experts.json").write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
