"""Rollout and whole-loop throughput on both cores: simulator steps per second by VecEnv layout and torch threads.

Meta-World ``sb3_dvla/MetaWorld-reach-v3`` (chunk 8, sparse reward), DVLAPolicy at K = 1, 2, 4 from a fresh init.
Layouts (``--layouts``):

- ``dummy8-t1``: today's setup, ``DummyVecEnv`` of 8 envs, one torch thread (the baseline of every ratio);
- ``dummy16-t1``, ``dummy16-t2``: 16 envs in one process, one or two torch threads;
- ``subproc16-t1``: SB3's ``SubprocVecEnv``, one process per env;
- ``sharded16-t1``, ``sharded16-t2``: :class:`sb3_dvla.ShardedVecEnv`, two worker processes of 8 envs each, the
  policy and optimizer with one or two torch threads;
- ``ray16-t1``, ``ray16-t2``: :class:`sb3_dvla.RayVecEnv`, the same two shards in two actors of a local Ray
  (``benchmarks/ray_throughput.py`` runs them in a private network namespace).

Each layout measures, after one warm-up rollout:

- ``rollout``: ``collect_rollouts`` alone (policy calls + simulation), ``--decisions`` decisions;
- ``learn``: ``learn()`` for one update at the paper-scale settings (``n_steps`` so that one rollout holds
  ``--decisions`` decisions, 512-decision minibatches, 1 epoch), rollout and update together.

Simulator steps are inner env steps (``info["chunk_steps"]`` summed). One script run, nothing else on the machine.

    python benchmarks/rollout_throughput.py [--decisions 2048] [--ks 1,2,4] [--layouts ...]

Writes benchmarks/results/rollout_throughput.json and .md (``--table-only`` rewrites the table from the JSON).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import sb3_dvla  # noqa: F401
from sb3_dvla import RayVecEnv, ShardedVecEnv

ROOT = Path(__file__).resolve().parents[1]
ENV = "sb3_dvla/MetaWorld-reach-v3"
LAYOUTS: dict[str, tuple[int, Any, dict[str, int], int]] = {  # name: (n_envs, vec_env_cls, vec_env_kwargs, threads)
    "dummy8-t1": (8, DummyVecEnv, {}, 1),
    "dummy16-t1": (16, DummyVecEnv, {}, 1),
    "dummy16-t2": (16, DummyVecEnv, {}, 2),
    "subproc16-t1": (16, SubprocVecEnv, {}, 1),
    "sharded16-t1": (16, ShardedVecEnv, {"n_workers": 2}, 1),
    "sharded16-t2": (16, ShardedVecEnv, {"n_workers": 2}, 2),
    "ray16-t1": (16, RayVecEnv, {"n_workers": 2}, 1),
    "ray16-t2": (16, RayVecEnv, {"n_workers": 2}, 2),
}


class SimSteps(BaseCallback):
    """Counts inner simulator steps."""

    def __init__(self) -> None:
        super().__init__()
        self.steps = 0

    def _on_step(self) -> bool:
        self.steps += sum(int(info.get("chunk_steps", 1)) for info in self.locals["infos"])
        return True


def measure(layout: str, k: int, decisions: int) -> dict[str, float]:
    n_envs, cls, kwargs, threads = LAYOUTS[layout]
    th.set_num_threads(threads)
    env = make_vec_env(ENV, n_envs=n_envs, seed=0, vec_env_cls=cls, vec_env_kwargs=kwargs)
    n_steps = decisions // n_envs
    model = PPO("DVLAPolicy", env, n_steps=n_steps, batch_size=512, n_epochs=1, seed=0,
                policy_kwargs=dict(denoising_steps=k))  # fmt: skip
    counter = SimSteps()
    _, callback = model._setup_learn(10 * decisions, CallbackList([counter]))
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(env, callback, model.rollout_buffer, n_steps)  # warm-up
    counter.steps = 0
    start = time.perf_counter()
    model.collect_rollouts(env, callback, model.rollout_buffer, n_steps)
    rollout = counter.steps / (time.perf_counter() - start)
    learn_counter = SimSteps()
    start = time.perf_counter()
    model.learn(decisions, callback=learn_counter, reset_num_timesteps=False)
    learn = learn_counter.steps / (time.perf_counter() - start)
    env.close()
    return {"rollout_sim_steps_per_s": round(rollout, 1), "learn_sim_steps_per_s": round(learn, 1)}


def markdown(record: dict) -> str:
    """The markdown page of a result record (written next to the JSON)."""
    lines = [
        f"# Rollout and learn() throughput, {record['env']} ({record['decisions']} decisions per measurement; "
        "benchmarks/rollout_throughput.py)",
        "",
        f"Simulator steps per second; ratios against `{record['baseline']}` at the same K. {record['protocol']}.",
        "",
        "| K | layout | rollout sim steps/s | x baseline | learn() sim steps/s | x baseline |",
        "|---|---|---|---|---|---|",
    ]
    for r in record["rows"]:
        rollout = f"{r['rollout_sim_steps_per_s']:.0f} | {r['rollout_x_baseline']:.2f}"
        learn = f"{r['learn_sim_steps_per_s']:.0f} | {r['learn_x_baseline']:.2f}"
        lines.append(f"| {r['K']} | {r['layout']} | {rollout} | {learn} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--decisions", type=int, default=2048)
    parser.add_argument("--ks", default="1,2,4")
    parser.add_argument("--layouts", default=",".join(name for name in LAYOUTS if not name.startswith("ray")))
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "rollout_throughput.json"))
    parser.add_argument("--table-only", action="store_true", help="rewrite the .md table from the saved JSON")
    args = parser.parse_args()
    if args.table_only:
        Path(args.out).with_suffix(".md").write_text(markdown(json.loads(Path(args.out).read_text())))
        return
    rows = []
    for k in (int(x) for x in args.ks.split(",")):
        base = None
        for layout in args.layouts.split(","):
            row = {"K": k, "layout": layout, **measure(layout, k, args.decisions)}
            if base is None:
                base = row
            for key in ("rollout", "learn"):
                row[f"{key}_x_baseline"] = round(row[f"{key}_sim_steps_per_s"] / base[f"{key}_sim_steps_per_s"], 2)
            rows.append(row)
            print(row, flush=True)
    record = dict(
        env=ENV,
        decisions=args.decisions,
        baseline=args.layouts.split(",")[0],
        protocol="one warm-up rollout, then one timed rollout and one timed learn() update per layout and K",
        rows=rows,
    )
    Path(args.out).write_text(json.dumps(record, indent=1))
    Path(args.out).with_suffix(".md").write_text(markdown(record))
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
