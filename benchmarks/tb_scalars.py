"""Commit the TensorBoard scalars of RL runs as small records: the figures docs quote from a run's training log.

The logs under ``benchmarks/results/rl/logs/<run>/tb`` are git-ignored (large, machine-local); this writes, per run,
``benchmarks/results/rl/scalars/<run>.json``: ``{tag: [[update, value], ...]}`` for the chosen tags over every
event file of the run (a resumed run has one per process), with the update counted as ``step // decisions per
update``. The decisions per update (``n_envs × n_steps``) come from the run's rl-zoo ``config.yml`` unless
``--decisions`` gives them (the events cannot tell: SB3 logs every ``log_interval``-th update only).

    python benchmarks/tb_scalars.py --runs mt1-reach-sft50-k2-paper-group-mean-s0 [--decisions 16384]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

RL = Path(__file__).parent / "results" / "rl"
TAGS = (
    *("rollout/success_rate", "train/entropy_loss", "train/approx_kl", "train/kl_to_reference", "group/all_fail"),
    *("group/all_success", "train/approx_kl_after_update", "train/ratio_clip_fraction", "train/ratio_std"),
)


def update_size(run: str) -> int:
    """Decisions per update, ``n_envs × n_steps``, from the rl-zoo ``config.yml`` the run saved."""
    import yaml

    configs = sorted((RL / "logs" / run / "ppo").glob("*/*/config.yml"))
    if not configs:
        raise SystemExit(f"no rl-zoo config.yml under {RL / 'logs' / run / 'ppo'}: give --decisions")
    config = dict(yaml.unsafe_load(configs[-1].read_text()))  # rl-zoo writes it as a python OrderedDict
    return int(config["n_envs"]) * int(config["n_steps"])


def run_scalars(run: str, tags: tuple[str, ...], decisions: int) -> dict[str, list[list[float]]]:
    """Every logged value of ``tags`` in the run's event files, sorted by update."""
    found: dict[str, list[list[float]]] = {}
    for events in sorted((RL / "logs" / run / "tb").rglob("events.out.tfevents.*")):
        accumulator = EventAccumulator(str(events), size_guidance={"scalars": 0})
        accumulator.Reload()
        for tag in set(tags) & set(accumulator.Tags()["scalars"]):
            found.setdefault(tag, []).extend([e.step // decisions, e.value] for e in accumulator.Scalars(tag))
    return {tag: sorted(points) for tag, points in sorted(found.items())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", required=True, help="comma-separated run names (folders of results/rl/logs)")
    parser.add_argument("--decisions", type=int, default=None, help="decisions per update (default: from the events)")
    args = parser.parse_args()
    for run in args.runs.split(","):
        decisions = args.decisions or update_size(run)
        scalars = run_scalars(run, TAGS, decisions)
        if not scalars:
            raise SystemExit(f"no TensorBoard scalars under {RL / 'logs' / run / 'tb'}")
        out = RL / "scalars" / f"{run}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(dict(run=run, decisions_per_update=decisions, scalars=scalars), indent=1))
        print(out, {tag: len(points) for tag, points in scalars.items()})


if __name__ == "__main__":
    main()
