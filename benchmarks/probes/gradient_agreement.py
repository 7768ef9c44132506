"""How the policy gradient of one rollout is made up, DVLA vs BC-Gaussian on push-v3 at their starts: whether
two halves of the batch agree on its direction, and how much of it a few decisions carry (benchmarks/results/
rl/headline.md's DVLA vs BC-Gaussian gap; docs/results.md).

For one rollout of ``N`` decisions, with the same critic-free advantage for both policies (``Â_i``: the
discounted return-to-go, γ = 0.99, standardised over the batch), the surrogate's gradient at ``θ_old`` (where
PPO's ratio is 1) on a set ``B`` of decisions is

    g_B = ∇_θ (1/|B|) Σ_{i ∈ B} Â_i log π_θ(a_i | s_i)

(the DVLA policy's log π is the replayed path log-prob, the Gaussian's the squashed Gaussian's). Reported per
policy and rollout:

- over ``R`` random splits into halves ``B₁, B₂``: the mean cosine ``cos(g_{B₁}, g_{B₂})`` (near 0 when the
  estimate is mostly noise) and ``|g_{B₁} − g_{B₂}| / |g_{B₁} + g_{B₂}|``;
- the control: the same cosine with the advantages shuffled across the batch (they then carry no information,
  so an unbiased, light-tailed estimate gives cosines near 0; large ones say that a few decisions set the
  direction whatever their advantage);
- over every decision: the share of ``Σ_i |∇ log π_i|²`` held by the top 1 % of decisions (1 % if all were
  equal) and ``max_i |∇ log π_i| / median_i``;
- the two cosines again with per-decision gradient clipping: each decision's contribution ``Â_i ∇ log π_i``
  scaled to norm at most the batch's median ``τ`` of ``|Â_i| |∇ log π_i|``, which is the advantage
  ``Â_i min(1, τ / (|Â_i| |∇ log π_i|))`` (DP-SGD-style clipping, a candidate remedy for a heavy tail: if a few
  decisions set the direction regardless of reward, clipping should bring the shuffled control to near 0);
- on ``RANK_SAMPLE`` decisions, how few directions the per-decision gradients ``∇ log π_i`` share
  (``direction_shares``): the top principal direction's share of ``Σ_i |∇ log π_i|²``, the top five's, and the
  mean ``|cos|`` between two decisions' gradients (near 0 for unrelated directions in a large parameter space).

Protocol: push-v3 (``sb3_dvla/MetaWorld-push-v3``, chunk 8 × 4, sparse success reward), 8 envs × 256 decisions
= 2,048 decisions per policy and rollout seed (env and torch seeds 0, 1, 2), ``R`` = 32, ``RANK_SAMPLE`` = 256,
one thread. Policies: the DVLA SFT zip the earlier one-task DVLA cells start from (issue 16's, raw observations;
K = 2, T = 1; and at K = 1, where no unmasking choice is made), the defaults SFT zip of the anchor's demos (which
standardises observations, as the anchor does; K = 2) and the BC-Gaussian at its start
(``zoo_configs/ppo_gaussian_bc.yml``'s policy with the push-v3 BC anchor's weights copied in, ``log_std`` −1).
The parameter vectors differ in size and meaning: compare the scale-free columns, not norms across policies.

    python benchmarks/probes/gradient_agreement.py   # writes benchmarks/results/gradient_agreement.{json,md}
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
import torch as th
from common import bc_gaussian, machine, publish  # benchmarks/common.py
from experiments import ONE_TASK_DEFAULTS, PUSH_MT1, PUSH_MT1_SFT  # benchmarks/experiments.py

ENV, SFT = PUSH_MT1, PUSH_MT1_SFT  #: issue 16's SFT zip, raw observations (the earlier one-task cells)
DEFAULT_SFT, ANCHOR = ONE_TASK_DEFAULTS[PUSH_MT1]  #: standardised observations (hl-dvla-push) and its BC anchor
N_ENVS, N_STEPS, SPLITS, GAMMA, SEEDS, RANK_SAMPLE = 8, 256, 32, 0.99, (0, 1, 2), 256


def dvla_model(env: Any, seed: int, k: int = 2, sft: Path = SFT) -> Any:
    """An SFT zip at ``K = k`` denoising steps (at K = 1 every token is revealed at once: no unmasking choice)."""
    from stable_baselines3 import PPO

    model = PPO.load(sft, env=env, device="cpu", n_steps=N_STEPS, gamma=GAMMA, gae_lambda=1.0, seed=seed)
    from sb3_dvla import DVLAPolicy

    assert isinstance(model.policy, DVLAPolicy), f"{sft} holds a {type(model.policy).__name__}"
    model.policy.set_denoising_steps(k)
    return model


def gaussian_model(env: Any, seed: int) -> Any:
    """The BC-Gaussian as its run's first rollout samples it: the YAML's policy with the anchor's weights."""
    return bc_gaussian(env, ENV, seed=seed, anchor=ANCHOR, n_steps=N_STEPS, gamma=GAMMA, gae_lambda=1.0)


def returns_to_go(rewards: np.ndarray, starts: np.ndarray, gamma: float = GAMMA) -> np.ndarray:
    """``(T, E)`` rewards and episode starts (SB3's buffer layout) -> the discounted return-to-go of each decision
    within its episode, ``(T, E)``; an episode cut by the end of the rollout counts only what it saw."""
    out = np.zeros_like(rewards)
    running = np.zeros(rewards.shape[1], dtype=rewards.dtype)
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
        running = running * (1.0 - starts[t])  # a new episode starts at t: nothing before it sees t's returns
    return out


def clip_contributions(weights: th.Tensor, norms: th.Tensor) -> th.Tensor:
    """Per-decision gradient clipping done on the advantages: ``(N,)`` advantages ``Â`` and ``(N,)`` norms
    ``|∇ log π_i|`` -> ``Â_i min(1, τ / (|Â_i| |∇ log π_i|))``, ``τ`` the median of ``|Â_i| |∇ log π_i|``, so that
    no decision's ``Â_i ∇ log π_i`` is longer than ``τ`` and those at or below it are unchanged."""
    size = weights.abs() * norms
    return weights * th.clamp(size.median() / (size + 1e-30), max=1.0)


def direction_shares(scores: th.Tensor, parts: Sequence[tuple[str, int]] = ()) -> dict[str, Any]:
    """``(M, P)`` per-decision gradients ``s_i`` -> how few directions hold them: ``top_direction_share``, the
    largest eigenvalue of ``Σ_i s_i s_iᵀ`` over its trace (the share of ``Σ_i |s_i|²`` along one direction; ``1/M``
    for ``M`` orthogonal equal vectors, 1 if all are parallel), ``top5_direction_share`` for five, and
    ``mean_abs_pair_cosine``, the mean ``|cos(s_i, s_j)|`` over pairs ``i ≠ j``. With ``parts`` (each parameter
    tensor's name and size, in the order of the ``P`` entries): ``top_direction_part``, the tensor that holds most
    of the top direction's unit vector ``u``, and ``top_direction_part_share``, its ``Σ u_j²`` there."""
    gram = scores.double() @ scores.double().T  # (M, M): the same nonzero eigenvalues as Σ_i s_i s_iᵀ
    eigenvalues, vectors = th.linalg.eigh(gram)
    eig = eigenvalues.flip(0).clamp(min=0)
    unit = scores.double() / (scores.double().norm(dim=1, keepdim=True) + 1e-30)
    pair = (unit @ unit.T).abs()
    m = len(scores)
    found: dict[str, Any] = dict(
        top_direction_share=float(eig[0] / eig.sum()),
        top5_direction_share=float(eig[:5].sum() / eig.sum()),
        mean_abs_pair_cosine=float((pair.sum() - pair.diagonal().sum()) / (m * (m - 1))),
    )
    if parts:
        u = scores.double().T @ vectors[:, -1]  # (P,): the top eigenvector of Σ_i s_i s_iᵀ, unnormalised
        energy = (u / u.norm()) ** 2
        bounds = np.cumsum([0] + [size for _, size in parts])
        shares = [
            (float(energy[a:b].sum()), name) for (name, _), a, b in zip(parts, bounds[:-1], bounds[1:], strict=True)
        ]
        found["top_direction_part_share"], found["top_direction_part"] = max(shares)
    return found


def cosine(a: th.Tensor, b: th.Tensor) -> float:
    return float(th.dot(a, b) / (a.norm() * b.norm() + 1e-30))


def agreement(model: Any, seed: int, splits: int = SPLITS) -> dict[str, float]:
    """One rollout of ``model`` (its env seeded ``seed``) and the split-half statistics of the module docstring."""
    from stable_baselines3.common.callbacks import CallbackList

    th.manual_seed(seed)
    _, callback = model._setup_learn(N_ENVS * N_STEPS, CallbackList([]))
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(model.env, callback, model.rollout_buffer, N_STEPS)
    buffer = model.rollout_buffer
    # the critic-free advantage in the buffer's own (T, E) layout, so that get() keeps it aligned with its samples
    buffer.advantages = returns_to_go(buffer.rewards, buffer.episode_starts).astype(np.float32)
    batch = next(buffer.get(batch_size=None))  # every decision (in a shuffled order)
    obs, actions, adv = batch.observations, batch.actions, batch.advantages  # (N, F), (N, ...), (N,)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    named = [(name, p) for name, p in model.policy.named_parameters() if p.requires_grad]
    params = [p for _, p in named]
    model.policy.set_training_mode(True)

    def gradient(index: th.Tensor, weights: th.Tensor) -> th.Tensor:
        """``g_B`` of the module docstring with advantages ``weights``, flattened over every parameter (``(P,)``)."""
        model.policy.zero_grad()
        _, log_prob, _ = model.policy.evaluate_actions(obs[index], actions[index])
        (-(weights[index] * log_prob).mean()).backward()
        return th.cat([(p.grad if p.grad is not None else th.zeros_like(p)).reshape(-1) for p in params])

    n = len(adv)
    generator = th.Generator().manual_seed(seed)
    shuffled = adv[th.randperm(n, generator=generator)]  # the control: advantages carry no information
    perms = [th.randperm(n, generator=generator) for _ in range(splits)]
    halves = [(perm[: n // 2], perm[n // 2 :]) for perm in perms]
    # ∇ log π_i of every decision (advantage 1): how concentrated the gradient's mass sum_i |∇ log π_i|² is, over
    # decisions (norms) and, on the batch's first RANK_SAMPLE decisions (get() shuffled it), over directions
    norms, kept = th.zeros(n), []
    for i in range(n):
        g = gradient(th.tensor([i]), th.ones(n))
        norms[i] = g.norm()
        if i < RANK_SAMPLE:
            kept.append(g)
    directions = direction_shares(th.stack(kept), [(name, p.numel()) for name, p in named])

    def cosines(weights: th.Tensor) -> list[float]:
        return [cosine(gradient(h1, weights), gradient(h2, weights)) for h1, h2 in halves]

    pairs = [(gradient(h1, adv), gradient(h2, adv)) for h1, h2 in halves]
    assert n % 2 == 0, "the halves must be equal for their mean to be the batch's"
    full = (pairs[0][0] + pairs[0][1]) / 2  # the whole batch's: the mean of two equal halves' means
    found = dict(cosine=[cosine(g1, g2) for g1, g2 in pairs], shuffled=cosines(shuffled),
                 clipped=cosines(clip_contributions(adv, norms)),
                 clipped_shuffled=cosines(clip_contributions(shuffled, norms)),
                 relative=[float((g1 - g2).norm() / ((g1 + g2).norm() + 1e-30)) for g1, g2 in pairs])  # fmt: skip
    squares = (norms**2).sort(descending=True).values
    top = max(1, n // 100)
    return dict(seed=seed, decisions=n, top1_share=float(squares[:top].sum() / squares.sum()),
                norm_max_over_median=float(norms.max() / norms.median()),
                rewarded_decisions=float((buffer.rewards > 0).sum()),
                grad_norm=float(full.norm()), parameters=int(full.numel()),
                cosine_mean=float(np.mean(found["cosine"])), cosine_std=float(np.std(found["cosine"])),
                relative_difference=float(np.mean(found["relative"])),
                shuffled_cosine_mean=float(np.mean(found["shuffled"])),
                clipped_cosine_mean=float(np.mean(found["clipped"])),
                clipped_cosine_std=float(np.std(found["clipped"])),
                clipped_shuffled_cosine_mean=float(np.mean(found["clipped_shuffled"])), **directions)  # fmt: skip


def markdown(record: dict) -> str:
    head = ("| policy | rollout seed | rewarded decisions | split-half cosine (mean ± std) | "
            "abs(g1 - g2) / abs(g1 + g2) | cosine, advantages shuffled | top 1 % share of sum abs(grad log π)² | "
            "max / median abs(grad log π) | cosine, clipped | cosine, shuffled and clipped | top direction's share | "
            "top 5 directions' share | mean abs pair cosine | where the top direction lies |")  # fmt: skip
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in record["rows"]:
        lines.append(f"| {row['policy']} | {row['seed']} | {row['rewarded_decisions']:.0f} of {row['decisions']} | "
                     f"{row['cosine_mean']:.3f} ± {row['cosine_std']:.3f} | {row['relative_difference']:.2f} | "
                     f"{row['shuffled_cosine_mean']:.3f} | {row['top1_share']:.3f} | "
                     f"{row['norm_max_over_median']:.1f} | "
                     f"{row['clipped_cosine_mean']:.3f} ± {row['clipped_cosine_std']:.3f} | "
                     f"{row['clipped_shuffled_cosine_mean']:.3f} | {row['top_direction_share']:.3f} | "
                     f"{row['top5_direction_share']:.3f} | {row['mean_abs_pair_cosine']:.3f} | "
                     f"{row['top_direction_part']} ({row['top_direction_part_share']:.2f}) |")  # fmt: skip
    intro = __doc__.split("\n\n")[0].replace("\n", " ")
    return (f"# Split-half agreement of the policy gradient on push-v3 (benchmarks/probes/gradient_agreement.py)\n\n"
            f"{intro}\n\n{record['splits']} random splits of one rollout per policy and seed; the control "
            "shuffles the advantages across the batch first (no information: its cosine is what the log-prob "
            "gradients share regardless of reward). *Clipped*: each decision's `abs(Â_i ∇ log π_i)` capped at "
            "the batch's median (per-decision gradient clipping, done as a rescaled advantage). *Directions*: on "
            f"{record['rank_sample']} decisions, the share of sum abs(grad log π_i)² along the top principal "
            "direction(s), the mean abs cosine between two decisions' gradients, and the parameter tensor holding most "
            "of the top direction (its share of the unit vector's squared entries).\n\n"
            + "\n".join(lines) + "\n")  # fmt: skip


def main() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_dvla  # noqa: F401  (registers the env ids)

    th.set_num_threads(1)
    rows = []
    builds: list[tuple[str, Callable[[Any, int], Any]]] = [
        (f"DVLA SFT ({SFT.name}, K = 2)", dvla_model),
        (f"DVLA SFT ({SFT.name}, K = 1)", partial(dvla_model, k=1)),
        (
            f"DVLA SFT, defaults ({DEFAULT_SFT.name}: standardised observations), K = 2",
            partial(dvla_model, sft=DEFAULT_SFT),
        ),
        (f"BC-Gaussian at its start ({ANCHOR.name})", gaussian_model),
    ]
    for name, build in builds:
        for seed in SEEDS:
            env = make_vec_env(ENV, n_envs=N_ENVS, seed=seed)
            rows.append(dict(policy=name, **agreement(build(env, seed), seed, SPLITS)))  # SPLITS read at call time
            env.close()
            print(rows[-1], flush=True)
    record = dict(env=ENV, n_envs=N_ENVS, n_steps=N_STEPS, splits=SPLITS, rank_sample=RANK_SAMPLE, gamma=GAMMA,
                  seeds=list(SEEDS), machine=machine(), rows=rows)  # fmt: skip
    publish("gradient_agreement", record, markdown)


if __name__ == "__main__":
    main()
