"""Micro-benchmarks behind two choices in ``sb3_dvla/diffusion/denoiser.py``, at the shapes a train minibatch uses.

- attention softmax over rows of ``C + S = 9`` entries: ``torch.softmax`` vs padding the rows to 16 with ``-inf``;
- MLP activation: GELU vs ReLU, forward + backward.

Shapes: SB3's batch 64 × K = 4 replayed states, 4 heads, sequence 9 (H = 8 slots + 1 conditioning token),
MLP width 128. Median of 5 repeats of 100 calls; ratios against the first variant in each pair, same process.

    python benchmarks/probes/kernels.py   # writes benchmarks/results/kernels.json
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import torch as th
import torch.nn.functional as F
from common import RESULTS  # benchmarks/common.py

from sb3_dvla.diffusion.denoiser import attention_softmax


def timed_us(fn: Callable[[], object], calls: int = 100, repeats: int = 5) -> float:
    for _ in range(10):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(samples)


def main() -> None:
    th.manual_seed(0)
    scores = th.randn(256, 4, 9, 9, requires_grad=True)
    hidden = th.randn(256 * 9, 128, requires_grad=True)
    pairs = {
        "softmax rows of 9, fwd+bwd": {
            "torch.softmax": lambda: th.softmax(scores, -1).sum().backward(),
            "attention_softmax (padded to 16)": lambda: attention_softmax(scores).sum().backward(),
        },
        "MLP activation (2304 x 128), fwd+bwd": {
            "gelu": lambda: F.gelu(hidden).sum().backward(),
            "relu": lambda: F.relu(hidden).sum().backward(),
        },
    }
    assert th.allclose(th.softmax(scores, -1), attention_softmax(scores), atol=1e-7)
    result: dict[str, dict[str, dict[str, float]]] = {}
    for name, variants in pairs.items():
        times = {label: timed_us(fn) for label, fn in variants.items()}
        base = next(iter(times.values()))
        result[name] = {label: {"us": round(t, 1), "ratio": round(t / base, 3)} for label, t in times.items()}
        for label, row in result[name].items():
            print(f"{name:<40} {label:<34} {row['us']:>9.1f} us  x{row['ratio']:.2f}")
    out = RESULTS / "kernels.json"
    out.write_text(json.dumps(dict(torch=th.__version__, threads=th.get_num_threads(), results=result), indent=2))


if __name__ == "__main__":
    main()
