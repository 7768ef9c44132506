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
- over ``PER_SAMPLE`` decisions: the share of ``Σ_i |∇ log π_i|²`` held by the top 1 % of decisions (1 % if all
  were equal) and ``max_i |∇ log π_i| / median_i``.

Protocol: push-v3 (``sb3_dvla/MetaWorld-push-v3``, chunk 8 × 4, sparse success reward), 8 envs × 256 decisions
= 2,048 decisions per policy and rollout seed (env and torch seeds 0, 1, 2), ``R`` = 32, ``PER_SAMPLE`` = 400,
one thread. Policies: the DVLA SFT zip the one-task DVLA rows start from (K = 2, T = 1; and at K = 1, where no
unmasking choice is made) and the BC-Gaussian at its start (``zoo_configs/ppo_gaussian_bc.yml``'s policy with the
push-v3 BC anchor's weights copied in, ``log_std`` −1). The parameter vectors differ in size and meaning: compare
the scale-free columns, not norms across policies.

    python benchmarks/gradient_agreement.py   # writes benchmarks/results/gradient_agreement.{json,md}
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import torch as th
import yaml
from common import ROOT, SFT_RESULTS, machine, publish  # benchmarks/common.py

ENV = "sb3_dvla/MetaWorld-push-v3"
SFT = SFT_RESULTS / "MetaWorld-push-v3-10demos.zip"
ANCHOR = SFT_RESULTS / "defaults" / "MetaWorld-push-v3-10demos-bc.pt"
GAUSS_RECIPE = yaml.safe_load((ROOT / "zoo_configs" / "ppo_gaussian_bc.yml").read_text())[ENV]
N_ENVS, N_STEPS, SPLITS, GAMMA, SEEDS, PER_SAMPLE = 8, 256, 32, 0.99, (0, 1, 2), 400


def dvla_model(env: Any, seed: int, k: int = 2) -> Any:
    """The SFT zip at ``K = k`` denoising steps (at K = 1 every token is revealed at once: no unmasking choice)."""
    from stable_baselines3 import PPO

    model = PPO.load(SFT, env=env, device="cpu", n_steps=N_STEPS, gamma=GAMMA, gae_lambda=1.0, seed=seed)
    from sb3_dvla import DVLAPolicy

    assert isinstance(model.policy, DVLAPolicy), f"{SFT} holds a {type(model.policy).__name__}"
    model.policy.set_denoising_steps(k)
    return model


def gaussian_model(env: Any, seed: int) -> Any:
    from stable_baselines3 import PPO

    from sb3_dvla.bc import load_bc
    from sb3_dvla.gaussian import SquashedGaussianPolicy, load_bc_weights

    kwargs = eval(GAUSS_RECIPE["policy_kwargs"])  # a "dict(...)" string, as rl-zoo evals it
    model = PPO(SquashedGaussianPolicy, env, n_steps=N_STEPS, gamma=GAMMA, gae_lambda=1.0, seed=seed,
                policy_kwargs=kwargs, device="cpu", verbose=0)  # fmt: skip
    assert isinstance(model.policy, SquashedGaussianPolicy)
    load_bc_weights(model.policy, load_bc(ANCHOR))
    return model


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
    params = [p for p in model.policy.parameters() if p.requires_grad]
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
    full = gradient(th.arange(n), adv)
    found: dict[str, list[float]] = {"cosine": [], "relative": [], "shuffled": []}
    for _ in range(splits):
        perm = th.randperm(n, generator=generator)
        halves = perm[: n // 2], perm[n // 2 :]
        g1, g2 = (gradient(h, adv) for h in halves)
        found["cosine"].append(cosine(g1, g2))
        found["relative"].append(float((g1 - g2).norm() / ((g1 + g2).norm() + 1e-30)))
        found["shuffled"].append(cosine(*(gradient(h, shuffled) for h in halves)))
    # per-decision log-prob gradients (advantage 1) on PER_SAMPLE decisions: how concentrated the batch gradient's
    # mass is, sum_i |∇ log π_i|², in its top 1 % of decisions
    norms = th.tensor([float(gradient(perm[i : i + 1], th.ones(n)).norm()) for i in range(PER_SAMPLE)])
    squares = (norms**2).sort(descending=True).values
    top = max(1, PER_SAMPLE // 100)
    return dict(seed=seed, decisions=n, top1_share=float(squares[:top].sum() / squares.sum()),
                norm_max_over_median=float(norms.max() / norms.median()),
                rewarded_decisions=float((buffer.rewards > 0).sum()),
                grad_norm=float(full.norm()), parameters=int(full.numel()),
                cosine_mean=float(np.mean(found["cosine"])), cosine_std=float(np.std(found["cosine"])),
                relative_difference=float(np.mean(found["relative"])),
                shuffled_cosine_mean=float(np.mean(found["shuffled"])))  # fmt: skip


def markdown(record: dict) -> str:
    head = ("| policy | rollout seed | rewarded decisions | split-half cosine (mean ± std) | "
            "abs(g1 - g2) / abs(g1 + g2) | cosine, advantages shuffled | top 1 % share of sum abs(grad log π)² | "
            "max / median abs(grad log π) |")  # fmt: skip
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for row in record["rows"]:
        lines.append(f"| {row['policy']} | {row['seed']} | {row['rewarded_decisions']:.0f} of {row['decisions']} | "
                     f"{row['cosine_mean']:.3f} ± {row['cosine_std']:.3f} | {row['relative_difference']:.2f} | "
                     f"{row['shuffled_cosine_mean']:.3f} | {row['top1_share']:.3f} | "
                     f"{row['norm_max_over_median']:.1f} |")  # fmt: skip
    intro = __doc__.split("\n\n")[0].replace("\n", " ")
    return (f"# Split-half agreement of the policy gradient on push-v3 (benchmarks/gradient_agreement.py)\n\n"
            f"{intro}\n\n{record['splits']} random splits of one rollout per policy and seed; the control "
            "shuffles the advantages across the batch first (no information: its cosine is what the log-prob "
            "gradients share regardless of reward).\n\n" + "\n".join(lines) + "\n")  # fmt: skip


def main() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_dvla  # noqa: F401  (registers the env ids)

    th.set_num_threads(1)
    rows = []
    builds: list[tuple[str, Callable[[Any, int], Any]]] = [
        (f"DVLA SFT ({SFT.name}, K = 2)", dvla_model),
        (f"DVLA SFT ({SFT.name}, K = 1)", partial(dvla_model, k=1)),
        (f"BC-Gaussian at its start ({ANCHOR.name})", gaussian_model),
    ]
    for name, build in builds:
        for seed in SEEDS:
            env = make_vec_env(ENV, n_envs=N_ENVS, seed=seed)
            rows.append(dict(policy=name, **agreement(build(env, seed), seed)))
            env.close()
            print(rows[-1], flush=True)
    record = dict(env=ENV, n_envs=N_ENVS, n_steps=N_STEPS, splits=SPLITS, per_sample=PER_SAMPLE, gamma=GAMMA,
                  seeds=list(SEEDS), machine=machine(), rows=rows)  # fmt: skip
    publish("gradient_agreement", record, markdown)


if __name__ == "__main__":
    main()
