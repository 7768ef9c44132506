"""K-step masked denoising with a confidence-based Gumbel-top-k unmasking scheduler.

Shape legend: ``B`` batch, ``L = H·D`` tokens, ``V`` bins, ``K`` denoising steps (``K_b`` per row).

Step ``k = 0, ..., K_b - 1`` (step 0 sees the fully masked ``x_K``):

1. ``log p = log_softmax(logits_θ(x_k, s) / T)`` for every position (``T`` = ``temperature``; the same ``T``
   is used by the replay in :mod:`sb3_dvla.diffusion.replay`, so the stored log-prob is the replayed one);
2. a token is drawn at every masked position: ``x̂^i = argmax_v (log p^i_v + g^i_v)`` with Gumbel noise
   ``g`` (the Gumbel-max trick, i.e. ``x̂^i ~ p^i``);
3. ``n_{b,k}`` masked positions are revealed (``U_k = M_k``): the top-``n`` of ``c^i + τ_c·g'^i`` with fresh
   Gumbel noise ``g'``. With ``τ_c = 1`` this is Gumbel-top-k: sampling ``n`` positions without replacement
   with probability proportional to the confidence ``exp(c^i)``. Revealed tokens stay fixed in every later step.

The confidence ``c^i`` is, by ``confidence``:

- ``"max"`` (default; paper Alg. 1: ``U_k ~ P_sched(U_k | p_θ, k)``, *then* tokens are drawn on ``U_k``):
  ``c^i = log max_v p^i_v``, a function of ``p_θ`` only. The choice of ``U_k`` is independent of the drawn
  tokens, so given ``U_k`` each revealed token is an exact draw from ``p^i`` and the token term's score has
  mean zero, ``E[∇ Σ_{i∈M_k} log p^i(x̂^i)] = 0``: dropping ``P_unmask`` removes a factor, it does not bias
  the rest.
- ``"sampled"`` (MaskGIT style, kept for comparison): ``c^i = log p^i(x̂^i)``, the drawn token's own
  probability. Positions whose draw happened to be likely are revealed first, so revealed tokens are *not*
  draws from ``p^i`` (they are sharpened towards the mode) and the dropped term is correlated with the tokens:
  the score has non-zero mean and PPO drifts (measured: ``tests/test_sampler.py``, benchmarks/rl_results.py).

``deterministic=True`` drops both noises: argmax tokens and the ``n`` most confident positions (the two
confidences coincide for the argmax token).

The path log-prob accumulated on the way is (paper eq. 7, unmasking term dropped)

    log π(τ | s) = Σ_k Σ_{i ∈ M_k} log p_θ(x_0^i | x_k, s)         ("trajectory")

or, for the ablation, only the last transition ``Σ_{i ∈ M_{K_b-1}} log p_θ(x_0^i | x_{K_b-1}, s)``
("final_step"). Both coincide when ``K_b = 1``. All randomness comes from torch's RNG.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import torch as th

from sb3_dvla.diffusion.denoiser import Denoiser
from sb3_dvla.diffusion.path import DenoisingPath

LogProbMode = Literal["trajectory", "final_step"]
LOG_PROB_MODES: tuple[str, ...] = ("trajectory", "final_step")
Confidence = Literal["max", "sampled"]
CONFIDENCES: tuple[str, ...] = ("max", "sampled")


def gumbel_like(x: th.Tensor) -> th.Tensor:
    """Standard Gumbel noise ``-log(-log u)``, ``u ~ U(0, 1)``, shaped like ``x`` (torch RNG)."""
    u = th.rand_like(x, dtype=th.float32).clamp_(min=th.finfo(th.float32).tiny, max=1.0 - 1e-7)
    return -th.log(-th.log(u))


def top_n_mask(scores: th.Tensor, n: th.Tensor) -> th.Tensor:
    """Boolean ``(B, L)`` mask of the ``n_b`` highest scores of each row (per-row counts), equal scores going to
    the lower position first: position ``i`` is chosen when its rank

        r_i = #{j : s_j > s_i} + #{j < i : s_j = s_i}                    (B, L)

    is below ``n_b``. Equal scores happen in greedy decoding, where a saturated position's confidence is exactly
    ``log 1 = 0``; ``Tensor.topk`` leaves the order of equal values to its implementation (on CPU neither the
    lower nor the higher index comes first), while this rule is the one of ONNX's ``TopK``, so an exported
    decode (:mod:`sb3_dvla.export`) reveals the same positions. ``L²`` comparisons per row: ``L`` is the chunk's
    token count.

    :param scores: ``(B, L)``; ``-inf`` entries are never chosen as long as ``n_b`` does not exceed the
        number of finite entries.
    :param n: ``(B,)`` int64 counts.
    """
    row, col = scores.unsqueeze(-1), scores.unsqueeze(-2)  # (B, L, 1) s_i, (B, 1, L) s_j
    index = th.arange(scores.shape[-1], device=scores.device)
    earlier = index.unsqueeze(0) < index.unsqueeze(1)  # (L, L): [i, j] = j < i
    rank = ((col > row) | ((col == row) & earlier)).sum(dim=-1)  # (B, L)
    return rank < n.unsqueeze(-1)


class StepOutput(NamedTuple):
    """What one denoising step produces for the rows it runs (``B'`` of them)."""

    tokens: th.Tensor  #: ``(B', L)`` ``x_{k+1}``: ``x_k`` with the positions of ``M_k`` filled
    reveal: th.Tensor  #: ``(B', L)`` bool, ``M_k``
    conf: th.Tensor  #: ``(B', L)`` ``log p^i(x̂^i)`` of each position's proposal (the path log-prob's terms)
    h: th.Tensor  #: ``(B', E)`` the pass's hidden state


def denoise_step(
    denoiser: Denoiser,
    cond: th.Tensor,
    x_k: th.Tensor,
    n: th.Tensor,
    *,
    temperature: float = 1.0,
    choice_temperature: float = 1.0,
    deterministic: bool = False,
    confidence: Confidence = "max",
    noise: tuple[th.Tensor, th.Tensor] | None = None,
) -> StepOutput:
    """One step of the loop (items 1-3 of the module docstring) for rows ``x_k`` ``(B', L)``.

    :param n: ``(B',)`` positions each row reveals.
    :param noise: ``(g, g')``, the Gumbel noise of the token draw ``(B', L, V)`` and of the position choice
        ``(B', L)``; ``None`` draws them from torch's RNG, in that order (an exported graph takes them as inputs,
        so it stays deterministic given its inputs). Unused when ``deterministic``.
    """
    logits, h = denoiser(cond, x_k)
    # (x / 1.0 is x exactly, so T = 1 skips the division without changing a bit)
    logp = th.log_softmax(logits if temperature == 1.0 else logits / temperature, dim=-1)  # (B', L, V)
    if deterministic:
        conf, proposal = logp.max(dim=-1)  # (B', L) each
        scores = conf
    else:
        token_noise = gumbel_like(logp) if noise is None else noise[0]
        proposal = (logp + token_noise).argmax(dim=-1)
        conf = logp.gather(-1, proposal.unsqueeze(-1)).squeeze(-1)
        rank_by = logp.amax(dim=-1) if confidence == "max" else conf  # (B', L)
        scores = rank_by + choice_temperature * (gumbel_like(conf) if noise is None else noise[1])
    scores = scores.masked_fill(x_k != denoiser.mask_id, float("-inf"))  # revealed tokens stay fixed
    reveal = top_n_mask(scores, n)  # (B', L): M_k
    return StepOutput(th.where(reveal, proposal, x_k), reveal, conf, h)


class SampleOutput(NamedTuple):
    """What one rollout decision produces."""

    path: DenoisingPath  #: tokens and reveal steps, ``(B, L)`` each
    log_prob: th.Tensor  #: ``(B,)`` path log-prob in the requested mode
    h0: th.Tensor  #: ``(B, E)`` hidden state of the fully masked first pass (value-head input)


def sample_path(
    denoiser: Denoiser,
    cond: th.Tensor,
    counts: th.Tensor,
    *,
    temperature: float = 1.0,
    choice_temperature: float = 1.0,
    deterministic: bool = False,
    log_prob_mode: LogProbMode = "trajectory",
    confidence: Confidence = "max",
) -> SampleOutput:
    """Run the K-step loop for a batch whose rows may have different ``K_b``.

    :param denoiser: the network.
    :param cond: ``(B, C, E)`` conditioning tokens.
    :param counts: ``(B, K_max)`` int64 positions to reveal per step (zeros after row ``b``'s ``K_b`` steps;
        each row sums to ``L``).
    :param temperature: ``T`` applied to token logits.
    :param choice_temperature: ``τ_c`` scaling the Gumbel noise of the position choice.
    :param deterministic: greedy decoding.
    :param log_prob_mode: ``"trajectory"`` or ``"final_step"``.
    :param confidence: what the position choice ranks, ``"max"`` (``log max_v p^i_v``) or ``"sampled"``
        (``log p^i(x̂^i)``); see the module docstring.
    """
    b, n_tokens = cond.shape[0], denoiser.n_tokens
    device = cond.device
    tokens = th.full((b, n_tokens), denoiser.mask_id, dtype=th.long, device=device)
    steps = th.full((b, n_tokens), -1, dtype=th.long, device=device)
    log_prob = th.zeros(b, device=device)
    h0 = cond.new_zeros(b, denoiser.embed_dim)
    active = counts > 0  # (B, K_max): row b runs step k
    last_step = active.sum(dim=1) - 1  # (B,) K_b - 1
    # The loop's plan, read back once: how many rows run step k.
    for k, n_active in enumerate(active.sum(dim=0).tolist()):
        if n_active == 0:
            break  # counts are zero only after a row's last step: no row goes further
        # Rows still denoising at step k; the common uniform-K case skips the gathers.
        every_row = n_active == b
        rows = slice(None) if every_row else th.nonzero(active[:, k]).squeeze(-1)
        x_k = tokens if every_row else tokens[rows]
        new_tokens, reveal, conf, h = denoise_step(
            denoiser, cond if every_row else cond[rows], x_k, counts[rows, k], temperature=temperature,
            choice_temperature=choice_temperature, deterministic=deterministic, confidence=confidence,
        )  # fmt: skip
        if k == 0:
            h0 = h  # step 0 runs every row: K_b >= 1
        step_logp = (conf * reveal).sum(dim=-1)
        if log_prob_mode == "final_step":
            step_logp = th.where(last_step[rows] == k, step_logp, th.zeros_like(step_logp))
        if every_row:  # rebind instead of writing through an index (fewer ops at batch 1)
            log_prob, tokens, steps = log_prob + step_logp, new_tokens, th.where(reveal, k, steps)
        else:
            log_prob[rows] += step_logp
            tokens[rows] = new_tokens
            steps[rows] = th.where(reveal, k, steps[rows])
    return SampleOutput(DenoisingPath(tokens=tokens, steps=steps), log_prob, h0)
