"""Exact replay of stored denoising paths (paper Alg. 1, PPO phase) in one batched network call.

Shape legend: ``B`` batch, ``P`` replayed (row, step) pairs, ``L = H·D`` tokens, ``V`` bins, ``E`` width.

For row ``b`` with path ``(x_0, s)`` and length ``K_b``, every intermediate state is rebuilt as
``x_k^i = x_0^i if s_i < k else [MASK]`` and all needed pairs ``(b, k)`` go through the denoiser together.
With ``log p_k = log_softmax(logits_θ(x_k, s) / T)`` and ``M_k = {i : s_i = k}``:

- trajectory mode: ``log π(τ | s) = Σ_{k < K_b} Σ_{i ∈ M_k} log p_k^i(x_0^i)`` (pairs ``k = 0 .. K_b - 1``);
- final-step mode: ``Σ_{i ∈ M_{K_b-1}} log p_{K_b-1}^i(x_0^i)`` (pairs ``k = 0`` for the value and
  ``k = K_b - 1``, one pair when ``K_b = 1``).

The entropy is that of the same factors, ``Σ_k Σ_{i ∈ M_k} H(p_k^i)`` over the replayed steps: the exact
entropy of the token choices given the reveal sets, which is what ``ent_coef`` should act on.
``step_entropy[b, k] = Σ_{i ∈ M_k} H(p_k^i)`` splits it by denoising step (for logging).
``h⁽⁰⁾`` for the value head is the conditioning hidden state of pair ``(b, 0)``.

With a reference network (``reference=(denoiser_ref, cond_ref)``, e.g. the SFT policy, run without gradients on
the same states), ``q_k = softmax(logits_ref(x_k, s) / T)`` and the KL of the same factors is
``KL[b] = Σ_k Σ_{i ∈ M_k} Σ_v p_k^i(v) (log p_k^i(v) − log q_k^i(v))``: exact given the stored reveal sets,
differentiable in θ, 0 when the two networks agree.
"""

from __future__ import annotations

from typing import NamedTuple

import torch as th

from sb3_dvla.diffusion.denoiser import Denoiser
from sb3_dvla.diffusion.path import DenoisingPath
from sb3_dvla.diffusion.sampler import LogProbMode


class ReplayOutput(NamedTuple):
    """Per-row replay results."""

    log_prob: th.Tensor  #: ``(B,)``
    entropy: th.Tensor  #: ``(B,)``
    h0: th.Tensor  #: ``(B, E)``
    step_entropy: th.Tensor  #: ``(B, K_max)``: the entropy term of each replayed step (0 where not replayed)
    kl: th.Tensor | None = None  #: ``(B,)`` KL to the reference network (None without one)


def replay_pairs(n_steps: th.Tensor, log_prob_mode: LogProbMode) -> tuple[th.Tensor, th.Tensor]:
    """The ``(row, step)`` pairs to run: ``(P,)`` row indices and ``(P,)`` steps, row-major.

    :param n_steps: ``(B,)`` path lengths ``K_b``.
    """
    if log_prob_mode == "trajectory":
        rows = th.repeat_interleave(th.arange(n_steps.numel(), device=n_steps.device), n_steps)
        # step index inside each row's block: position minus the block's start
        starts = th.cumsum(n_steps, 0) - n_steps
        steps = th.arange(rows.numel(), device=n_steps.device) - starts[rows]
        return rows, steps
    rows = th.arange(n_steps.numel(), device=n_steps.device)
    multi = rows[n_steps > 1]
    return th.cat([rows, multi]), th.cat([th.zeros_like(rows), n_steps[multi] - 1])


def replay_path(
    denoiser: Denoiser,
    cond: th.Tensor,
    path: DenoisingPath,
    *,
    temperature: float = 1.0,
    log_prob_mode: LogProbMode = "trajectory",
    reference: tuple[Denoiser, th.Tensor] | None = None,
) -> ReplayOutput:
    """Recompute log π(τ | s), the per-step entropy and ``h⁽⁰⁾`` for stored paths.

    :param denoiser: the network.
    :param cond: ``(B, C, E)`` conditioning tokens.
    :param path: the stored paths, ``(B, L)`` tokens and steps.
    :param temperature: the sampling temperature ``T`` used at rollout.
    :param log_prob_mode: ``"trajectory"`` or ``"final_step"``.
    :param reference: ``(denoiser_ref, cond_ref)``, ``cond_ref`` ``(B, C, E)``: also the KL to this network.
    """
    n_steps = path.n_steps
    rows, steps = replay_pairs(n_steps, log_prob_mode)
    tokens, reveal_steps = path.tokens[rows], path.steps[rows]  # (P, L)
    x = DenoisingPath(tokens, reveal_steps).state(steps, denoiser.mask_id)
    logits, h = denoiser(cond[rows], x)  # (P, L, V), (P, E): the one batched call
    revealed = reveal_steps == steps.unsqueeze(-1)  # (P, L): M_k
    if log_prob_mode == "final_step":
        revealed = revealed & (steps == n_steps[rows] - 1).unsqueeze(-1)
    # Only the N revealed (pair, position) entries enter the sums: normalise just those.
    pair, pos = revealed.nonzero(as_tuple=True)  # (N,) each
    logp = th.log_softmax(logits[pair, pos] / temperature, dim=-1)  # (N, V)
    token_logp = logp.gather(-1, tokens[pair, pos].unsqueeze(-1)).squeeze(-1)  # (N,)
    token_entropy = -(logp.exp() * logp).sum(dim=-1)  # (N,)
    b = n_steps.numel()
    log_prob = th.zeros(b, device=cond.device).index_add(0, rows[pair], token_logp)
    entropy = th.zeros(b, device=cond.device).index_add(0, rows[pair], token_entropy)
    k_max = int(n_steps.max()) if b else 1
    step_entropy = (
        th.zeros(b * k_max, device=cond.device)
        .index_add(0, rows[pair] * k_max + steps[pair], token_entropy)
        .view(b, k_max)
    )
    first = steps == 0
    h0 = th.zeros(b, h.shape[-1], device=cond.device, dtype=h.dtype).index_copy(0, rows[first], h[first])
    kl = None
    if reference is not None:
        ref_denoiser, ref_cond = reference
        with th.no_grad():
            ref_logits = ref_denoiser(ref_cond[rows], x)[0]  # (P, L, V): the same states
            ref_logq = th.log_softmax(ref_logits[pair, pos] / temperature, dim=-1)  # (N, V)
        token_kl = (logp.exp() * (logp - ref_logq)).sum(dim=-1)  # (N,)
        kl = th.zeros(b, device=cond.device).index_add(0, rows[pair], token_kl)
    return ReplayOutput(log_prob, entropy, h0, step_entropy, kl)
