"""How much of a one-task success outcome is fixed by the task variation (object / goal placement)?

For ``--variations`` seeds of the training pool, run ``--episodes`` sampled-decoding episodes of a model on that one
variation (``seed_pool=[v]``), and split the outcome variance: with per-variation success ``p_v`` and overall mean
``p̄``, the between-variation share is ``Var_v(p_v) / (p̄ (1 − p̄))``. ``Var_v(p_v)`` is estimated without the
binomial noise of ``m`` episodes per variation: ``Var_v(p̂_v) − mean_v p̂_v (1 − p̂_v) / (m − 1)``. The share bounds
how much of the return's variance a critic that only sees the start state can explain, and says how many
variations a rollout must hold for a critic to learn ``V`` as a function of the variation (``sb3_dvla.ValueReplay``).

    python benchmarks/variation_outcomes.py [--model benchmarks/results/sft/MetaWorld-push-v3-10demos.zip]
        [--env sb3_dvla/MetaWorld-push-v3] [--variations 20] [--episodes 8] [--seed 0] [--pool train|eval]

Writes benchmarks/results/variation_outcomes/<model name>[-<pool>].json (per-variation outcome strings, the share;
``-eval`` for the evaluation pool, which tells before / after RL whether RL sharpened partly solved variations or
reached never-solved ones: compare the never / sometimes / always counts of the two models).
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_dvla  # noqa: F401  (registers the env ids)
from sb3_dvla.envs.seeding import resolve_pool
from sb3_dvla.evaluation import episode_successes

ROOT = Path(__file__).resolve().parents[1]


def one_variation(env_id: str, variation: int) -> Monitor:
    """The env ``env_id`` whose every reset draws task variation ``variation``."""
    return Monitor(gym.make(env_id, seed_pool=[variation]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=str(ROOT / "benchmarks/results/sft/MetaWorld-push-v3-10demos.zip"))
    parser.add_argument("--env", default="sb3_dvla/MetaWorld-push-v3")
    parser.add_argument("--variations", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pool", default="train", choices=("train", "eval"), help="variations: the first of this pool")
    parser.add_argument(
        "--name", default=None, help="output name (default: the model file's name; the eval pool appends -eval once)"
    )
    args = parser.parse_args()
    th.set_num_threads(1)
    th.manual_seed(args.seed)
    model = PPO.load(args.model, device="cpu")
    outcomes = {}
    for v in resolve_pool(args.pool)[: args.variations]:
        venv = DummyVecEnv([functools.partial(one_variation, args.env, v)] * 4)
        venv.seed(args.seed)
        flags = episode_successes(model, venv, args.episodes, deterministic=False)
        outcomes[str(v)] = "".join("1" if f else "0" for f in flags)
        print(v, outcomes[str(v)], flush=True)
    p = np.array([o.count("1") / len(o) for o in outcomes.values()])
    mean = float(p.mean())
    between = p.var() - np.mean(p * (1 - p)) / (args.episodes - 1)  # minus the binomial noise of p̂_v
    share = float(between / (mean * (1 - mean))) if 0 < mean < 1 else float("nan")
    record = dict(
        model=str(Path(args.model).relative_to(ROOT)) if Path(args.model).is_relative_to(ROOT) else args.model,
        env=args.env,
        pool=args.pool,
        episodes_per_variation=args.episodes,
        seed=args.seed,
        outcomes=outcomes,
        success=mean,
        never=int((p == 0).sum()),
        always=int((p == 1).sum()),
        sometimes=int(((p > 0) & (p < 1)).sum()),
        between_variation_share=share,
    )
    suffix = "" if args.pool == "train" else "-eval"
    name = (args.name or Path(args.model).stem).removesuffix(suffix)  # "--name run-eval" is "--name run"
    out = ROOT / "benchmarks" / "results" / "variation_outcomes" / f"{name}{suffix}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1))
    print(
        f"success {mean:.3f}; never {record['never']}, sometimes {record['sometimes']}, always {record['always']} of "
        f"{len(p)} variations; "
        f"between-variation share {share:.2f} -> {out}"
    )


if __name__ == "__main__":
    main()
