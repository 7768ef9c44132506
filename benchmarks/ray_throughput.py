"""RayVecEnv against ShardedVecEnv on this machine: whole ``learn()`` throughput at K = 2, and a round trip's cost.

1. ``learn()`` and rollout throughput (``benchmarks/rollout_throughput.py``'s ``measure``: reach-v3, 16 envs in two
   shards, one warm-up rollout, then one timed rollout and one timed ``learn()`` update of ``--decisions``) for
   ``sharded16-t1``, ``ray16-t1``, ``sharded16-t2``, ``ray16-t2``; ratios against the ShardedVecEnv of the same
   torch threads.
2. The cost of one round trip, what a step adds per shard beyond its simulation: ``--trips`` calls of a no-op
   command (``get_attr`` of one env's ``spec``) through each transport, on one shard of one TargetChunk env; ms per
   call. A step pays one such trip per shard, in parallel over the shards, so on N machines a decision costs about
   ``policy + max(shard simulation) + trip``.

It starts a local Ray, so it runs itself again in a private network namespace (``sb3_dvla.loopback``). One script
run, nothing else on the machine.

    python benchmarks/ray_throughput.py [--decisions 2048] [--trips 2000]

Writes benchmarks/results/ray_throughput.json and .md.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from common import RESULTS, machine  # benchmarks/common.py
from rollout_throughput import measure  # benchmarks/rollout_throughput.py
from stable_baselines3.common.env_util import make_vec_env

from sb3_dvla import RayVecEnv, ShardedVecEnv
from sb3_dvla.loopback import reexec_isolated

LAYOUTS = (("sharded16-t1", "ray16-t1"), ("sharded16-t2", "ray16-t2"))  # (baseline, Ray) at the same threads


def round_trip_ms(vec_env_cls: Any, trips: int) -> float:
    """ms per no-op call to one shard of one env through ``vec_env_cls`` (``n_workers=1``)."""
    venv = make_vec_env("sb3_dvla/TargetChunk-v0", n_envs=1, seed=0, vec_env_cls=vec_env_cls,
                        vec_env_kwargs=dict(n_workers=1))  # fmt: skip
    venv.get_attr("spec")
    start = time.perf_counter()
    for _ in range(trips):
        venv.get_attr("spec")
    ms = (time.perf_counter() - start) / trips * 1e3
    venv.close()
    return round(ms, 3)


def markdown(record: dict) -> str:
    lines = [
        f"# RayVecEnv vs ShardedVecEnv ({record['env']}, K = 2, {record['decisions']} decisions per measurement; "
        "benchmarks/ray_throughput.py)",
        "",
        f"{record['protocol']} Machine: {record['machine']}.",
        "",
        "| layout | rollout sim steps/s | learn() sim steps/s | learn() x ShardedVecEnv (same threads) |",
        "|---|---|---|---|",
    ]
    for r in record["rows"]:
        ratio = "-" if r["learn_x_sharded"] is None else f"{r['learn_x_sharded']:.2f}"
        lines.append(f"| {r['layout']} | {r['rollout_sim_steps_per_s']:.0f} | {r['learn_sim_steps_per_s']:.0f} | "
                     f"{ratio} |")  # fmt: skip
    trip = record["round_trip_ms"]
    extra = trip["ray"] - trip["sharded"]
    lines += ["", f"One round trip to a shard (no-op call, {record['trips']} calls): ShardedVecEnv (pipe) "
              f"{trip['sharded']:.3f} ms, RayVecEnv (actor call + ray.get) {trip['ray']:.3f} ms: Ray adds "
              f"{extra:.3f} ms per step, paid once per step in parallel over the shards."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--decisions", type=int, default=2048)
    parser.add_argument("--trips", type=int, default=2000)
    args = parser.parse_args()
    reexec_isolated()
    rows = []
    for baseline, ray_layout in LAYOUTS:
        base_rates, ray_rates = measure(baseline, 2, args.decisions), measure(ray_layout, 2, args.decisions)
        ratio = round(ray_rates["learn_sim_steps_per_s"] / base_rates["learn_sim_steps_per_s"], 3)
        base = {"layout": baseline, **base_rates, "learn_x_sharded": None}
        ray = {"layout": ray_layout, **ray_rates, "learn_x_sharded": ratio}
        rows += [base, ray]
        print(base, ray, flush=True)
    trips = {"sharded": round_trip_ms(ShardedVecEnv, args.trips), "ray": round_trip_ms(RayVecEnv, args.trips)}
    print(trips, flush=True)
    protocol = (
        "Each layout: one warm-up rollout, then one timed rollout and one timed learn() update; the "
        "layouts alternate (ShardedVecEnv then RayVecEnv at 1, then 2 torch threads)."
    )
    record = dict(env="sb3_dvla/MetaWorld-reach-v3", decisions=args.decisions, trips=args.trips, rows=rows,
                  round_trip_ms=trips, machine=machine(), protocol=protocol)  # fmt: skip
    (RESULTS / "ray_throughput.json").write_text(json.dumps(record, indent=1))
    (RESULTS / "ray_throughput.md").write_text(markdown(record))
    print((RESULTS / "ray_throughput.md").read_text())


if __name__ == "__main__":
    main()
