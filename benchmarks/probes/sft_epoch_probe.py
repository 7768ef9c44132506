"""How greedy success and the validation metrics move with SFT epochs on FetchPickAndPlace (50 demos), and how
many of its expert actions lie within one 64-bin half-width of 0.

The probe: ``train_sft`` on the 50-demo sweep dataset of ``benchmarks/sft_sweep.py --tasks FetchPickAndPlace-v4
--out benchmarks/results/sft_fetch`` (chunk 8, masks for K in {1, 2, 4}, seed 0, the defaults otherwise) for 400
epochs without early stopping, a checkpoint every 25 epochs, then K = 2 greedy success of the checkpoints at
epochs 25, 50, 100, 200, 300, 400 on 50 evaluation episodes (10 envs, seed 0). Record: every epoch's train / val
loss and val accuracy, and the successes. The committed record was written by this procedure once, beside two
other jobs on the 2-core machine.

    python benchmarks/probes/sft_epoch_probe.py [--stats-only]   # --stats-only: the action statistics only
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
import torch as th
from common import RESULTS  # benchmarks/common.py

ROOT = RESULTS / "sft_fetch" / "datasets"
DATASET = "sb3_dvla/fetchpickandplace-v4/sweep-expert-v0"
RECORD = RESULTS / "sft_fetch" / "epoch_probe.json"
EPOCHS = (25, 50, 100, 200, 300, 400)


def near_zero_shares(n_bins: int = 64) -> list[float]:
    """Per action dimension, the share of the chunks' first actions with ``|a| < 1 / n_bins`` (within half a bin
    of 0, where an even bin count has no centre)."""
    from sb3_dvla.data import load_chunk_samples

    first = load_chunk_samples([DATASET], 8, root=ROOT).chunks[:, 0, :]  # (N, D)
    return [round(float(np.mean(np.abs(first[:, d]) < 1 / n_bins)), 3) for d in range(first.shape[1])]


def probe(out: Path) -> dict[str, Any]:
    from stable_baselines3 import PPO

    from sb3_dvla.evaluation import evaluate_model
    from sb3_dvla.sft import SFTConfig, train_sft

    config = SFTConfig(epochs=max(EPOCHS), patience=None, chunk_size=8, train_steps=(1, 2, 4), seed=0,
                       progress_bar=False, checkpoint_every=25, keep_checkpoints=max(EPOCHS) // 25)  # fmt: skip
    result = train_sft([DATASET], out / "m.zip", root=ROOT, config=config)
    keys = ("epoch", "train_loss", "val_loss", "val_accuracy")
    hist = [{k: round(v, 4) for k, v in h.items() if k in keys} for h in result.history]
    success = {}
    for epoch in EPOCHS:
        model = PPO.load(out / f"m.checkpoints/epoch_{epoch}.zip", device="cpu")
        rows = evaluate_model(model, ["sb3_dvla/FetchPickAndPlace-v4"], [2], 50, n_envs=10, seed=0,
                              modes=["deterministic"])  # fmt: skip
        success[epoch] = rows[0].success_rate
        print(epoch, hist[epoch - 1], success[epoch], flush=True)
    return dict(hist=hist, success=success)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stats-only", action="store_true")
    parser.add_argument("--work", default="/tmp/sft_epoch_probe", help="where the probe's model and checkpoints go")
    args = parser.parse_args()
    th.set_num_threads(1)
    record = json.loads(RECORD.read_text()) if RECORD.exists() else {}
    if not args.stats_only:
        record.update(probe(Path(args.work)))
    record["near_zero_share_per_dim"] = near_zero_shares()
    RECORD.write_text(json.dumps(record, indent=1))
    print({k: v for k, v in record.items() if k != "hist"})


if __name__ == "__main__":
    main()
