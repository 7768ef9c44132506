"""Why a from-scratch Gaussian on reach-v3 can fail greedy where its samples succeed: a fixed point of the mean.

For each run (default: the three ``hl-gauss-reach-dense-s*`` seeds of ``rl_results.py --only headline``), the final
``PPO("MlpPolicy")`` plays ``--episodes`` episodes of reach-v3 on one env of the evaluation seed pool, seeded 0
(:func:`sb3_dvla.evaluation.make_eval_env`), greedy (the mean ``μ(s)``) and sampled (``μ(s) + σ ε``). Per episode
it keeps the hand-goal distance ``d_t = ‖x_hand − x_goal‖`` (Meta-World's observation: hand ``[0:3]``, goal
``[36:39]``; success is ``d_t ≤ 0.05``) and the norm of the position part of the action ``‖a_xyz‖`` (clipped to the
action box, as the env applies it; Meta-World moves the hand's mocap by ``a_xyz / 100`` metres a step). A failed
episode is *stalled* when over its last ``W = 50`` steps its distance to the goal changes by less than 1 mm
(``max d − min d``) while ``d`` stays above 0.05; with ``‖a_xyz‖`` near 0 too, the greedy policy sits at a point
where ``μ_xyz(s) ≈ 0`` short of the goal, which the noise ``σ ε`` of a sampled policy can leave.

The model is the copy ``rl_results.py`` commits under ``results/rl/models/`` (optimizer state dropped), so a
fresh clone reruns this.

    python benchmarks/probes/greedy_stall.py                      # writes results/rl/greedy_stall.json

The episodes are this script's own (one env, seeded once), not the harness's 200 of the headline page.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
from common import RL_RESULTS, machine  # benchmarks/common.py
from experiments import committed_model

ENV = "sb3_dvla/MetaWorld-reach-v3"
RUNS = ["hl-gauss-reach-dense-s0", "hl-gauss-reach-dense-s1", "hl-gauss-reach-dense-s2"]
HAND, GOAL = slice(0, 3), slice(36, 39)  # Meta-World v3 observation layout
SUCCESS_RADIUS = 0.05
WINDOW = 50
STILL = 1e-3  # metres: the most the hand-goal distance may change over the window
OUT = RL_RESULTS / "greedy_stall.json"


def play(model: Any, deterministic: bool, episodes: int) -> list[dict]:
    """``episodes`` episodes of one seeded eval env; per episode its success, length and the stall measures."""
    from gymnasium.spaces import Box

    from sb3_dvla.evaluation import TaskUnit, make_eval_env

    venv = make_eval_env(TaskUnit(ENV, None), 1, 0, None)
    assert isinstance(venv.action_space, Box)
    low, high = venv.action_space.low[:3], venv.action_space.high[:3]
    obs = np.asarray(venv.reset())  # (1, 39)
    out: list[dict] = []
    dist: list[float] = []
    push: list[float] = []
    while len(out) < episodes:
        action, _ = model.predict(obs, deterministic=deterministic)
        dist.append(float(np.linalg.norm(obs[0, HAND] - obs[0, GOAL])))  # (1, 39) -> scalar
        push.append(float(np.linalg.norm(np.clip(action[0, :3], low, high))))
        next_obs, _, done, info = venv.step(action)
        obs = np.asarray(next_obs)
        if done[0]:  # success as the harness counts it: the episode's final info["is_success"]
            tail = dist[-WINDOW:]
            out.append(
                dict(
                    success=bool(info[0]["is_success"]),
                    steps=len(dist),
                    min_distance=round(min(dist), 4),
                    final_distance=round(dist[-1], 4),
                    tail_distance_change=round(max(tail) - min(tail), 5),
                    tail_action_norm=round(float(np.mean(push[-WINDOW:])), 4),
                )
            )
            dist, push = [], []
    venv.close()
    return out


def summary(episodes: list[dict]) -> dict:
    """Success rate, and among the failures how many stalled, how far from the goal, pushing how hard."""
    failed = [e for e in episodes if not e["success"]]
    stalled = [e for e in failed if e["tail_distance_change"] < STILL and e["final_distance"] > SUCCESS_RADIUS]
    row: dict[str, Any] = dict(
        episodes=len(episodes),
        success_rate=round(float(np.mean([e["success"] for e in episodes])), 3),
        failures=len(failed),
        stalled=len(stalled),
    )
    if stalled:
        row["stalled_distance"] = [min(e["final_distance"] for e in stalled), max(e["final_distance"] for e in stalled)]
        row["stalled_action_norm_max"] = max(e["tail_action_norm"] for e in stalled)
    if failed:
        row["failed_tail_distance_change_max"] = max(e["tail_distance_change"] for e in failed)
    return row


def main() -> None:
    import torch as th
    from stable_baselines3 import PPO

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", default=",".join(RUNS))
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    th.set_num_threads(1)
    result: dict[str, Any] = dict(
        env=ENV, episodes=args.episodes, window=WINDOW, still_metres=STILL, machine=machine(), runs={}
    )
    for name in args.runs.split(","):
        path = committed_model(name)
        if not path.exists():
            raise FileNotFoundError(f"{path} is missing: run `rl_results.py --only headline --names {name}` first")
        model = PPO.load(path, device="cpu")
        rows = {}
        for mode, deterministic in (("greedy", True), ("sampled", False)):
            th.manual_seed(0)  # the sampled actions' noise
            rows[mode] = summary(play(model, deterministic, args.episodes))
            print(name, mode, rows[mode], flush=True)
        result["runs"][name] = dict(model=str(path.relative_to(RL_RESULTS)), std=_std(model), **rows)
    OUT.write_text(json.dumps(result, indent=1) + "\n")
    print("wrote", OUT)


def _std(model: Any) -> list[float]:
    """The policy's state-independent action std ``σ = exp(log_std)`` per action dimension."""
    return [round(float(s), 4) for s in model.policy.log_std.exp().detach()]


if __name__ == "__main__":
    main()
