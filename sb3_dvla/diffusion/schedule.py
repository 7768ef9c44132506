"""Unmasking schedules: how many of the ``L`` positions each of the ``K`` denoising steps reveals.

A schedule is a masking-ratio function ``γ: [0, 1] -> [0, 1]`` with ``γ(0) = 1`` (all masked) and
``γ(1) = 0`` (none masked). After step ``k`` (0-based, ``k = 0`` is the first, fully masked pass)
``⌊L·γ((k+1)/K)⌋`` positions stay masked, so step ``k`` reveals

    n_k = ⌊L·γ(k/K)⌋ - ⌊L·γ((k+1)/K)⌋,

then corrected so that every step reveals at least one position (``n_k >= 1``) while
``Σ_k n_k = L``. Named schedules (MaskGIT / MDLM style):

- ``"cosine"`` (default): ``γ(r) = cos(π r / 2)``: few positions early, many late.
- ``"linear"``: ``γ(r) = 1 - r``: equal shares.
"""

from __future__ import annotations

import math
from collections.abc import Callable

MaskRatio = Callable[[float], float]

SCHEDULES: dict[str, MaskRatio] = {
    "cosine": lambda r: math.cos(math.pi * r / 2.0),
    "linear": lambda r: 1.0 - r,
}


def get_schedule(name: str) -> MaskRatio:
    """Look up a masking-ratio function by name.

    :raises ValueError: for an unknown name, listing the valid ones.
    """
    try:
        return SCHEDULES[name]
    except KeyError:
        raise ValueError(f"unknown schedule {name!r}; choose one of {sorted(SCHEDULES)}") from None


def reveal_counts(n_tokens: int, n_steps: int, schedule: str = "cosine") -> list[int]:
    """Number of positions revealed at each of ``K = n_steps`` steps.

    :param n_tokens: ``L``, positions in the chunk.
    :param n_steps: ``K``, denoising steps (``1 <= K <= L``).
    :param schedule: a name in :data:`SCHEDULES`.
    :return: ``[n_0, ..., n_{K-1}]`` with every ``n_k >= 1`` and ``Σ n_k = L``.
    :raises ValueError: if ``K < 1`` or ``K > L`` (some step would reveal nothing).
    """
    gamma = get_schedule(schedule)
    if int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"denoising_steps must be an integer >= 1, got {n_steps!r}")
    if n_steps > n_tokens:
        raise ValueError(
            f"denoising_steps={n_steps} exceeds the {n_tokens} action tokens (H·D): every step must reveal at "
            f"least one token. Use denoising_steps <= {n_tokens} or a longer chunk."
        )
    counts: list[int] = []
    revealed = 0
    for k in range(n_steps):
        # Cumulative target after step k, clamped so that earlier steps reveal >= 1 each and later steps keep
        # at least one position each.
        target = n_tokens - math.floor(n_tokens * gamma((k + 1) / n_steps) + 1e-9)
        target = max(target, revealed + 1)
        target = min(target, n_tokens - (n_steps - 1 - k))
        counts.append(target - revealed)
        revealed = target
    return counts
