"""The denoising network: a bidirectional transformer over ``[conditioning ; action tokens]``.

Shape legend: ``B`` batch (or batch of path states), ``C`` conditioning tokens, ``L = H·D`` action tokens,
``V`` bins, ``E`` embedding width, ``F`` features from SB3's features extractor.

Input sequence of length ``C + L``:

- ``C`` conditioning tokens: a linear map of the observation features ``F -> C·E``;
- ``L`` action tokens: ``embed(x_k^i) + pos_i``, where ``x_k^i ∈ [0, V]`` and id ``V`` is ``[MASK]``.

Output: per-position logits ``(B, L, V)`` and ``h`` ``(B, E)``, the final hidden state of the first
conditioning token; on the fully masked first pass this is the ``h⁽⁰⁾`` the value head reads.

There is no dropout anywhere: rollout (eval mode) and replay (train mode) must compute the same function,
otherwise the first-epoch PPO ratio is not exactly 1.
"""

from __future__ import annotations

import torch as th
import torch.nn.functional as F
from torch import nn


class TransformerBlock(nn.Module):
    """Pre-LayerNorm block: ``x + Attn(LN(x))`` then ``x + MLP(LN(x))``, bidirectional (no mask)."""

    def __init__(self, embed_dim: int, n_heads: int, mlp_ratio: int = 2) -> None:
        super().__init__()
        if embed_dim % n_heads != 0:
            raise ValueError(f"embed_dim={embed_dim} must be divisible by n_heads={n_heads}")
        self.n_heads = n_heads
        self.norm1 = nn.LayerNorm(embed_dim)
        self.qkv = nn.Linear(embed_dim, 3 * embed_dim)
        self.proj = nn.Linear(embed_dim, embed_dim)
        self.norm2 = nn.LayerNorm(embed_dim)
        self.mlp = nn.Sequential(
            nn.Linear(embed_dim, mlp_ratio * embed_dim), nn.GELU(), nn.Linear(mlp_ratio * embed_dim, embed_dim)
        )

    def forward(self, x: th.Tensor) -> th.Tensor:
        """``(B, S, E) -> (B, S, E)``."""
        b, s, e = x.shape
        # (B, S, 3E) -> 3 × (B, heads, S, E/heads)
        q, k, v = self.qkv(self.norm1(x)).view(b, s, 3, self.n_heads, e // self.n_heads).permute(2, 0, 3, 1, 4)
        attn = F.scaled_dot_product_attention(q, k, v)
        x = x + self.proj(attn.transpose(1, 2).reshape(b, s, e))
        return x + self.mlp(self.norm2(x))


class Denoiser(nn.Module):
    """``p_θ(· | x_k, s)`` for every action position, plus the conditioning hidden state.

    :param features_dim: ``F``.
    :param n_tokens: ``L``.
    :param n_bins: ``V``.
    :param embed_dim: ``E``.
    :param n_layers: transformer blocks.
    :param n_heads: attention heads.
    :param n_cond_tokens: ``C``.
    """

    def __init__(
        self,
        features_dim: int,
        n_tokens: int,
        n_bins: int,
        embed_dim: int = 64,
        n_layers: int = 2,
        n_heads: int = 4,
        n_cond_tokens: int = 1,
    ) -> None:
        super().__init__()
        self.n_tokens = n_tokens
        self.n_bins = n_bins
        self.mask_id = n_bins
        self.embed_dim = embed_dim
        self.n_cond_tokens = n_cond_tokens
        self.cond_proj = nn.Linear(features_dim, n_cond_tokens * embed_dim)
        self.token_embed = nn.Embedding(n_bins + 1, embed_dim)
        self.pos_embed = nn.Parameter(th.zeros(1, n_tokens, embed_dim))
        self.blocks = nn.ModuleList(TransformerBlock(embed_dim, n_heads) for _ in range(n_layers))
        self.norm = nn.LayerNorm(embed_dim)
        self.logits = nn.Linear(embed_dim, n_bins)
        self._init_weights()

    def _init_weights(self) -> None:
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.normal_(module.weight, std=0.02)
                nn.init.zeros_(module.bias)
            elif isinstance(module, nn.Embedding):
                nn.init.normal_(module.weight, std=0.02)
        nn.init.normal_(self.pos_embed, std=0.02)

    def condition(self, features: th.Tensor) -> th.Tensor:
        """``(B, F)`` features -> ``(B, C, E)`` conditioning tokens (computed once per observation)."""
        return self.cond_proj(features).view(features.shape[0], self.n_cond_tokens, self.embed_dim)

    def forward(self, cond: th.Tensor, x: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """One denoising pass.

        :param cond: ``(B, C, E)`` conditioning tokens.
        :param x: ``(B, L)`` int64 partially masked tokens (``V`` = ``[MASK]``).
        :return: ``logits`` ``(B, L, V)`` in float32 and ``h`` ``(B, E)``, the first conditioning token's output.
        """
        h = th.cat([cond, self.token_embed(x) + self.pos_embed], dim=1)  # (B, C + L, E)
        for block in self.blocks:
            h = block(h)
        h = self.norm(h)
        return self.logits(h[:, self.n_cond_tokens :]).float(), h[:, 0]
