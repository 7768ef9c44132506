"""EnvPool's C++ Meta-World against Farama's, on the same variations (issue 50's verification).

Farama's env is made to place EnvPool's variations (``sb3_dvla.envs.envpool_variations``: EnvPool's variation
``(e, k)`` is the ``k``-th reset of the ``std::mt19937`` seeded ``e``), so every comparison is episode by episode:

- ``--part experts`` (all 50 tasks, ``--episodes`` each, env seeds = the first seeds of the validation pool,
  per-step envs, dense reward so that episodes run the full 500 steps):
  - **variation**: the first observation's positions (the 39 floats without the object quaternions 7–10, 25–28)
    on both simulators, max |Δ|;
  - **same actions**: Meta-World's scripted policy acts on EnvPool's observation and both simulators execute its
    action: max |Δ| of the positions and of the whole observation along the episode;
  - **closed loop**: the policy drives each simulator on its own observations: success at any step and at the
    end, per simulator, and the episodes whose any-step success differs.
- ``--part streams`` (all 50 tasks): the first ``--resets`` resets of one stream (env seed = the validation
  pool's first), on one EnvPool sub-env and on Farama's env following it: max |Δ| of the positions per reset
  index ``k`` (the expert part starts every episode at ``k = 0``);
- ``--part mt10`` (the MT10 defaults SFT zips of ``benchmarks/results/sft/defaults/``): the harness
  (``evaluate_model``, K = 2 greedy, validation pool, ``--mt10-episodes`` per task, 10 envs, seed 0) with
  ``backend="envpool"`` and ``backend="metaworld+envpool-variations"``: the same variations in the same slots, so
  the outcomes pair; per task and pooled, the paired difference and its standard error.

    python benchmarks/envpool_verify.py --part experts [--episodes 10] [--tasks reach-v3,...]
    python benchmarks/envpool_verify.py --part streams [--resets 6]
    python benchmarks/envpool_verify.py --part mt10 [--mt10-episodes 50]

Writes ``results/envpool_verify.json`` (each part replaces its own section) and its page ``envpool_verify.md``.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
from common import RESULTS, SFT_RESULTS, machine  # benchmarks/common.py

from sb3_dvla.envs.envpool_variations import positions

STEPS = 500
NAME = "envpool_verify"
MT10_MODELS = ("MetaWorld-MT10-v3-10demos", "MetaWorld-MT10-v3-50demos")


def episode(task: str, env_seed: int) -> dict[str, Any]:
    """One variation on both simulators: same-action differences and each simulator's closed-loop success."""
    from sb3_dvla import EnvPoolVecEnv
    from sb3_dvla.envs.envpool_variations import farama_following
    from sb3_dvla.experts.metaworld import MetaWorldExpert

    expert = MetaWorldExpert([task])

    def pool_env() -> Any:  # its reset / step give arrays here (VecEnvObs is wider)
        env = EnvPoolVecEnv(task, chunk_size=None, reward="dense", seed_pool=[env_seed], num_threads=1)
        env.seed(0)
        return env

    def farama() -> Any:
        return farama_following(task, env_seed, chunk_size=None, reward="dense", episode_steps=STEPS)

    pool, oracle = pool_env(), farama()
    a, b = pool.reset()[0], oracle.reset(seed=0)[0]
    start = float(np.abs(positions(a) - positions(b)).max())
    pos_diff, obs_diff = start, float(np.abs(a - b).max())
    for _ in range(STEPS):
        action = np.clip(expert.act(a), -1, 1).astype(np.float32)
        obs, _, dones, infos = pool.step(action[None])
        a = infos[0]["terminal_observation"] if dones[0] else obs[0]  # the 500th step truncates (then auto-resets)
        b = oracle.step(action)[0]
        pos_diff = max(pos_diff, float(np.abs(positions(a) - positions(b)).max()))
        obs_diff = max(obs_diff, float(np.abs(a - b).max()))
    pool.close()

    def closed_loop(reset: Any, step: Any) -> tuple[bool, bool]:
        obs, succeeded, flag = reset(), False, False
        for _ in range(STEPS):
            obs, flag = step(np.clip(expert.act(obs), -1, 1).astype(np.float32))
            succeeded |= flag
        return succeeded, flag

    pool = pool_env()

    def pool_step(action: np.ndarray) -> tuple[np.ndarray, bool]:
        obs, _, _, infos = pool.step(action[None])
        return obs[0], bool(infos[0]["is_success"])

    on_pool = closed_loop(lambda: pool.reset()[0], pool_step)
    pool.close()
    oracle = farama()

    def farama_step(action: np.ndarray) -> tuple[np.ndarray, bool]:
        obs, _, _, _, info = oracle.step(action)
        return obs, bool(info["is_success"])

    on_farama = closed_loop(lambda: oracle.reset(seed=0)[0], farama_step)
    return dict(env_seed=env_seed, reset_pos_diff=start, same_action_pos_diff=pos_diff,
                same_action_obs_diff=obs_diff, envpool_any=on_pool[0], envpool_end=on_pool[1],
                farama_any=on_farama[0], farama_end=on_farama[1])  # fmt: skip


def experts(tasks: list[str], episodes: int) -> dict[str, Any]:
    from sb3_dvla.envs.seeding import NAMED_POOLS

    seeds = NAMED_POOLS["validation"][:episodes]
    rows = {}
    for task in tasks:
        start = time.perf_counter()
        eps = [episode(task, int(s)) for s in seeds]
        rows[task] = dict(
            episodes=len(eps),
            reset_pos_diff=max(e["reset_pos_diff"] for e in eps),
            same_action_pos_diff=max(e["same_action_pos_diff"] for e in eps),
            same_action_obs_diff=max(e["same_action_obs_diff"] for e in eps),
            envpool_any=float(np.mean([e["envpool_any"] for e in eps])),
            farama_any=float(np.mean([e["farama_any"] for e in eps])),
            envpool_end=float(np.mean([e["envpool_end"] for e in eps])),
            farama_end=float(np.mean([e["farama_end"] for e in eps])),
            any_disagree=int(sum(e["envpool_any"] != e["farama_any"] for e in eps)),
            seconds=round(time.perf_counter() - start, 1),
        )
        print(task, rows[task], flush=True)
    return dict(episodes=episodes, env_seeds=f"validation pool, first {episodes}", tasks=rows)


def streams(tasks: list[str], resets: int) -> dict[str, Any]:
    """Per task, max |Δ| of the first observation's positions at each of the stream's first ``resets`` resets."""
    from sb3_dvla import EnvPoolVecEnv
    from sb3_dvla.envs.envpool_variations import farama_following
    from sb3_dvla.envs.seeding import NAMED_POOLS

    seed = int(NAMED_POOLS["validation"][0])
    rows = {}
    for task in tasks:
        pool: Any = EnvPoolVecEnv(task, chunk_size=None, seed_pool=[seed], num_threads=1)
        pool.seed(0)
        oracle = farama_following(task, seed, chunk_size=None, reward="dense", episode_steps=STEPS)
        diffs = [float(np.abs(positions(pool.reset()[0]) - positions(oracle.reset(seed=0)[0])).max())]
        for _ in range(resets - 1):
            pool._reset_ids(np.arange(1))
            diffs.append(float(np.abs(positions(pool._observations()[0]) - positions(oracle.reset()[0])).max()))
        pool.close()
        rows[task] = diffs
        print(task, [f"{d:.1e}" for d in diffs], flush=True)
    return dict(env_seed=seed, resets=resets, tasks=rows)


def mt10(episodes: int) -> dict[str, Any]:
    from stable_baselines3 import PPO

    from sb3_dvla.evaluation import TaskUnit, evaluate_model, paired_difference

    out = {}
    for name in MT10_MODELS:
        model = PPO.load(SFT_RESULTS / "defaults" / f"{name}.zip", device="cpu")
        units = [TaskUnit("sb3_dvla/MetaWorld-MT10-v3", t) for t in range(10)]
        rows, seconds = {}, {}
        for backend in ("envpool", "metaworld+envpool-variations"):
            start = time.perf_counter()
            rows[backend] = evaluate_model(model, units, [2], episodes, modes=["deterministic"], n_envs=10, seed=0,
                                           backend=backend)  # fmt: skip
            seconds[backend] = round(time.perf_counter() - start, 1)
        tasks: list[dict[str, Any]] = []
        for a, b in zip(rows["metaworld+envpool-variations"], rows["envpool"], strict=True):
            diff, se = paired_difference(a, b)
            tasks.append(dict(task=a.task, farama=a.success_rate, envpool=b.success_rate, diff=diff, se=se,
                              farama_outcomes=a.outcomes, envpool_outcomes=b.outcomes))  # fmt: skip
        fa = np.array([int(c) for t in tasks for c in t["farama_outcomes"]])
        en = np.array([int(c) for t in tasks for c in t["envpool_outcomes"]])
        pooled = dict(farama=float(fa.mean()), envpool=float(en.mean()), diff=float((en - fa).mean()),
                      se=float(np.std(en - fa, ddof=1) / np.sqrt(len(fa))) if len(fa) > 1 else 0.0,
                      episodes=len(fa), differing=int((en != fa).sum()))  # fmt: skip
        out[name] = dict(tasks=tasks, pooled=pooled, seconds=seconds)
        print(name, pooled, seconds, flush=True)
    return dict(episodes_per_task=episodes, k=2, mode="greedy", pool="validation", n_envs=10, seed=0, models=out)


def markdown(record: dict) -> str:
    """The verification page: the 50-task table and the paired MT10 evaluation."""
    lines = ["# EnvPool's Meta-World against Farama's, on the same variations", "",
             "Generated by `benchmarks/envpool_verify.py` (envpool "
             f"{record.get('envpool', '?')}, metaworld {record.get('metaworld', '?')}). Farama's env places "
             "EnvPool's variations (`sb3_dvla.envs.envpool_variations`), so every row compares the same episodes.",
             ""]  # fmt: skip
    part = record.get("experts")
    if part:
        rows = part["tasks"]
        agree = sum(r["any_disagree"] == 0 for r in rows.values())
        close = [t for t, r in rows.items() if r["same_action_pos_diff"] <= 1e-2]
        lines += [
            f"## Scripted experts, {len(rows)} tasks, {part['episodes']} episodes each ({part['env_seeds']})", "",
            "*variation*: max |Δ| of the first observation's positions (the object quaternions left out); *same "
            "actions*: the expert acts on EnvPool's observation and both simulators execute it, max |Δ| along the "
            "500 steps (positions; whole observation); *closed loop*: the expert drives each simulator on its own "
            "observations, success at any step and at the end.", "",
            f"Any-step success agrees on every episode in {agree} of {len(rows)} tasks; the same-action positions "
            f"stay within 0.01 in {len(close)}.", "",
            "| task | variation Δ | same-action Δ (positions) | same-action Δ (obs) | any: EnvPool | any: Farama "
            "| end: EnvPool | end: Farama | episodes differing |",
            "|---|---|---|---|---|---|---|---|---|",
        ]  # fmt: skip
        lines += [f"| {t} | {r['reset_pos_diff']:.1e} | {r['same_action_pos_diff']:.1e} | "
                  f"{r['same_action_obs_diff']:.1e} | {r['envpool_any']:.2f} | {r['farama_any']:.2f} | "
                  f"{r['envpool_end']:.2f} | {r['farama_end']:.2f} | {r['any_disagree']} |"
                  for t, r in rows.items()]  # fmt: skip
        lines.append("")
    part = record.get("streams")
    if part:
        rows = part["tasks"]
        same = [t for t, d in rows.items() if max(d) <= 1e-3]
        lines += [f"## Variations along one stream ({part['resets']} resets, env seed {part['env_seed']})", "",
                  "A training sub-env meets its stream's later resets, not only the first: max |Δ| of the first "
                  f"observation's positions at reset k = 0 .. {part['resets'] - 1}. Within 1e-3 at every reset: "
                  f"{len(same)} of {len(rows)} tasks.", "",
                  "| task | " + " | ".join(f"k = {k}" for k in range(part["resets"])) + " |",
                  "|---|" + "---|" * part["resets"]]  # fmt: skip
        lines += [f"| {t} | " + " | ".join(f"{d:.1e}" for d in diffs) + " |" for t, diffs in rows.items()]
        lines.append("")
    part = record.get("mt10")
    if part:
        lines += [f"## MT10 SFT models on both simulators ({part['episodes_per_task']} episodes per task, K = "
                  f"{part['k']} {part['mode']}, {part['pool']} pool, {part['n_envs']} envs, seed {part['seed']})", "",
                  "The same variations in the same slots on both: the difference EnvPool - Farama is paired, "
                  "episode by episode.", ""]  # fmt: skip
        for name, model in part["models"].items():
            p = model["pooled"]
            lines += [f"### `{name}.zip`", "",
                      f"Pooled over {p['episodes']} episodes: Farama {p['farama']:.3f}, EnvPool {p['envpool']:.3f}, "
                      f"difference {p['diff']:+.3f} ± {p['se']:.3f} ({p['differing']} episodes differ). Wall time of "
                      f"the evaluation: EnvPool {model['seconds']['envpool']:.0f} s, Farama "
                      f"{model['seconds']['metaworld+envpool-variations']:.0f} s.", "",
                      "| task | Farama | EnvPool | difference ± se |", "|---|---|---|---|"]  # fmt: skip
            lines += [f"| {t['task']} | {t['farama']:.2f} | {t['envpool']:.2f} | {t['diff']:+.3f} ± {t['se']:.3f} |"
                      for t in model["tasks"]]  # fmt: skip
            lines.append("")
    return "\n".join(lines)


def main() -> None:
    from importlib.metadata import version

    from sb3_dvla.envs.metaworld import TASKS

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--part", choices=("experts", "streams", "mt10"), required=True)
    parser.add_argument("--resets", type=int, default=6)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--mt10-episodes", type=int, default=50)
    parser.add_argument("--tasks", default=None, help="comma separated (default: all 50)")
    args = parser.parse_args()
    path = RESULTS / f"{NAME}.json"
    record = json.loads(path.read_text()) if path.exists() else {}
    tasks = args.tasks.split(",") if args.tasks else list(TASKS)
    if args.part == "experts":
        record["experts"] = experts(tasks, args.episodes)
    elif args.part == "streams":
        record["streams"] = streams(tasks, args.resets)
    else:
        record["mt10"] = mt10(args.mt10_episodes)
    record |= dict(envpool=version("envpool"), metaworld=version("metaworld"), machine=machine())
    path.write_text(json.dumps(record, indent=1))
    text = markdown(record)
    (RESULTS / f"{NAME}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
