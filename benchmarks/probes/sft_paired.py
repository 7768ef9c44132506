"""Paired differences between the cells of two ``sft_sweep.py`` stores on the same evaluation episodes.

Every sweep evaluates on the same episodes (evaluation pool, 10 envs, seed 0), so a cell of store ``A`` and the cell
of the same task, setting and seed in store ``B`` can be compared episode by episode: ``paired_difference`` of
their per-episode outcomes (``A − B`` and its standard error). Used for DART demos against the plain ones:

    python benchmarks/probes/sft_paired.py --a benchmarks/results/sft_dart --b benchmarks/results/sft_sweep \
        --out benchmarks/results/sft_dart/paired.json

Writes ``--out`` (one row per matched cell, plus each (task, setting)'s mean over seeds) and prints a table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
from sft_sweep import ANCHOR, env_id_of, outcome_row, seeded, split_seed  # benchmarks/sft_sweep.py

from sb3_dvla.evaluation import paired_difference


def as_row(cell: dict[str, Any]) -> Any:
    """The cell's greedy outcomes as an ``EvalRow`` (what ``paired_difference`` reads)."""
    return outcome_row(cell["task"], env_id_of(cell["task"]), cell["outcomes"])


def anchor_of(setting: str) -> str:
    """The BC anchor cell's setting at the seed of ``setting`` (``x@s1`` -> ``continuous BC anchor@s1``)."""
    return seeded(ANCHOR, split_seed(setting)[1])


def paired_rows(a: list[dict[str, Any]], b: list[dict[str, Any]], against_anchor: bool = False) -> list[dict[str, Any]]:
    """``A − B`` for every (task, demos, setting) cell present in both stores; with ``against_anchor``, every
    DVLA cell of ``A`` against ``B``'s BC anchor cell of the same task, demos and seed."""
    key = lambda c: (c["task"], c.get("demos", 50), c["setting"])  # noqa: E731
    others = {key(c): c for c in b if c.get("outcomes")}
    rows = []
    for cell in a:
        if against_anchor and cell["setting"].startswith(ANCHOR):
            continue
        task, demos, setting = key(cell)
        other = others.get((task, demos, anchor_of(setting)) if against_anchor else key(cell))
        if other is None or not cell.get("outcomes"):
            continue
        diff, se = paired_difference(as_row(other), as_row(cell))  # after - before = A - B
        rows.append(dict(task=cell["task"], demos=cell.get("demos", 50), setting=cell["setting"],
                         a=cell["greedy"], b=other["greedy"], diff=round(diff, 4), se=round(se, 4)))  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--a", required=True, help="a sweep folder (its cells.json)")
    parser.add_argument("--b", required=True)
    parser.add_argument("--against-anchor", action="store_true", help="each DVLA cell of A minus B's BC anchor at "
                        "the same seed (pass the same folder twice for DVLA - BC on the same demos)")  # fmt: skip
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    load = lambda folder: json.loads((Path(folder) / "cells.json").read_text())  # noqa: E731
    rows = paired_rows(load(args.a), load(args.b), args.against_anchor)
    record = dict(a=args.a, b=args.b, against_anchor=args.against_anchor, rows=rows)
    Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
    for r in rows:
        print(
            f"{r['task']:22s} {r['setting']:34s} A {r['a']:.2f}  B {r['b']:.2f}  A-B {r['diff']:+.3f} ± {r['se']:.3f}"
        )


if __name__ == "__main__":
    main()
