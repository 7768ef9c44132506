"""Uniform action tokenizer: continuous action chunks <-> discrete bins.

Shape legend: ``B`` batch, ``H`` chunk length, ``D`` action dims, ``L = H·D`` tokens, ``V`` bins.

Each dimension ``d`` with bounds ``[low_d, high_d]`` is cut into ``V`` equal bins of width
``w_d = (high_d - low_d) / V``.

- encode: ``tok = clip(floor((a - low_d) / w_d), 0, V - 1)``
- decode: ``a = low_d + (tok + 1/2) · w_d`` (the bin centre), so ``|decode(encode(a)) - a| <= w_d / 2``
  for any ``a`` inside the bounds.

Token ``l`` of a flattened chunk is at position ``(h, d) = divmod(l, D)`` (row-major, time first).
"""

from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces


def chunk_layout(action_space: spaces.Space) -> tuple[int, int]:
    """``(H, D)`` of a policy action space: ``Box(H, D)`` from ``ActionChunkWrapper``, or ``Box(D)`` as ``H = 1``.

    :raises ValueError: for a non-Box space, a Box of rank other than 1 or 2, or non-finite bounds.
    """
    if not isinstance(action_space, spaces.Box):
        raise ValueError(
            f"DVLAPolicy needs a continuous Box action space, got {action_space!r}. "
            "Discrete and MultiDiscrete spaces are already tokens: use SB3's MlpPolicy for them."
        )
    if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
        raise ValueError(
            "DVLAPolicy bins each action dimension uniformly and needs finite bounds, got "
            f"low={action_space.low}, high={action_space.high}. Wrap the env with "
            "gymnasium.wrappers.RescaleAction(env, -1.0, 1.0) after clipping it to a known range."
        )
    if action_space.shape is None or len(action_space.shape) not in (1, 2):
        raise ValueError(
            f"Expected an action space of shape (D,) or (H, D), got {action_space.shape}. "
            "Use sb3_dvla.ActionChunkWrapper(env, chunk_size=H) to make (H, D) chunks."
        )
    if len(action_space.shape) == 1:
        return 1, int(action_space.shape[0])
    return int(action_space.shape[0]), int(action_space.shape[1])


class ActionTokenizer:
    """Bins a bounded ``Box`` action space of shape ``(D,)`` or ``(H, D)`` into ``V`` tokens per dimension.

    :param action_space: the (chunked) action space; its bounds must be finite.
    :param n_bins: ``V``, number of uniform bins per dimension (>= 2).
    """

    def __init__(self, action_space: spaces.Space, n_bins: int) -> None:
        self.chunk_size, self.action_dim = chunk_layout(action_space)
        if int(n_bins) != n_bins or n_bins < 2:
            raise ValueError(f"n_bins must be an integer >= 2, got {n_bins!r}.")
        assert isinstance(action_space, spaces.Box)
        self.n_bins = int(n_bins)
        shape = (self.chunk_size, self.action_dim)
        # (H, D) bounds, float64 so the bin arithmetic is exact enough for float32 actions.
        self.low = np.broadcast_to(action_space.low.astype(np.float64).reshape(shape), shape).copy()
        self.high = np.broadcast_to(action_space.high.astype(np.float64).reshape(shape), shape).copy()
        self.bin_width = (self.high - self.low) / self.n_bins
        self._dtype = action_space.dtype

    @property
    def n_tokens(self) -> int:
        """``L = H·D``."""
        return self.chunk_size * self.action_dim

    def position(self, index: int) -> tuple[int, int]:
        """``(h, d)`` of flat token ``index``."""
        if not 0 <= index < self.n_tokens:
            raise IndexError(f"token index {index} outside [0, {self.n_tokens})")
        h, d = divmod(index, self.action_dim)
        return h, d

    def encode(self, actions: np.ndarray) -> np.ndarray:
        """``(..., H, D)`` actions -> ``(..., L)`` int64 tokens (out-of-range values clip to the end bins)."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape[-2:] != self.low.shape:
            raise ValueError(f"expected actions of shape (..., {self.chunk_size}, {self.action_dim}), got {a.shape}")
        tokens = np.clip(np.floor((a - self.low) / self.bin_width), 0, self.n_bins - 1).astype(np.int64)
        return tokens.reshape((*tokens.shape[:-2], self.n_tokens))

    def decode(self, tokens: np.ndarray | th.Tensor) -> np.ndarray:
        """``(..., L)`` tokens -> ``(..., H, D)`` bin-centre actions in the action space's dtype."""
        t = tokens.detach().cpu().numpy() if isinstance(tokens, th.Tensor) else np.asarray(tokens)
        if t.shape[-1] != self.n_tokens:
            raise ValueError(f"expected {self.n_tokens} tokens in the last axis, got shape {t.shape}")
        t = t.reshape((*t.shape[:-1], *self.low.shape))
        return (self.low + (t + 0.5) * self.bin_width).astype(self._dtype)
