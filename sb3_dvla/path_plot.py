"""A picture of one denoising path: which tokens were revealed at each step, how confident the network was, and
the action chunk they decode to.

Shape legend: ``L = H·D`` tokens (row-major over ``(H, D)``: token ``i`` is step ``i // D``, dimension ``i % D``),
``K`` denoising steps.

For an observation ``s`` the policy samples a path ``(x_0, σ)`` (``σ_i``: the step that revealed token ``i``);
:func:`trace_path` then rebuilds every intermediate state ``x_k`` from it (as the replay does) and records, for
each token, ``p_θ(x_0^i | x_{σ_i}, s)``, the probability the network gave the revealed token when it was revealed,
and ``max_v p_θ(v | x_{σ_i}, s)``, the confidence the scheduler ranked it by.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th

from sb3_dvla.diffusion.path import DenoisingPath
from sb3_dvla.policy import DVLAPolicy


@dataclass
class PathTrace:
    """One sampled path and what the network said along it."""

    tokens: np.ndarray  #: ``(L,)`` the revealed tokens ``x_0``
    steps: np.ndarray  #: ``(L,)`` the step ``σ_i`` that revealed each token
    token_prob: np.ndarray  #: ``(L,)`` ``p_θ(x_0^i | x_{σ_i}, s)``
    confidence: np.ndarray  #: ``(L,)`` ``max_v p_θ(v | x_{σ_i}, s)``
    chunk: np.ndarray  #: ``(H, D)`` the decoded continuous action chunk
    n_steps: int  #: ``K``


def trace_path(policy: DVLAPolicy, obs: Any, deterministic: bool = False) -> PathTrace:
    """Sample one path for a single observation ``obs`` and trace it (see the module docstring)."""
    policy.set_training_mode(False)
    batch = policy.obs_to_tensor(obs)[0]  # (1, ...) on the policy's device
    with th.no_grad():
        cond = policy._condition(batch)
        path = policy._sample(batch, deterministic).path  # (1, L) tokens and steps
        k_max = int(path.n_steps.item())
        states = DenoisingPath(path.tokens.expand(k_max, -1), path.steps.expand(k_max, -1))
        x = states.state(th.arange(k_max), policy.denoiser.mask_id)  # (K, L): x_k for k = 0 .. K-1
        logits, _ = policy.denoiser(cond.expand(k_max, -1, -1), x)
        probs = th.softmax(logits / policy.temperature, dim=-1)  # (K, L, V)
    steps = path.steps[0].cpu()
    at_reveal = probs[steps, th.arange(steps.numel())]  # (L, V): the distribution each token was drawn from
    tokens = path.tokens[0].cpu()
    return PathTrace(
        tokens=tokens.numpy(),
        steps=steps.numpy(),
        token_prob=at_reveal.gather(-1, tokens.unsqueeze(-1)).squeeze(-1).numpy(),
        confidence=at_reveal.max(dim=-1).values.numpy(),
        chunk=policy.tokenizer.decode(tokens.unsqueeze(0))[0],
        n_steps=k_max,
    )


def plot_path(trace: PathTrace, path: str | None = None, title: str = "") -> Any:
    """Three panels: the reveal step of every token on the ``(D, H)`` grid (annotated with the revealed token's
    probability), the decoded chunk per action dimension over its ``H`` steps, and each token's confidence at its
    reveal, grouped by step. Saves to ``path`` when given; returns the figure."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure  # no pyplot: no backend switch, no global figure state

    horizon, dims = trace.chunk.shape
    fig = Figure(figsize=(13, 3.6))
    axes = fig.subplots(1, 3)
    grid = trace.steps.reshape(horizon, dims).T  # (D, H)
    cmap = colormaps["viridis"].resampled(trace.n_steps)
    image = axes[0].imshow(grid, cmap=cmap, vmin=-0.5, vmax=trace.n_steps - 0.5, aspect="auto")
    for (d, h), p in np.ndenumerate(trace.token_prob.reshape(horizon, dims).T):
        axes[0].text(h, d, f"{p:.2f}", ha="center", va="center", fontsize=7, color="white")
    axes[0].set(xlabel="chunk step h", ylabel="action dim d", title="reveal step (text: p of the revealed token)",
                xticks=range(horizon), yticks=range(dims))  # fmt: skip
    fig.colorbar(image, ax=axes[0], ticks=range(trace.n_steps), label="denoising step k")
    for d in range(dims):
        axes[1].plot(range(horizon), trace.chunk[:, d], marker="o", label=f"dim {d}")
    axes[1].set(xlabel="chunk step h", ylabel="action", title="decoded chunk", ylim=(-1.05, 1.05))
    axes[1].legend(fontsize=7)
    for k in range(trace.n_steps):
        shown = np.sort(trace.confidence[trace.steps == k])[::-1]
        axes[2].plot(range(len(shown)), shown, marker=".", color=cmap(k), label=f"step {k} ({len(shown)} tokens)")
    axes[2].set(xlabel="token (sorted)", ylabel="max_v p at reveal", title="confidence at reveal", ylim=(0, 1.02))
    axes[2].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
