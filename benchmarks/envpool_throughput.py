"""Simulator throughput by backend: Farama's env (``DummyVecEnv``, ``ShardedVecEnv``) against EnvPool's C++
Meta-World (``EnvPoolVecEnv`` at 1 and 2 threads), on the paper-group recipe's envs (issue 50).

Every layout runs 16 envs with same-variation groups of 8 (``VariationGroups``; native groups on EnvPool), chunks of
``H = 8``, sparse reward, torch at its default threads (what a user runs), on an otherwise idle machine:

- ``random``: ``VecEnv.step`` alone on uniformly random chunks, ``--step-decisions`` decisions (few successes, so
  few resets): simulator (inner) steps per second;
- ``learn``: ``model.learn()`` for one PPO update of ``--decisions`` decisions (16 envs × ``n_steps``, 512-decision
  minibatches, one epoch, ``GroupAdvantage``) from the env's defaults SFT zip (``InitFromModel``: the policy a real
  run starts from, whose episodes succeed and reset), on warm envs (every MT10 task's simulator built first):
  simulator steps per second of ``VecEnv.step`` inside it (``sim``) and of the whole loop, and the time of a
  paper-group update (16,384 decisions) at the whole loop's rate.

Ratios are against ``farama-dummy`` (``--vec-env dummy`` at torch's default threads, today's default) in the same
script run. ``--envs`` picks the env ids (default MT10, reach-v3, push-v3) and ``--ks`` the K values (K = 1, 2, 4 on
the first env id, K = 2 on the others).

    python benchmarks/envpool_throughput.py [--decisions 4096] [--step-decisions 2048]

Writes ``results/envpool_throughput.{json,md}``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
import torch as th
from common import SFT_RESULTS, machine, publish  # benchmarks/common.py
from stable_baselines3.common.vec_env import VecEnvWrapper

from sb3_dvla import GroupAdvantage, InitFromModel, ShardedVecEnv, VariationGroups, make_envpool_vec_env

N_ENVS, GROUP, UPDATE = 16, 8, 16_384
LAYOUTS = ("farama-dummy", "farama-sharded", "envpool-t1", "envpool-t2")
ENVS = ("sb3_dvla/MetaWorld-MT10-v3", "sb3_dvla/MetaWorld-reach-v3", "sb3_dvla/MetaWorld-push-v3")
SFT = {  # the headline cells' starts (benchmarks/results/sft/defaults/)
    "sb3_dvla/MetaWorld-MT10-v3": "MetaWorld-MT10-v3-10demos.zip",
    "sb3_dvla/MetaWorld-reach-v3": "MetaWorld-reach-v3-50demos.zip",
    "sb3_dvla/MetaWorld-push-v3": "MetaWorld-push-v3-10demos.zip",
}


class Timed(VecEnvWrapper):
    """Times ``step_wait`` (the simulation of a step) and counts its inner steps."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self.seconds, self.steps = 0.0, 0

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        start = time.perf_counter()
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - start
        self.steps += sum(int(i["chunk_steps"]) for i in out[3])
        return out


def make_env(layout: str, env_id: str) -> Any:
    """16 envs of ``env_id`` in ``layout``, with same-variation groups of 8."""
    from stable_baselines3.common.env_util import make_vec_env

    if layout.startswith("envpool"):
        venv = make_envpool_vec_env(env_id, N_ENVS, seed=0, num_threads=int(layout[-1]))
    else:
        shards: dict[str, Any] = {}
        if "sharded" in layout:
            shards = dict(vec_env_cls=ShardedVecEnv, vec_env_kwargs=dict(n_workers=2))
        venv = make_vec_env(env_id, n_envs=N_ENVS, seed=0, **shards)
        if env_id.endswith("MT10-v3"):
            venv.env_method("build_tasks")  # every env's ten task envs, as a long run has them (built on first use)
    return Timed(VariationGroups(venv, group_size=GROUP, seed=0))


def step_rate(venv: Any, decisions: int) -> float:
    """Inner simulator steps per second of ``VecEnv.step`` on random chunks."""
    rng = np.random.default_rng(0)
    venv.reset()
    shape = (venv.num_envs, *venv.action_space.shape)
    steps, start = 0, time.perf_counter()
    for _ in range(decisions // venv.num_envs):
        _, _, _, infos = venv.step(rng.uniform(-1, 1, shape).astype(np.float32))
        steps += sum(int(i["chunk_steps"]) for i in infos)
    return steps / (time.perf_counter() - start)


def model_for(venv: Timed, env_id: str, k: int, decisions: int) -> Any:
    """PPO from the env's defaults SFT zip (``InitFromModel`` at ``learn``), on warm envs: the constructor seeds
    them, which restarts EnvPool's streams with new pools, so they are built again here, before any timing."""
    from stable_baselines3 import PPO

    from sb3_dvla.zoo import zip_architecture

    policy_kwargs = dict(zip_architecture(SFT_RESULTS / "defaults" / SFT[env_id]), denoising_steps=k)
    model = PPO("DVLAPolicy", venv, n_steps=decisions // N_ENVS, batch_size=512, n_epochs=1, learning_rate=3e-5,
                normalize_advantage=False, seed=0, policy_kwargs=policy_kwargs)  # fmt: skip
    if hasattr(venv, "build_pools"):  # EnvPool: every task's pool; Farama's task envs were built in make_env
        venv.build_pools()
    return model


def learn_rate(venv: Timed, model: Any, env_id: str, decisions: int) -> dict[str, float]:
    """One PPO update of ``decisions`` decisions from the SFT start: simulator and whole-loop steps/s, seconds."""
    venv.seconds, venv.steps = 0.0, 0
    start = time.perf_counter()
    model.learn(decisions, callback=[InitFromModel(str(SFT_RESULTS / "defaults" / SFT[env_id])), GroupAdvantage()])
    seconds = time.perf_counter() - start
    return dict(steps_per_s=venv.steps / seconds, sim_steps_per_s=venv.steps / venv.seconds, seconds=seconds,
                sim_share=venv.seconds / seconds, update_s=seconds * UPDATE / decisions)  # fmt: skip


def measure(env_id: str, ks: list[int], args: argparse.Namespace) -> list[dict[str, Any]]:
    rows = []
    for layout in LAYOUTS:
        venv = make_env(layout, env_id)
        step = None
        for k in ks:
            model = model_for(venv, env_id, k, args.decisions)
            step = step_rate(venv, args.step_decisions) if step is None else step
            row = dict(env_id=env_id, layout=layout, k=k, step_steps_per_s=step,
                       **learn_rate(venv, model, env_id, args.decisions))  # fmt: skip
            print(row, flush=True)
            rows.append(row)
        venv.close()
    return rows


def markdown(record: dict) -> str:
    """The page: per env and K, steps/s of VecEnv.step and learn(), the update time, ratios to farama-dummy."""
    p = record["protocol"]
    lines = ["# Simulator throughput: Farama's Meta-World against EnvPool's", "",
             f"Generated by `benchmarks/envpool_throughput.py`: {p['n_envs']} envs, same-variation groups of "
             f"{p['group']}, chunks of 8, sparse reward; *random*: `VecEnv.step` alone on random chunks "
             f"({p['step_decisions']} decisions, few resets); *learn*: one PPO update of {p['decisions']} decisions "
             "from the env's defaults SFT zip on warm envs (every task built; 512-decision minibatches, 1 epoch, "
             "GroupAdvantage), "
             "*sim* its `VecEnv.step` time alone, *loop* the whole `learn()`; *update*: a paper-group update "
             f"({UPDATE:,} decisions) at that rate. torch at its default threads ({p['torch_threads']}), idle "
             "machine, one script run. Ratios are against `farama-dummy` (`--vec-env dummy`, the plain default) of "
             "the same env and K; `envpool-tN`: `EnvPoolVecEnv(num_threads=N)`.", "",
             "| env | K | layout | random: steps/s | ratio | sim: steps/s | ratio | loop: steps/s | ratio | sim share "
             "| update (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    base = {(r["env_id"], r["k"]): r for r in record["rows"] if r["layout"] == "farama-dummy"}
    for r in record["rows"]:
        b = base[(r["env_id"], r["k"])]
        lines.append(f"| {r['env_id'].split('/')[1]} | {r['k']} | {r['layout']} | {r['step_steps_per_s']:,.0f} | "
                     f"{r['step_steps_per_s'] / b['step_steps_per_s']:.2f} | {r['sim_steps_per_s']:,.0f} | "
                     f"{r['sim_steps_per_s'] / b['sim_steps_per_s']:.2f} | {r['steps_per_s']:,.0f} | "
                     f"{r['steps_per_s'] / b['steps_per_s']:.2f} | {r['sim_share']:.2f} | "
                     f"{r['update_s']:.1f} |")  # fmt: skip
    best = max((r for r in record["rows"] if r["layout"].startswith("envpool")), key=lambda r: r["steps_per_s"])
    minutes = 1e6 / best["steps_per_s"] / 60
    lines += ["", f"A million simulator steps of RL at the fastest `learn` rate ({best['layout']}, "
              f"{best['env_id'].split('/')[1]}, K = {best['k']}): {minutes:.1f} min."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--decisions", type=int, default=4096)
    parser.add_argument("--step-decisions", type=int, default=2048)
    parser.add_argument("--envs", default=",".join(ENVS))
    parser.add_argument("--ks", default="1,2,4")
    args = parser.parse_args()
    envs = args.envs.split(",")
    ks = [int(k) for k in args.ks.split(",")]
    rows = [row for i, env_id in enumerate(envs) for row in measure(env_id, ks if i == 0 else [2], args)]
    protocol = dict(n_envs=N_ENVS, group=GROUP, decisions=args.decisions, step_decisions=args.step_decisions,
                    torch_threads=th.get_num_threads())  # fmt: skip
    publish("envpool_throughput", dict(protocol=protocol, rows=rows, machine=machine()), markdown)


if __name__ == "__main__":
    main()
