"""Before / after an optimisation of ``predict``: batch-1 latency of this tree against a git revision's.

Each round runs one subprocess per tree (alternating, so a slow spell of the machine hits both), and each
subprocess times ``PPO("MlpPolicy")`` and ``PPO("DVLAPolicy")`` at K = 1, 2, 4 on the same recorded MT10
observations, in blocks of warm calls (the first call of each block is not counted), with
``benchmarks/efficiency.py``'s own ``alternating_latency`` (its warm-cache latency) after 5 warm-up rounds. It
also checks that both trees produce the same sampled actions from the same seed and weights (the optimisation
must not change a bit).

Reported per tree: the median over rounds of each round's median ms, and DVLA per simulator step (a chunk of 8)
over MlpPolicy per step in the same process. One torch thread; run it on idle cores.

    python benchmarks/probes/predict_ab.py --before e298597~1    # writes benchmarks/results/predict_ab.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
from common import RESULTS, ROOT  # benchmarks/common.py

KS = (1, 2, 4)
WARMUP = 5  #: uncounted rounds before the counted ones (per subprocess)


def measure(calls: int, block: int) -> dict[str, object]:
    """In this process (the tree on ``sys.path[0]``): median ms per model and a checksum of sampled actions."""
    import gymnasium as gym
    import torch as th
    from efficiency import (  # benchmarks/efficiency.py, after the tree is on the path (it imports sb3_dvla)
        ENV_ID,
        alternating_latency,
    )
    from stable_baselines3 import PPO

    import sb3_dvla  # registers the env ids

    assert sb3_dvla.__file__ is not None and sb3_dvla.__file__.startswith(sys.path[0]), sb3_dvla.__file__

    th.set_num_threads(1)
    env = gym.make(ENV_ID)
    obs = np.stack([env.reset(seed=i)[0] for i in range(50)])
    models = {"MlpPolicy": PPO("MlpPolicy", env, n_steps=64, device="cpu", seed=0)}
    for k in KS:
        kwargs = dict(denoising_steps=k, task_slice=(39, 49))
        models[f"K={k}"] = PPO("DVLAPolicy", env, policy_kwargs=kwargs, n_steps=64, device="cpu", seed=0)
    th.manual_seed(1)
    checksum = float(np.abs(models["K=2"].predict(obs, deterministic=False)[0]).sum())
    latency = alternating_latency({name: (model, obs) for name, model in models.items()}, calls, block, WARMUP)
    return dict(median_ms={name: t["median_ms"] for name, t in latency.items()}, checksum=checksum)


def run_tree(tree: Path, calls: int, block: int) -> dict[str, object]:
    cmd = [sys.executable, __file__, "--measure", str(tree), "--calls", str(calls), "--block", str(block)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", help="git revision of the 'before' tree (required)")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--calls", type=int, default=240, help="counted calls per model per round")
    parser.add_argument("--block", type=int, default=25)
    parser.add_argument("--out", default=str(RESULTS / "predict_ab.json"))
    parser.add_argument("--measure", default=None, help=argparse.SUPPRESS)  # internal: the tree to time
    args = parser.parse_args()
    if args.measure:
        sys.path.insert(0, args.measure)
        print(json.dumps(measure(args.calls, args.block)))
        return
    from efficiency import CHUNK, ENV_ID, git_commit  # benchmarks/efficiency.py (imports sb3_dvla: after --measure)

    if args.before is None:
        parser.error("--before REV is required: the git revision to compare this tree against")
    rev = subprocess.run(["git", "rev-parse", args.before], capture_output=True, text=True, check=True, cwd=ROOT)
    with tempfile.TemporaryDirectory() as tmp:
        before = Path(tmp) / "before"
        subprocess.run(["git", "worktree", "add", "--detach", str(before), rev.stdout.strip()], check=True, cwd=ROOT,
                       capture_output=True)  # fmt: skip
        try:
            trees = {"before": before, "after": ROOT}
            rounds: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
            for r in range(args.rounds):
                for name, tree in trees.items():
                    rounds[name].append(run_tree(tree, args.calls, args.block))
                print(f"round {r + 1}/{args.rounds}", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(before)], cwd=ROOT, check=False)
    summary: dict[str, dict[str, Any]] = {}
    for name, rs in rounds.items():
        models = list(rs[0]["median_ms"])
        ms = {m: float(np.median([r["median_ms"][m] for r in rs])) for m in models}
        per_step = {m: ms[m] / CHUNK / ms["MlpPolicy"] for m in models if m != "MlpPolicy"}
        summary[name] = dict(median_ms=ms, per_sim_step_vs_mlp=per_step, checksums=[r["checksum"] for r in rs])
    same = len({c for s in summary.values() for c in s["checksums"]}) == 1
    after, before_ms = summary["after"]["median_ms"], summary["before"]["median_ms"]
    result = dict(
        protocol=dict(env=ENV_ID, before=args.before, before_commit=rev.stdout.strip(), after_commit=git_commit(),
                      rounds=args.rounds,
                      calls=args.calls, block=args.block, threads=1),
        trees=summary,
        after_over_before={m: after[m] / before_ms[m] for m in after},
        same_sampled_actions=same,
    )  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    for name, s in summary.items():
        print(name, {m: round(v, 4) for m, v in s["median_ms"].items()},
              "per sim step vs MlpPolicy", {m: round(v, 3) for m, v in s["per_sim_step_vs_mlp"].items()})  # fmt: skip
    ratios = {m: round(after[m] / before_ms[m], 3) for m in after}
    print("after / before", ratios, "same actions", same)


if __name__ == "__main__":
    main()
