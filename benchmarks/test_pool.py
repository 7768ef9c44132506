"""The committed RL models, evaluated once on the untouched test seed pool (issue 49).

Every figure recorded before 2026-12-24 came from the validation pool (then called ``eval``), where choices were
also made (``select-k``, continuation rounds, temperatures). This script evaluates each run's committed model
(``benchmarks/results/rl/models/<run>.zip``) on the test pool with its record's own protocol: the same task units,
the same episodes per unit, 10 envs, seed 0, greedy and sampled, each task at the model's own ``K`` (Gaussian
baselines at their recorded chunking). The ledger ``results/test_pool/ledger.json``
(:class:`sb3_dvla.protocol.TestLedger`) refuses a second test-pool evaluation of any of these weights; an
evaluation cut off before its claim revealed nothing and runs again. One record per model:
``results/test_pool/runs/<run>.json``.

``--sft``: the starts of those runs instead, each once (``results/test_pool/sft/<its path under results, / as
__>.json``): SFT zips at K = 1, 2 and 4, BC anchors (``.pt``, the BC-initialised Gaussians' start) on chunks of
their length (K 0). One zip starts runs of different protocols (the MT10 10-demo zip: ten tasks at 50 episodes,
and two pinned tasks at 200), so it is evaluated at the largest: every task any of its runs has, the most episodes
any of them has, at K = 1, 2 and 4, both modes. A run of ``e`` episodes pairs with the first ``e / 10``
episodes of each of the 10 sub-envs (:func:`sb3_dvla.evaluation.first_episodes`): the seed pool draws each
sub-env's variations with its own RNG, seeded ``seed + i``, so the j-th episode of sub-env i is the same variation
whatever the total.

    python benchmarks/test_pool.py [--names hl-mt10-sft10-k2-s0,...] [--prefix hl-] [--sft]
    python benchmarks/test_pool.py --root benchmarks/results/reruns --names RUN   # -> results/test_pool/reruns/

``--sft --k 2``: only at those K (a pixel start at K = 1, 2, 4 is three times the rendering; the ledger then
refuses the other K for good).

``--root``: the runs of another ``rl_results.py --out`` root (records ``<root>/runs``, models ``<root>/models``),
recorded under ``results/test_pool/<root name>/``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch as th
from common import RESULTS, RL_RESULTS, ROOT, machine  # benchmarks/common.py

OUT = RESULTS / "test_pool"
MODES = ("deterministic", "stochastic")


def units_of(record: dict[str, Any]) -> tuple[list[Any], int]:
    """A run record's task units and its episodes per unit (as its validation-pool rows had them)."""
    from sb3_dvla.evaluation import TaskUnit

    units = list(dict.fromkeys(TaskUnit(r["env_id"], r["fixed_task"]) for r in record["rows"]))
    return units, int(record["rows"][0]["episodes"])


def start_file(path: str) -> Path:
    """Where a start's test-pool record goes: its path under ``benchmarks/results`` with ``/`` as ``__`` (two
    zips of one name in different folders stay apart)."""
    parts = Path(path).relative_to("benchmarks/results").with_suffix("").parts
    return OUT / "sft" / f"{'__'.join(parts)}.json"


def evaluate_run(record: dict[str, Any], ledger: Any, root: Path = RL_RESULTS) -> dict[str, Any]:
    """The run's committed model (``root/models``) on the test pool, with its record's protocol."""
    from stable_baselines3 import PPO

    from sb3_dvla import DVLAPolicy
    from sb3_dvla.evaluation import evaluate_model, evaluate_units

    name = record["run"]["name"]
    model = PPO.load(root / "models" / f"{name}.zip", device="cpu")
    units, episodes = units_of(record)
    kwargs: dict[str, Any] = dict(modes=MODES, n_envs=10, seed=0, pool="test")
    if isinstance(model.policy, DVLAPolicy):
        rows = evaluate_model(model, units, None, episodes, ledger=ledger, name=name, **kwargs)
    else:  # a Gaussian baseline at its recorded chunking (K: 0), under the ledger as evaluate_model puts a DVLA
        chunk = str(record["run"]["env_kwargs"].get("chunk_size", 8))
        with ledger.once(model, name):
            rows = evaluate_units(lambda _k: model, units, [0], episodes,
                                  chunk_size=None if chunk == "None" else int(chunk), **kwargs)  # fmt: skip
    return dict(run=name, group=record["run"]["group"], sft=record["run"].get("sft"), machine=machine(),
                rows=[asdict(r) for r in rows])  # fmt: skip


def sft_protocol(records: list[dict[str, Any]]) -> dict[str, tuple[list[Any], int]]:
    """Per start (SFT zip or BC anchor): the union of its runs' task units and the most episodes any of them has."""
    from experiments import start_of  # benchmarks/experiments.py

    found: dict[str, tuple[list[Any], int]] = {}
    for record in records:
        if not (start := start_of(record["run"])):
            continue
        sft = start[1]
        units, episodes = units_of(record)
        known, most = found.get(sft, ([], 0))
        found[sft] = (list(dict.fromkeys([*known, *units])), max(most, episodes))
    return found


def evaluate_sft(
    path: str, units: list[Any], episodes: int, ledger: Any, ks: tuple[int, ...] = (1, 2, 4)
) -> dict[str, Any]:
    """A start once on the test pool, both modes: an SFT zip at each K of ``ks``; a BC anchor on chunks of its
    length (K 0; deterministic, so its sampled row is its greedy one)."""
    from stable_baselines3 import PPO

    from sb3_dvla.evaluation import evaluate_model, evaluate_units

    kwargs: dict[str, Any] = dict(modes=MODES, n_envs=10, seed=0, pool="test")
    if path.endswith(".pt"):
        from sb3_dvla.bc import load_bc

        agent = load_bc(ROOT / path)
        with ledger.once(agent, path):
            rows = evaluate_units(lambda _k: agent, units, [0], episodes, chunk_size=agent.chunk_size, **kwargs)
    else:
        model = PPO.load(ROOT / path, device="cpu")
        rows = evaluate_model(model, units, list(ks), episodes, ledger=ledger, name=path, **kwargs)
    return dict(sft=path, machine=machine(), rows=[asdict(r) for r in rows])


def write(path: Path, record: dict[str, Any]) -> None:
    from sb3_dvla.checkpoints import atomic_write_bytes

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, json.dumps(record, indent=1).encode())


def main() -> None:
    from sb3_dvla.protocol import TestLedger

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--names", default=None, help="runs to evaluate (default: every run with a committed model)")
    parser.add_argument("--prefix", default="hl-", help="with no --names: runs whose name starts so")
    parser.add_argument("--sft", action="store_true", help="evaluate the runs' starts instead (each once)")
    parser.add_argument("--root", type=Path, default=RL_RESULTS, help="an rl_results.py --out root")
    parser.add_argument("--k", default="1,2,4", help="with --sft: the K values of a zip (comma list; the ledger "
                        "allows one evaluation of a zip: a K left out is never measured on the test pool)")  # fmt: skip
    args = parser.parse_args()
    th.set_num_threads(1)
    ledger = TestLedger(OUT / "ledger.json")
    root = args.root.resolve()
    names = args.names.split(",") if args.names else sorted(
        p.stem for p in (root / "models").glob(f"{args.prefix}*.zip") if (root / "runs" / f"{p.stem}.json").exists()
    )  # fmt: skip
    if args.sft:
        ks = tuple(int(k) for k in args.k.split(","))
        records = [json.loads((root / "runs" / f"{name}.json").read_text()) for name in names]
        for sft, (units, episodes) in sft_protocol(records).items():
            out = start_file(sft)
            if not out.exists():
                write(out, evaluate_sft(sft, units, episodes, ledger, ks))
                print(f"{sft} -> {out.relative_to(ROOT)}", flush=True)
        return
    evaluate_runs(names, root, ledger)


def evaluate_runs(names: list[str], root: Path = RL_RESULTS, ledger: Any = None) -> list[Path]:
    """Each named run of the root ``root`` (its record and committed model) once on the test pool, unless it has a
    test-pool record already; returns the records written (``results/test_pool/runs/`` for the RL root,
    ``results/test_pool/<root name>/`` for another)."""
    from sb3_dvla.protocol import TestLedger

    root = root.resolve()
    ledger = ledger or TestLedger(OUT / "ledger.json")
    folder = OUT / ("runs" if root == RL_RESULTS.resolve() else root.name)
    written = []
    for name in names:
        out = folder / f"{name}.json"
        if out.exists():
            continue
        write(out, evaluate_run(json.loads((root / "runs" / f"{name}.json").read_text()), ledger, root))
        print(f"{name} -> {out.relative_to(ROOT)}", flush=True)
        written.append(out)
    return written


if __name__ == "__main__":
    main()
