"""Decoding variants of one DVLA model on the same evaluation episodes: which noise greedy decoding misses.

After RL the sampled policy can beat its own greedy decode (reach-v3 paper-group: 0.92 sampled vs 0.82 greedy).
Greedy decoding drops two noises at once (``sb3_dvla.diffusion.sampler``): the token draw (argmax instead of
``x̂ ~ p``) and the position choice (the ``n`` most confident positions instead of Gumbel-top-k). This script
separates them, on the evaluation pool with the shared harness (same seed, so every variant sees the same
episodes):

- ``greedy``: ``deterministic=True``;
- ``sampled``: ``T = 1``, ``τ_c = 1`` (what PPO optimises);
- ``sampled-T<t>``: token temperature ``t``, ``τ_c = 1`` (low ``t``: nearly argmax tokens, positions still
  drawn, ranked by a sharpened confidence);
- ``tokens-sampled-positions-greedy``: ``T = 1``, ``τ_c = 0`` (drawn tokens, most-confident positions).

Paired differences against ``greedy`` use ``paired_difference`` on the same episodes.

    python benchmarks/probes/decoding.py MODEL.zip --env sb3_dvla/MetaWorld-reach-v3 [--episodes 200] [--name NAME]

Writes ``benchmarks/results/decoding/<name>.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import torch as th
from common import RESULTS  # benchmarks/common.py

VARIANTS: dict[str, tuple[bool, float, float]] = {  # name: (deterministic, T, τ_c)
    "greedy": (True, 1.0, 1.0),
    "sampled": (False, 1.0, 1.0),
    "sampled-T0.5": (False, 0.5, 1.0),
    "sampled-T0.2": (False, 0.2, 1.0),
    "tokens-sampled-positions-greedy": (False, 1.0, 0.0),
}


def main() -> None:
    from stable_baselines3 import PPO

    from sb3_dvla import DVLAPolicy
    from sb3_dvla.evaluation import evaluate_units, paired_difference, task_units

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model")
    parser.add_argument("--env", required=True)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--name", default=None)
    args = parser.parse_args()
    th.set_num_threads(1)
    model = PPO.load(args.model, device="cpu")
    policy = model.policy
    assert isinstance(policy, DVLAPolicy), f"{args.model} is not a DVLAPolicy model"
    rows = {}
    for name, (deterministic, temperature, choice_temperature) in VARIANTS.items():
        policy.temperature, policy.choice_temperature = temperature, choice_temperature
        mode = "deterministic" if deterministic else "stochastic"
        (row,) = evaluate_units(
            lambda _k: model,
            task_units([args.env]),
            [policy.steps.for_task(None)],
            args.episodes,
            modes=[mode],
            n_envs=10,
            seed=0,
            chunk_size=policy.tokenizer.chunk_size,
        )
        rows[name] = row
        print(f"{name}: {row.success_rate:.3f}", flush=True)
    lines = ["| decoding | success | Δ vs greedy (± paired s.e.) |", "|---|---|---|"]
    record = {"model": args.model, "env": args.env, "episodes": args.episodes, "seed": 0, "variants": {}}
    for name, row in rows.items():
        diff, se = paired_difference(rows["greedy"], row)
        lines.append(f"| {name} | {row.success_rate:.3f} | {diff:+.3f} ± {se:.3f} |")
        record["variants"][name] = dict(  # type: ignore[index]
            success=row.success_rate, diff_vs_greedy=diff, se=se, outcomes=row.outcomes
        )
    print("\n".join(lines))
    out = RESULTS / "decoding"
    out.mkdir(parents=True, exist_ok=True)
    name = args.name or Path(args.model).stem
    (out / f"{name}.json").write_text(json.dumps(record, indent=1))
    (out / f"{name}.md").write_text(
        f"# Decoding variants: {name} on {args.env} ({args.episodes} evaluation episodes, seed 0; "
        "benchmarks/probes/decoding.py)\n\n" + "\n".join(lines) + "\n"
    )


if __name__ == "__main__":
    main()
