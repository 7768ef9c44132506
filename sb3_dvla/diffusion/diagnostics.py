"""A check of the path log-prob: the temperature-score test of the unmasking choice.

PPO's log π keeps only the token terms, ``log π(τ) = Σ_k Σ_{i ∈ M_k} log p_θ(x_0^i | x_k, s)``. For paths drawn by
:func:`~sb3_dvla.diffusion.sampler.sample_path` that is an exact log-density of the tokens given the reveal sets
only when the choice of ``M_k`` does not depend on the drawn tokens. Then the score identity holds for the token
distributions' temperature ``T``:

    E_τ[ ∂_T log π_T(τ) |_{T=1} ] = ∂_T Σ_τ π_T(τ) = 0,

and the t-statistic ``t = mean / (std / √n)`` of the per-path score over ``n`` sampled paths stays small. A choice
that looks at the drawn tokens (``confidence="sampled"``) sharpens the revealed tokens and shows up as a large
``|t|``. The per-path derivative comes from forward-mode AD through :func:`~sb3_dvla.diffusion.replay.replay_path`.
"""

from __future__ import annotations

import torch as th

from sb3_dvla.diffusion.denoiser import Denoiser
from sb3_dvla.diffusion.replay import replay_path
from sb3_dvla.diffusion.sampler import Confidence, sample_path
from sb3_dvla.diffusion.schedule import reveal_counts


def random_denoiser(
    seed: int = 0, *, features_dim: int = 5, n_tokens: int = 12, n_bins: int = 16, n_rows: int = 6
) -> tuple[Denoiser, th.Tensor]:
    """A small untrained denoiser with 4× its initial weights (distributions far from uniform) and ``n_rows``
    random conditioning rows ``(n_rows, E)``."""
    th.manual_seed(seed)
    net = Denoiser(features_dim=features_dim, n_tokens=n_tokens, n_bins=n_bins, embed_dim=32, n_layers=2, n_heads=4)
    with th.no_grad():
        for p in net.parameters():
            p.mul_(4.0)
    return net, net.condition(th.randn(n_rows, features_dim))


def temperature_score_t(
    net: Denoiser, cond: th.Tensor, k: int, confidence: Confidence, n: int = 2000, seed: int = 0
) -> float:
    """t-statistic of the mean temperature score ``∂_T log π(τ)`` at ``T = 1`` over ``n`` paths per row of ``cond``
    ``(B, E)``, each sampled with ``k`` denoising steps (cosine schedule) and the given position choice."""
    import torch.autograd.forward_ad as fwAD

    th.manual_seed(seed)
    c = cond.repeat_interleave(n, 0)  # (B·n, E): n paths per conditioning row
    counts = th.tensor([reveal_counts(net.n_tokens, k, "cosine")] * c.shape[0])  # (B·n, k)
    with th.no_grad():
        out = sample_path(net, c, counts, confidence=confidence)
        with fwAD.dual_level():
            temperature = fwAD.make_dual(th.tensor(1.0), th.tensor(1.0))
            log_prob = replay_path(net, c, out.path, temperature=temperature).log_prob  # type: ignore[arg-type]
            score = fwAD.unpack_dual(log_prob).tangent  # (B·n,): ∂_T log π(τ_n)
    return float(score.mean() / (score.std() / score.numel() ** 0.5))
