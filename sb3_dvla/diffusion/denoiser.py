"""The denoising network: a bidirectional transformer over ``[conditioning ; action tokens]``.

Shape legend: ``B`` batch (or batch of path states), ``C`` conditioning tokens, ``L = H·D`` action tokens,
``G`` action tokens per transformer slot, ``S = L / G`` action slots, ``V`` bins, ``E`` embedding width,
``F`` features from SB3's features extractor.

Input sequence of length ``C + S``:

- ``C`` conditioning tokens: a linear map of the observation features ``F -> C·E``;
- ``S`` action slots. Slot ``j`` holds tokens ``i = jG .. jG + G - 1`` and is embedded as
  ``Σ_g embed_g(x_k^{jG+g}) + pos_j``, where ``x_k^i ∈ [0, V]`` and id ``V`` is ``[MASK]`` (each member ``g``
  has its own table, so the slot knows which of its tokens are masked and what they hold).

With ``G = D`` (the default in :class:`sb3_dvla.DVLAPolicy`) a slot is one time step of the chunk, which
cuts the sequence from ``L`` to ``H`` and the cost of every pass about ``D``-fold; ``G = 1`` gives every
token its own slot. Masking, sampling and the log-prob stay per token either way.

Output: per-token logits ``(B, L, V)`` (slot ``j`` emits ``G·V`` logits) and ``h`` ``(B, E)``, the final
hidden state of the first conditioning token; on the fully masked first pass this is the ``h⁽⁰⁾`` the
value head reads.

Output heads (``output_head``), on the final hidden state ``h_j`` of slot ``j``, for token ``i`` (member ``g``):

- ``"categorical"``: free logits ``z_{i,v} = w_{g,v}·h_j + b_{g,v}``;
- ``"ordinal"``: the same plus a discretised-Gaussian term over the ordered bins,
  ``z_{i,v} = w_{g,v}·h_j + b_{g,v} − τ_i (v − m_i)² / 2`` with centre ``m_i = (V − 1)/2 + (V/2)·(α_g·h_j + a_g)``
  (in bin units, unbounded, so an edge bin can win outright) and precision ``τ_i = softplus(β_g·h_j + c_g)``.
  A centre that moves linearly with the features moves the mode across the bins, which the free logits can
  only do through a place code; ``α, β`` start at zero and ``c_g`` at ``-6`` (``τ ≈ 0.0025``), so the untrained
  head adds a fixed shallow bowl (``≤ 1.3`` nats at the edge bins for ``V = 64``) to the categorical logits.

Either way the distribution is the softmax of ``z``: sampling, log-probs and replay are unchanged.

There is no dropout anywhere: rollout (eval mode) and replay (train mode) must compute the same function,
otherwise the first-epoch PPO ratio is not exactly 1.
"""

from __future__ import annotations

from typing import cast

import torch as th
import torch.nn.functional as F
from torch import nn

#: the denoiser's output heads (:class:`Denoiser`'s ``output_head``)
OUTPUT_HEADS = ("categorical", "ordinal")
#: initial bias of the ordinal head's precision pre-activation: ``softplus(-6) ≈ 0.0025`` per squared bin
ORDINAL_PRECISION_BIAS = -6.0


def attention_softmax(scores: th.Tensor) -> th.Tensor:
    """``softmax`` over the last axis, padding rows shorter than 16 with ``-inf`` on CPU first.

    The padding adds ``exp(-inf) = 0`` to every sum, so the maths is unchanged; torch's CPU softmax kernel is
    slow on rows of 9-10 entries, and ``C + S`` is about that long here; padding makes forward + backward faster
    (measured by ``benchmarks/probes/kernels.py``).
    """
    length = scores.shape[-1]
    if length >= 16 or scores.device.type != "cpu":
        return th.softmax(scores, dim=-1)
    return th.softmax(F.pad(scores, (0, 16 - length), value=float("-inf")), dim=-1)[..., :length]


def layer_norm(norm: nn.LayerNorm, x: th.Tensor) -> th.Tensor:
    """``norm(x)`` without ``nn.Module.__call__``: the same kernel on the same tensors, so the same bits."""
    return F.layer_norm(x, norm.normalized_shape, norm.weight, norm.bias, norm.eps)


def linear(layer: nn.Linear, x: th.Tensor) -> th.Tensor:
    """``layer(x)`` without ``nn.Module.__call__`` (as :func:`layer_norm`)."""
    return F.linear(x, layer.weight, layer.bias)


class TransformerBlock(nn.Module):
    """Pre-LayerNorm block: ``x + Attn(LN(x))`` then ``x + MLP(LN(x))``, bidirectional (no mask).

    The MLP uses ReLU, faster than GELU on CPU at these sizes (measured by ``benchmarks/probes/kernels.py``).
    """

    def __init__(self, embed_dim: int, n_heads: int, mlp_ratio: int = 2) -> None:
        super().__init__()
        if embed_dim % n_heads != 0:
            raise ValueError(f"embed_dim={embed_dim} must be divisible by n_heads={n_heads}")
        self.n_heads = n_heads
        self.scale = (embed_dim // n_heads) ** -0.5
        self.norm1 = nn.LayerNorm(embed_dim)
        self.qkv = nn.Linear(embed_dim, 3 * embed_dim)
        self.proj = nn.Linear(embed_dim, embed_dim)
        self.norm2 = nn.LayerNorm(embed_dim)
        self.mlp = nn.Sequential(
            nn.Linear(embed_dim, mlp_ratio * embed_dim), nn.ReLU(), nn.Linear(mlp_ratio * embed_dim, embed_dim)
        )

    def forward(self, x: th.Tensor) -> th.Tensor:
        """``(B, S, E) -> (B, S, E)``.

        The submodules' own functions are called on their parameters directly (:func:`layer_norm`,
        :func:`linear`, ``F.relu``), not through ``nn.Module.__call__``: the same kernels on the same tensors, so
        the same bits, without the per-call hook and attribute machinery that costs more than the arithmetic at
        batch 1 (measured by ``benchmarks/efficiency.py``). Module hooks on the submodules therefore do not fire;
        hooks on the block itself do.
        """
        b, s, e = x.shape
        fc1, fc2 = cast(nn.Linear, self.mlp[0]), cast(nn.Linear, self.mlp[2])
        # (B, S, 3E) -> 3 × (B, heads, S, E/heads)
        qkv = linear(self.qkv, layer_norm(self.norm1, x))
        q, k, v = qkv.view(b, s, 3, self.n_heads, e // self.n_heads).permute(2, 0, 3, 1, 4)
        # Explicit softmax(q kᵀ / √d) v: for the short sequences here (C + S ≈ 10) it is several times faster on
        # CPU than F.scaled_dot_product_attention's flash kernel, forward and backward.
        attn = attention_softmax(q @ k.transpose(-2, -1) * self.scale) @ v
        x = x + linear(self.proj, attn.transpose(1, 2).reshape(b, s, e))
        return x + linear(fc2, F.relu(linear(fc1, layer_norm(self.norm2, x))))


class Denoiser(nn.Module):
    """``p_θ(· | x_k, s)`` for every action position, plus the conditioning hidden state.

    :param features_dim: ``F``.
    :param n_tokens: ``L``.
    :param n_bins: ``V``.
    :param embed_dim: ``E``.
    :param n_layers: transformer blocks.
    :param n_heads: attention heads.
    :param n_cond_tokens: ``C``.
    :param group_size: ``G``, action tokens per transformer slot (must divide ``L``).
    :param output_head: ``"categorical"`` or ``"ordinal"`` (module docstring).
    :param cond_tokens: ``(N, D)``: the features are ``N`` tokens of width ``D`` (an extractor of
        :mod:`sb3_dvla.encoders`); each is projected to ``E`` and given a learned position, after one learned
        summary token (whose output is ``h``), so ``C = N + 1``. ``None``: ``C = n_cond_tokens`` tokens made by one
        linear map of the flat features.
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
        group_size: int = 1,
        output_head: str = "categorical",
        cond_tokens: tuple[int, int] | None = None,
    ) -> None:
        super().__init__()
        if group_size < 1 or n_tokens % group_size != 0:
            raise ValueError(f"group_size={group_size} must be >= 1 and divide the {n_tokens} action tokens")
        if output_head not in OUTPUT_HEADS:
            raise ValueError(f"output_head must be one of {OUTPUT_HEADS}, got {output_head!r}")
        self.output_head = output_head
        self.n_tokens = n_tokens
        self.group_size = group_size
        self.n_bins = n_bins
        self.mask_id = n_bins
        self.embed_dim = embed_dim
        self.cond_tokens = None if cond_tokens is None else (int(cond_tokens[0]), int(cond_tokens[1]))
        if self.cond_tokens is None:
            self.n_cond_tokens = n_cond_tokens
            self.cond_proj = nn.Linear(features_dim, n_cond_tokens * embed_dim)
        else:
            n, d = self.cond_tokens
            if n * d != features_dim:
                raise ValueError(f"cond_tokens {cond_tokens} do not make the {features_dim} features")
            self.n_cond_tokens = n + 1
            self.cond_proj = nn.Linear(d, embed_dim)
            self.cond_pos = nn.Parameter(th.zeros(1, n, embed_dim))
            self.cond_summary = nn.Parameter(th.zeros(1, 1, embed_dim))
        # one (V + 1)-row table per member of a slot, stored as a single embedding
        self.token_embed = nn.Embedding(group_size * (n_bins + 1), embed_dim)
        self._member_offset: th.Tensor
        self.register_buffer("_member_offset", th.arange(group_size) * (n_bins + 1), persistent=False)
        self.pos_embed = nn.Parameter(th.zeros(1, n_tokens // group_size, embed_dim))
        self.mlp_ratio = 2  # MLP width W = 2E
        self.blocks = nn.ModuleList(TransformerBlock(embed_dim, n_heads, self.mlp_ratio) for _ in range(n_layers))
        self.norm = nn.LayerNorm(embed_dim)
        self.logits = nn.Linear(embed_dim, group_size * n_bins)
        # ordinal head: (centre, precision) pre-activations per member of a slot
        self.ordinal: nn.Linear | None = nn.Linear(embed_dim, 2 * group_size) if output_head == "ordinal" else None
        self._bins: th.Tensor
        self.register_buffer("_bins", th.arange(n_bins, dtype=th.float32), persistent=False)
        self._init_weights()
        if self.ordinal is not None:  # starts as a fixed shallow bowl on the centre bin
            nn.init.zeros_(self.ordinal.weight)
            nn.init.constant_(self.ordinal.bias[group_size:], ORDINAL_PRECISION_BIAS)

    def _init_weights(self) -> None:
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.normal_(module.weight, std=0.02)
                nn.init.zeros_(module.bias)
            elif isinstance(module, nn.Embedding):
                nn.init.normal_(module.weight, std=0.02)
        nn.init.normal_(self.pos_embed, std=0.02)
        if self.cond_tokens is not None:
            nn.init.normal_(self.cond_pos, std=0.02)
            nn.init.normal_(self.cond_summary, std=0.02)

    def condition(self, features: th.Tensor) -> th.Tensor:
        """``(B, F)`` features -> ``(B, C, E)`` conditioning tokens (computed once per observation): one linear map
        of the flat features, or, with ``cond_tokens = (N, D)``, ``[summary ; W·t_i + p_i]`` over the ``N``
        tokens ``t_i``."""
        b = features.shape[0]
        if self.cond_tokens is None:
            return self.cond_proj(features).view(b, self.n_cond_tokens, self.embed_dim)
        tokens = self.cond_proj(features.view(b, *self.cond_tokens)) + self.cond_pos  # (B, N, E)
        return th.cat([self.cond_summary.expand(b, -1, -1), tokens], dim=1)  # (B, N + 1, E)

    def condition_flops(self, batch: int = 1) -> int:
        """Matmul FLOPs of :meth:`condition` on ``batch`` rows: ``2·B·F·C·E`` (one ``(B, F) @ (F, C·E)`` product),
        or ``2·B·N·D·E`` with ``cond_tokens``."""
        rows = 1 if self.cond_tokens is None else self.cond_tokens[0]
        return 2 * batch * rows * self.cond_proj.in_features * self.cond_proj.out_features

    def pass_flops(self, batch: int = 1) -> int:
        """Matmul FLOPs of one :meth:`forward` on ``batch`` rows, counting ``2·m·n·k`` per ``(m, k) @ (k, n)``
        product as ``torch.utils.flop_counter`` does (embeddings, norms, softmax and adds are not counted).

        With ``T = C + S`` positions, width ``E`` and MLP width ``W``, each block costs
        ``2·T·E·3E`` (qkv) ``+ 2·T²·E`` (``q kᵀ``) ``+ 2·T²·E`` (``attn · v``) ``+ 2·T·E²`` (proj)
        ``+ 4·T·E·W`` (MLP); the head adds ``2·S·E·G·V`` (and ``2·S·E·2G`` for the ordinal term). All of it
        times ``B``.
        """
        t, s, e = self.n_cond_tokens + self.pos_embed.shape[1], self.pos_embed.shape[1], self.embed_dim
        per_block = 2 * t * e * 3 * e + 4 * t * t * e + 2 * t * e * e + 4 * t * e * self.mlp_ratio * e
        head = self.logits.out_features + (self.ordinal.out_features if self.ordinal is not None else 0)
        return batch * (len(self.blocks) * per_block + 2 * s * e * head)

    def forward(self, cond: th.Tensor, x: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """One denoising pass.

        :param cond: ``(B, C, E)`` conditioning tokens.
        :param x: ``(B, L)`` int64 partially masked tokens (``V`` = ``[MASK]``).
        :return: ``logits`` ``(B, L, V)`` in float32 and ``h`` ``(B, E)``, the first conditioning token's output.
        """
        b = x.shape[0]
        members = x.view(b, self.n_tokens // self.group_size, self.group_size) + self._member_offset  # (B, S, G)
        slots = F.embedding(members, self.token_embed.weight).sum(dim=2)  # (B, S, E)
        h = th.cat([cond, slots + self.pos_embed], dim=1)  # (B, C + S, E)
        for block in self.blocks:
            h = block(h)
        h = layer_norm(self.norm, h)  # called functionally, as in TransformerBlock.forward
        slot_h = h[:, self.n_cond_tokens :]  # (B, S, E)
        # (B, S, G·V) -> (B, L, V)
        logits = linear(self.logits, slot_h).view(b, self.n_tokens, self.n_bins)
        if self.ordinal is not None:
            # (B, S, 2G) -> centre and precision pre-activations, each (B, L, 1)
            centre_pre, precision_pre = linear(self.ordinal, slot_h).view(b, -1, 2, self.group_size).unbind(2)
            centre = (self.n_bins - 1) / 2 + (self.n_bins / 2) * centre_pre.reshape(b, self.n_tokens, 1)
            precision = F.softplus(precision_pre.reshape(b, self.n_tokens, 1))
            logits = logits - 0.5 * precision * (self._bins - centre).square()  # (B, L, V)
        return logits.float(), h[:, 0]
