"""The unmasking-choice bias of the path log-prob, measured: the temperature-score t-statistic
(:mod:`sb3_dvla.diffusion.diagnostics`) for both position choices at K = 1, 2, 4.

Protocol: an untrained denoiser with 4× its initial weights (``random_denoiser``: 5 features, L = 12, V = 16,
6 conditioning rows), 2,000 paths per row (12,000 per cell), cosine schedule, sampler seeds 0–3. An exact
log-prob given the reveal sets gives ``|t|`` of a few at most; ``confidence="sampled"`` (positions ranked by the
drawn token's probability) does not.

    python benchmarks/probes/sampler_bias.py    # writes benchmarks/results/sampler_bias.{json,md}
"""

from __future__ import annotations

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import torch as th
from common import publish  # benchmarks/common.py

from sb3_dvla.diffusion.diagnostics import random_denoiser, temperature_score_t

SEEDS, STEPS, PATHS = (0, 1, 2, 3), (1, 2, 4), 2000


def markdown(record: dict) -> str:
    """The page of a record: per choice and K, the t-statistic of each seed."""
    lines = ["| confidence | K | t per seed (0, 1, 2, 3) | max abs(t) |", "|---|---|---|---|"]
    for confidence in ("max", "sampled"):
        for k in STEPS:
            ts = [c["t"] for c in record["cells"] if c["confidence"] == confidence and c["k"] == k]
            lines.append(
                f"| {confidence} | {k} | " + ", ".join(f"{t:+.2f}" for t in ts) + f" | {max(map(abs, ts)):.2f} |"
            )
    return (
        "# Temperature-score t-statistic of the path log-prob (benchmarks/probes/sampler_bias.py)\n\n"
        + "\n".join(lines)
        + "\n"
    )


def main() -> None:
    th.set_num_threads(1)
    net, cond = random_denoiser(0, n_tokens=12, n_bins=16)
    cells = [
        dict(
            confidence=confidence,
            k=k,
            seed=seed,
            t=round(temperature_score_t(net, cond, k, confidence, PATHS, seed), 2),
        )
        for confidence in ("max", "sampled")
        for k in STEPS
        for seed in SEEDS
    ]
    record = dict(paths_per_row=PATHS, rows=6, cells=cells)
    publish("sampler_bias", record, markdown)


if __name__ == "__main__":
    main()
