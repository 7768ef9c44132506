"""``DenoisingPathDistribution``: the policy's ``π(τ | s)`` over denoising paths, as SB3's distributions are for
their action spaces: ``sample``, ``log_prob`` and ``entropy`` on one batch of conditioning tokens.

Shape legend: ``B`` batch, ``C`` conditioning tokens, ``E`` width, ``L = H·D`` tokens, ``K_max`` steps.

A path ``τ = (x_0, s)`` holds the final tokens and the step ``s_i`` at which token ``i`` was revealed
(:class:`sb3_dvla.diffusion.path.DenoisingPath`). With ``log p_k = log_softmax(logits_θ(x_k, s) / T)`` and
``M_k = {i : s_i = k}``:

- ``log_prob_mode="trajectory"``: ``ℓ(τ) = Σ_k Σ_{i ∈ M_k} log p_k^i(x_0^i)`` over every step, ``N(τ) = L``;
- ``log_prob_mode="final_step"`` (the ablation): ``ℓ(τ) = Σ_{i ∈ M_{K-1}} log p_{K-1}^i(x_0^i)``,
  ``N(τ) = |M_{K-1}|``;
- ``log_prob_reduction="sum"``: ``log π(τ | s) = ℓ(τ)``; ``"mean"``: ``ℓ(τ) / N(τ)``, so PPO's ratio is the
  GSPO-style length-normalised ``exp(mean Δ log p)``. The entropy ``Σ_k Σ_{i ∈ M_k} H(p_k^i)`` is reduced the
  same way.

The unmasking-choice term is not part of ``log π`` (see :mod:`sb3_dvla.diffusion.sampler`). :meth:`sample` and
:meth:`replay` divide by the same ``N(τ)``, so a replayed path has exactly the log-prob it was sampled with.
"""

from __future__ import annotations

from typing import Any

import torch as th

from sb3_dvla.diffusion.denoiser import Denoiser
from sb3_dvla.diffusion.path import DenoisingPath
from sb3_dvla.diffusion.replay import ReplayOutput, replay_path
from sb3_dvla.diffusion.sampler import CONFIDENCES, LOG_PROB_MODES, Confidence, LogProbMode, SampleOutput, sample_path

LOG_PROB_REDUCTIONS: tuple[str, ...] = ("sum", "mean")


def check_decoding_options(
    log_prob_mode: str, log_prob_reduction: str, temperature: float, choice_temperature: float, confidence: str
) -> None:
    """Raise a ``ValueError`` that names the bad option and its allowed values."""
    if log_prob_mode not in LOG_PROB_MODES:
        raise ValueError(f"log_prob_mode must be one of {LOG_PROB_MODES}, got {log_prob_mode!r}")
    if log_prob_reduction not in LOG_PROB_REDUCTIONS:
        raise ValueError(f"log_prob_reduction must be one of {LOG_PROB_REDUCTIONS}, got {log_prob_reduction!r}")
    if not temperature > 0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    if choice_temperature < 0:
        raise ValueError(f"choice_temperature must be >= 0, got {choice_temperature}")
    if confidence not in CONFIDENCES:
        raise ValueError(f"confidence must be one of {CONFIDENCES}, got {confidence!r}")


def n_counted(path: DenoisingPath, log_prob_mode: str, log_prob_reduction: str) -> th.Tensor | float:
    """``N(τ)``, the divisor of the log-prob: 1 for ``"sum"``; for ``"mean"``, the tokens ``ℓ(τ)`` counts (``L`` in
    trajectory mode, ``|M_{K_b − 1}|`` in final-step mode), ``(B,)`` or a float."""
    if log_prob_reduction == "sum":
        return 1.0
    if log_prob_mode == "trajectory":
        return float(path.tokens.shape[-1])
    return (path.steps == (path.n_steps - 1).unsqueeze(-1)).sum(dim=-1).to(th.float32)  # |M_{K_b - 1}|


class DenoisingPathDistribution:
    """``π(· | s)`` for a batch of conditioning tokens.

    :param denoiser: the network.
    :param cond: ``(B, C, E)`` conditioning tokens.
    :param counts: ``(B, K_max)`` positions revealed per step (each row sums to ``L``); needed by :meth:`sample`
        only (a stored path carries its own steps).
    :param temperature: ``T``, in sampling and in the log-prob alike.
    :param choice_temperature: ``τ_c``, the Gumbel noise scale of the position choice.
    :param confidence: what the position choice ranks (``"max"`` or ``"sampled"``).
    :param log_prob_mode: ``"trajectory"`` or ``"final_step"``.
    :param log_prob_reduction: ``"sum"`` or ``"mean"``.
    """

    def __init__(
        self,
        denoiser: Denoiser,
        cond: th.Tensor,
        counts: th.Tensor | None = None,
        *,
        temperature: float = 1.0,
        choice_temperature: float = 1.0,
        confidence: Confidence = "max",
        log_prob_mode: LogProbMode = "trajectory",
        log_prob_reduction: str = "sum",
    ) -> None:
        check_decoding_options(log_prob_mode, log_prob_reduction, temperature, choice_temperature, confidence)
        self.denoiser, self.cond, self.counts = denoiser, cond, counts
        self.temperature, self.choice_temperature, self.confidence = temperature, choice_temperature, confidence
        self.log_prob_mode: LogProbMode = log_prob_mode
        self.log_prob_reduction = log_prob_reduction

    def n_counted(self, path: DenoisingPath) -> th.Tensor | float:
        """``N(τ)``, the divisor of the log-prob (:func:`n_counted`)."""
        return n_counted(path, self.log_prob_mode, self.log_prob_reduction)

    def sample(self, deterministic: bool = False) -> SampleOutput:
        """Run the K-step denoising loop: the path, its ``log π(τ | s)`` ``(B,)`` and ``h⁽⁰⁾`` ``(B, E)``."""
        if self.counts is None:
            raise ValueError("this distribution was built without reveal counts: pass counts=... to sample")
        out = sample_path(
            self.denoiser,
            self.cond,
            self.counts,
            temperature=self.temperature,
            choice_temperature=self.choice_temperature,
            deterministic=deterministic,
            log_prob_mode=self.log_prob_mode,
            confidence=self.confidence,
        )
        return out._replace(log_prob=out.log_prob / self.n_counted(out.path))

    def replay(self, path: DenoisingPath, reference: tuple[Denoiser, th.Tensor] | None = None) -> ReplayOutput:
        """Replay stored paths in one batched call: ``log π(τ | s)`` and the entropy (both reduced), the per-step
        entropy (summed, for logging) and ``h⁽⁰⁾`` (:mod:`sb3_dvla.diffusion.replay`); with ``reference``
        (``(denoiser_ref, cond_ref)``) also the KL to that network, reduced like the entropy."""
        out = replay_path(self.denoiser, self.cond, path, temperature=self.temperature,
                          log_prob_mode=self.log_prob_mode, reference=reference)  # fmt: skip
        n = self.n_counted(path)
        kl = None if out.kl is None else out.kl / n
        return out._replace(log_prob=out.log_prob / n, entropy=out.entropy / n, kl=kl)

    def log_prob(self, path: DenoisingPath) -> th.Tensor:
        """``(B,)`` ``log π(τ | s)`` of stored paths."""
        return self.replay(path).log_prob

    def entropy(self, path: DenoisingPath) -> th.Tensor:
        """``(B,)`` entropy of the token choices given the paths' reveal sets (reduced like the log-prob)."""
        return self.replay(path).entropy

    def __repr__(self) -> str:
        options: dict[str, Any] = dict(T=self.temperature, mode=self.log_prob_mode, reduction=self.log_prob_reduction)
        return f"DenoisingPathDistribution(batch={self.cond.shape[0]}, {options})"
