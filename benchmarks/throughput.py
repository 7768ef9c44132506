"""Whole-``learn()`` throughput: simulator steps per second, DVLAPolicy (H = 8, K ∈ {1, 2, 4}) vs MlpPolicy.

Protocol: one process, the same MuJoCo env (Meta-World ``reach-v3`` via ``Meta-World/MT1``) and ``n_envs``
for every policy, SB3's default PPO hyperparameters for both (n_steps 2048, batch 64, 10 epochs, ...).
Each policy learns for ``--rollouts`` full rollout + update cycles. Throughput counts *inner* simulator
steps (a counting wrapper sits under the chunk wrapper), not chunk decisions. Ratios are against the
MlpPolicy run of the same script. The ``std-obs`` rows add the in-policy observation standardisation that
``sb3-dvla sft`` zips carry by default. Results go to ``benchmarks/results/throughput.json`` and, as a table with
the targets checked, ``throughput.md`` beside it.

    python benchmarks/throughput.py [--rollouts 2] [--n-envs 4] [--task reach-v3]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import metaworld  # noqa: F401  (registers Meta-World/MT1)
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_dvla  # noqa: F401  (registers "DVLAPolicy")
from sb3_dvla import ActionChunkWrapper

RESULTS = Path(__file__).parent / "results"


class StepCounter(gym.Wrapper):
    """Counts inner simulator steps into a shared list cell."""

    def __init__(self, env: gym.Env, counter: list[int]) -> None:
        super().__init__(env)
        self.counter = counter

    def step(self, action):  # type: ignore[no-untyped-def]
        self.counter[0] += 1
        return self.env.step(action)


def make_env(task: str, n_envs: int, chunk: int | None, counter: list[int], seed: int) -> DummyVecEnv:
    def factory(rank: int):  # type: ignore[no-untyped-def]
        def thunk() -> gym.Env:
            env: gym.Env = StepCounter(gym.make("Meta-World/MT1", env_name=task, seed=seed + rank), counter)
            return ActionChunkWrapper(env, chunk) if chunk else env

        return thunk

    return DummyVecEnv([factory(i) for i in range(n_envs)])


def run(label: str, policy: str, chunk: int | None, kwargs: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    counter = [0]
    env = make_env(args.task, args.n_envs, chunk, counter, args.seed)
    model = PPO(policy, env, seed=args.seed, policy_kwargs=kwargs or None, verbose=0)
    timesteps = args.rollouts * model.n_steps * args.n_envs
    start = time.perf_counter()
    model.learn(timesteps)
    wall = time.perf_counter() - start
    row = dict(
        label=label,
        policy=policy,
        chunk=chunk,
        policy_kwargs=kwargs,
        decisions=model.num_timesteps,
        sim_steps=counter[0],
        wall_s=round(wall, 2),
        sim_steps_per_s=round(counter[0] / wall, 1),
    )
    print(row, flush=True)
    env.close()
    return row


def markdown(result: dict[str, Any]) -> str:
    """The throughput table: simulator steps/s per policy, its ratio to MlpPolicy and the target, checked."""
    p = result["protocol"]
    lines = [
        "# Whole-`learn()` throughput (benchmarks/throughput.py)",
        "",
        f"{p['task']}, {p['n_envs']} envs (`DummyVecEnv`), SB3's default PPO settings, {p['rollouts']} rollout + "
        f"update cycles per policy, chunk {p['chunk']}, seed {p['seed']}, {result['machine']['threads']} torch "
        f"thread(s), torch {result['machine']['torch']}, {result['machine'].get('date', 'date not recorded')}. "
        "One run per row, in this order.",
        "",
        "| policy | sim steps | wall (s) | sim steps/s | x MlpPolicy | target |",
        "|---|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        target = result["targets"].get(row["label"], "")
        met = "" if not target else (" ✓" if row["ratio_vs_mlp"] >= float(target.split()[-1]) else " ✗")
        lines.append(f"| {row['label']} | {row['sim_steps']} | {row['wall_s']:.2f} | {row['sim_steps_per_s']:.1f} | "
                     f"{row['ratio_vs_mlp']:.3f} | {target}{met} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="reach-v3")
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--rollouts", type=int, default=2)
    parser.add_argument("--chunk", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(RESULTS / "throughput.json"))
    args = parser.parse_args()
    rows = [run("MlpPolicy", "MlpPolicy", None, {}, args)]
    for k in (1, 2, 4):
        rows.append(run(f"DVLAPolicy K={k}", "DVLAPolicy", args.chunk, dict(denoising_steps=k), args))
    for k in (2, 4):  # the policy an `sb3-dvla sft` zip holds by default: observations standardised inside it
        kwargs = dict(denoising_steps=k, normalize_observations=True)
        rows.append(run(f"DVLAPolicy K={k} std-obs", "DVLAPolicy", args.chunk, kwargs, args))
    base = rows[0]["sim_steps_per_s"]
    for row in rows:
        row["ratio_vs_mlp"] = round(row["sim_steps_per_s"] / base, 3)
    result = dict(
        protocol=dict(
            task=args.task,
            n_envs=args.n_envs,
            rollouts=args.rollouts,
            chunk=args.chunk,
            seed=args.seed,
            ppo="SB3 defaults",
            counted="inner simulator steps",
        ),
        machine=dict(
            platform=platform.platform(),
            torch=th.__version__,
            threads=th.get_num_threads(),
            date=time.strftime("%Y-%m-%d"),
        ),
        targets={f"DVLAPolicy K={k}{obs}": t for k, t in ((2, ">= 1.0"), (4, ">= 0.7")) for obs in ("", " std-obs")},
        rows=rows,
    )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    Path(args.out).with_suffix(".md").write_text(markdown(result))
    print(f"\n{'policy':<26}{'sim steps/s':>12}{'ratio':>8}")
    for row in rows:
        print(f"{row['label']:<26}{row['sim_steps_per_s']:>12.1f}{row['ratio_vs_mlp']:>8.3f}")


if __name__ == "__main__":
    main()
