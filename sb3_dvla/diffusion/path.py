"""The sampled denoising path and its exact encoding inside SB3's float32 action buffer.

Shape legend: ``B`` batch, ``L = H·D`` tokens, ``V`` bins, ``K`` denoising steps.

Revealed tokens are final, so a whole path ``τ = (x_K, ..., x_0)`` is determined by two integers per
position: its final token ``x_0^i ∈ [0, V)`` and the step ``s_i ∈ [0, K)`` that revealed it (step 0 is the
first, fully masked pass). The state seen by step ``k`` is

    x_k^i = x_0^i if s_i < k else [MASK],

and the set revealed at step ``k`` is ``M_k = {i : s_i = k}``. ``K`` itself is recoverable as
``max_i s_i + 1`` because every step reveals at least one position.

SB3's ``RolloutBuffer`` stores actions as float32 of width ``L``. One position is packed as the exact
integer ``c_i = x_0^i + V·s_i``, which float32 represents exactly while ``V·K_max <= 2**24``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch as th

#: Largest integer up to which float32 represents every integer exactly.
FLOAT32_EXACT_INT = 2**24


class DenoisingPath(NamedTuple):
    """A sampled path: ``tokens`` ``(B, L)`` int64 final tokens and ``steps`` ``(B, L)`` int64 reveal steps."""

    tokens: th.Tensor
    steps: th.Tensor

    @property
    def n_steps(self) -> th.Tensor:
        """``(B,)`` path length ``K_b = max_i s_i + 1``."""
        return self.steps.amax(dim=-1) + 1

    def state(self, k: int | th.Tensor, mask_id: int) -> th.Tensor:
        """``(B, L)`` partially masked state ``x_k`` seen by step ``k`` (scalar or ``(B,)``)."""
        k_col = k if isinstance(k, int) else k.unsqueeze(-1)
        return th.where(self.steps < k_col, self.tokens, th.full_like(self.tokens, mask_id))


class PathCodec:
    """Packs a :class:`DenoisingPath` into float32 codes ``c = token + V·step`` and back.

    :param n_bins: ``V``.
    :param max_steps: ``K_max``, the largest path length the policy can produce.
    :raises ValueError: if ``V·K_max > 2**24``, where float32 would round the codes.
    """

    def __init__(self, n_bins: int, max_steps: int) -> None:
        if n_bins * max_steps > FLOAT32_EXACT_INT:
            raise ValueError(
                f"n_bins·denoising_steps = {n_bins}·{max_steps} = {n_bins * max_steps} exceeds 2**24: the path "
                "could not be stored exactly in SB3's float32 action buffer. Use fewer bins or fewer steps."
            )
        self.n_bins = n_bins
        self.max_steps = max_steps

    def encode(self, path: DenoisingPath) -> th.Tensor:
        """``(B, L)`` float32 codes."""
        return (path.tokens + self.n_bins * path.steps).to(th.float32)

    def decode(self, codes: th.Tensor) -> DenoisingPath:
        """Inverse of :meth:`encode`.

        :param codes: ``(B, L)`` codes as stored by the rollout buffer.
        :raises ValueError: if a code is not a valid packed ``(token, step)`` pair, e.g. a continuous action
            that did not come from this policy, or a path longer than ``K_max``.
        """
        ints = codes.round()
        if not th.equal(ints, codes) or bool((ints < 0).any()) or bool((ints >= self.n_bins * self.max_steps).any()):
            raise self._invalid()
        packed = ints.long()
        return DenoisingPath(tokens=packed % self.n_bins, steps=packed // self.n_bins)

    def tokens(self, codes: np.ndarray) -> np.ndarray:
        """``(B, L)`` int64 final tokens ``x_0 = c mod V`` of packed codes, in numpy: what acting needs, without
        the round trip through torch (checked as :meth:`decode` checks, with the same error)."""
        ints = np.rint(codes)
        if not np.array_equal(ints, codes) or (ints < 0).any() or (ints >= self.n_bins * self.max_steps).any():
            raise self._invalid()
        return ints.astype(np.int64) % self.n_bins

    def _invalid(self) -> ValueError:
        return ValueError(
            "actions passed to DVLAPolicy.evaluate_actions are not packed denoising paths "
            f"(integers token + {self.n_bins}·step in [0, {self.n_bins * self.max_steps})). Store the raw output "
            "of policy.forward(), as SB3's collect_rollouts does, not env-scale actions."
        )
