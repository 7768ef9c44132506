"""Where a single-task SFT model and the continuous BC anchor err: on the expert's states, or off them.

For each model (DVLA SFT zips and BC anchors of ``benchmarks/sft_sweep.py``, on one Meta-World task):

- **on the expert's states**: the scripted expert runs ``--episodes`` episodes from evaluation-pool goals the demos
  never held (reset seeds ``2000 + i``, one step at a time); each model predicts a chunk at every visited state and
  the error is ``mean |â_0 − a*|`` per action dimension (x, y, z), the chunk's first action against the expert's;
- **on its own states**: the model runs ``--episodes`` evaluation-pool episodes (reset seeds ``1000 + i``, chunks of
  8 executed open-loop, greedy, K = 2 for DVLA); for each failed episode, the closest the Meta-World success
  distance came (``info["near_object"]``, success at ``<= 0.05``), the goal height and the model's and the expert's
  action at the last chunk start.

Writes ``<out>/off_manifold.json`` and prints a summary.

    python benchmarks/probes/sft_off_manifold.py --task reach-v3 \
        --models reach-v3-soft2-min4000.zip,reach-v3-bc.pt,reach-v3-200demos-soft2.zip,reach-v3-200demos-bc.pt
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import gymnasium as gym
import numpy as np
import torch as th
from common import RESULTS  # benchmarks/common.py


def load_agent(path: Path) -> Any:
    """A BC anchor (``.pt``) or a DVLA model zip, both with SB3's ``predict``."""
    from stable_baselines3 import PPO

    from sb3_dvla.bc import load_bc

    return load_bc(path) if path.suffix == ".pt" else PPO.load(path, device="cpu")


def expert_states(env_id: str, episodes: int) -> tuple[np.ndarray, np.ndarray]:
    """``(N, obs)`` states and ``(N, D)`` actions of the scripted expert on evaluation-pool reset seeds 2000+."""
    from sb3_dvla.experts import make_expert

    env, expert = gym.make(env_id, seed_pool="eval", chunk_size=1), make_expert(env_id)
    states, actions = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=2000 + i)
        expert.reset()
        while True:
            action = np.asarray(expert.act(obs), dtype=np.float32)
            states.append(obs)
            actions.append(action)
            obs, _, terminated, truncated, _ = env.step(action[None])
            if terminated or truncated:
                break
    env.close()
    return np.asarray(states, dtype=np.float32), np.asarray(actions)


def first_actions(agent: Any, states: np.ndarray) -> np.ndarray:
    """``(N, D)`` first action of each predicted chunk (greedy), in batches of 256."""
    return np.concatenate(
        [
            np.asarray(agent.predict(states[i : i + 256], deterministic=True)[0])[:, 0]
            for i in range(0, len(states), 256)
        ]
    )


def own_failures(agent: Any, env_id: str, episodes: int) -> dict[str, Any]:
    """Success rate and, per failed episode, the closest success distance, the goal and the last actions."""
    from sb3_dvla.experts import make_expert

    env, expert = gym.make(env_id, seed_pool="eval", chunk_size=8), make_expert(env_id)
    failures, successes = [], 0
    for i in range(episodes):
        obs, _ = env.reset(seed=1000 + i)
        closest, start = np.inf, obs
        while True:
            start = obs
            chunk = np.asarray(agent.predict(obs, deterministic=True)[0])
            obs, _, terminated, truncated, info = env.step(chunk)
            closest = min(closest, float(info["near_object"]))
            if terminated or truncated:
                break
        if terminated:
            successes += 1
            continue
        expert.reset()
        failures.append(
            dict(
                episode=i,
                closest=round(closest, 4),
                goal=np.round(start[-3:].astype(np.float64), 3).tolist(),
                model_action=np.round(chunk[0, :3].astype(np.float64), 2).tolist(),
                expert_action=np.round(np.asarray(expert.act(start), dtype=np.float64)[:3], 2).tolist(),
            )
        )
    env.close()
    return dict(success_rate=successes / episodes, failures=failures)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="reach-v3")
    parser.add_argument("--models", required=True, help="comma-separated files under <sweep>/models")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--sweep", default=str(RESULTS / "sft_sweep"))
    args = parser.parse_args()
    th.set_num_threads(1)
    import sb3_dvla  # noqa: F401  (registers the env ids)

    env_id = f"sb3_dvla/MetaWorld-{args.task}"
    states, actions = expert_states(env_id, args.episodes)
    record: dict[str, Any] = dict(task=args.task, episodes=args.episodes, expert_states=len(states), models={})
    for name in args.models.split(","):
        agent = load_agent(Path(args.sweep) / "models" / name)
        error = np.abs(first_actions(agent, states)[:, :3] - actions[:, :3]).mean(axis=0).astype(np.float64)
        row = dict(expert_state_error_xyz=np.round(error, 4).tolist(), **own_failures(agent, env_id, args.episodes))
        record["models"][name] = row
        closest = [f["closest"] for f in row["failures"]]
        print(f"{name}: error on expert states (x, y, z) {row['expert_state_error_xyz']}, own success "
              f"{row['success_rate']:.2f}, failures' closest distance {sorted(closest)}", flush=True)  # fmt: skip
    out = Path(args.sweep) / "off_manifold.json"
    out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
