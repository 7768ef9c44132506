"""The SFT start's success on the very episodes an RL run was evaluated on, for paired differences.

``paired_difference(sft_row, rl_row)`` needs both models' per-episode outcomes on the same episodes: the same task
unit, K, decoding mode and episode count under the shared harness (``sb3_dvla.evaluation``: evaluation pool,
10 envs, seed 0; every (K, mode) is reseeded, so the episodes do not depend on what else was evaluated). For each
row of an RL run, :func:`sft_rows_for` returns the SFT zip's row with those keys:

1. from the SFT folder's published ``eval.json`` (``benchmarks/sft_results.py``), when it holds that row with
   outcomes;
2. else from ``benchmarks/results/rl/sft_pairs/<model>/<task>-k<K>-<episodes>.json`` (committed: a few kB);
3. else evaluated now, with the same harness and protocol, and written there.

The start may also be a continuous BC anchor (``sb3-dvla bc``, a ``.pt`` file: the start of the BC-initialised
Gaussian runs), evaluated with the same harness on chunks of its length; it is deterministic, so its sampled row
is its greedy one.

``python benchmarks/sft_pairs.py SFT.zip --env sb3_dvla/MetaWorld-MT10-v3 --fixed-task 1 --k 2 --episodes 200``
fills one entry by hand.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from dataclasses import asdict
from pathlib import Path

from common import RL_RESULTS, ROOT  # benchmarks/common.py

from sb3_dvla.evaluation import MODES, EvalRow, TaskUnit

PAIRS = RL_RESULTS / "sft_pairs"
Key = tuple[str, int, str, int]  # task, K, mode, episodes


def _key(row: EvalRow | dict) -> Key:
    r = asdict(row) if isinstance(row, EvalRow) else row
    return r["task"], int(r["denoising_steps"]), r["mode"], int(r["episodes"])


def _published(sft: Path) -> dict[Key, EvalRow]:
    path = sft.with_suffix("") / "eval.json"
    rows = json.loads(path.read_text())["rows"] if path.exists() else []
    return {_key(r): EvalRow(**r) for r in rows if r.get("outcomes")}


def _entry(sft: Path, task: str, k: int, episodes: int, pairs: Path) -> Path:
    return pairs / sft.stem / f"{task.replace('/', '_')}-k{k}-{episodes}.json"


def evaluate_sft(sft: Path, row: EvalRow, pairs: Path = PAIRS) -> list[EvalRow]:
    """Evaluate the SFT zip on ``row``'s task unit at its K and episodes (both modes) and store the entry."""
    import torch as th
    from stable_baselines3 import PPO

    from sb3_dvla.evaluation import evaluate_model

    th.set_num_threads(1)
    unit = TaskUnit(row.env_id, row.fixed_task)
    if sft.suffix == ".pt":  # a BC anchor: the start of a BC-initialised Gaussian run (K 0)
        from sb3_dvla.bc import load_bc
        from sb3_dvla.evaluation import evaluate_units

        agent = load_bc(sft)
        rows = evaluate_units(lambda _k: agent, [unit], [row.denoising_steps], row.episodes, modes=MODES, n_envs=10,
                              seed=0, chunk_size=agent.chunk_size)  # fmt: skip
    else:
        model = PPO.load(sft, device="cpu")
        rows = evaluate_model(model, [unit], [row.denoising_steps], row.episodes, modes=MODES, n_envs=10, seed=0)
    path = _entry(sft, row.task, row.denoising_steps, row.episodes, pairs)
    path.parent.mkdir(parents=True, exist_ok=True)
    name = str(sft.relative_to(ROOT)) if sft.is_relative_to(ROOT) else str(sft)
    record = dict(sft=name, protocol="sb3_dvla.evaluation, eval pool, 10 envs, seed 0",
                  rows=[asdict(r) for r in rows])  # fmt: skip
    with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False) as tmp:  # two workers may write it
        tmp.write(json.dumps(record, indent=1))
    os.replace(tmp.name, path)
    return rows


def sft_rows_for(sft: Path, rl_rows: list[EvalRow], pairs: Path = PAIRS, evaluate: bool = True) -> list[EvalRow]:
    """The SFT zip's (or BC anchor's) row for every row of ``rl_rows`` (same task, K, mode, episodes), in order.

    :param evaluate: evaluate what neither the published ``eval.json`` nor the stored entries hold; else skip it.
    """
    found = _published(sft)
    out = []
    for row in rl_rows:
        key = _key(row)
        if key not in found:
            entry = _entry(sft, row.task, row.denoising_steps, row.episodes, pairs)
            if entry.exists():
                stored = json.loads(entry.read_text())
                if (ROOT / stored["sft"]).resolve() != sft.resolve():
                    raise ValueError(f"{entry} holds the rows of {stored['sft']}, not of {sft}: two starts share the "
                                     "file name; rename one of them")  # fmt: skip
                found |= {_key(r): EvalRow(**r) for r in stored["rows"]}
            elif evaluate:
                found |= {_key(r): r for r in evaluate_sft(sft, row, pairs)}
        if key in found:
            out.append(found[key])
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sft", type=Path)
    parser.add_argument("--env", required=True, help="e.g. sb3_dvla/MetaWorld-MT10-v3")
    parser.add_argument("--fixed-task", type=int, default=None, help="the task index of an MT10 / MT50 id")
    parser.add_argument("--k", type=int, required=True)
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    unit = TaskUnit(args.env, args.fixed_task)
    probe = EvalRow(unit.name, unit.env_id, unit.fixed_task, args.k, MODES[0], args.episodes, 0, 0.0, 0.0, 0.0)
    for r in sft_rows_for(args.sft.resolve(), [probe]):
        print(f"{r.task} K={r.denoising_steps} {r.mode}: {r.success_rate:.3f} ({r.episodes} episodes)")
