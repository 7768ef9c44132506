"""Where a BC-initialised Gaussian's approx KL comes from: samples whose action sits at the tanh's clamp.

From a ``SquashedGaussianPolicy``'s weights (a ``sb3_dvla.Resumable`` checkpoint, or the committed policy state
this script saves from one), for ``clip_mean`` None (unclipped) and 5 on the *same* weights, with the push-v3 entry
of ``zoo_configs/ppo_gaussian_bc.yml`` (its ``policy_kwargs``, ``n_envs``, ``n_steps``, ``batch_size``,
``learning_rate`` and ``clip_range``; the options below override the sizes and the step):

1. one rollout of ``n_envs × n_steps`` decisions on push-v3 (seeded);
2. one Adam step at ``--lr`` on PPO's clipped surrogate over one minibatch of ``--batch`` (advantages normalised);
3. per sample ``j`` the approx KL ``(r_j − 1) − log r_j`` of the updated policy on the stored action
   (``r_j = π_new(a_j | s_j) / π_old(a_j | s_j)``, SB3's estimator), grouped by whether any of its ``H·D`` action
   entries is saturated (``|a| ≥ 1 − 1e-6``, where float32 ``atanh`` no longer recovers the pre-tanh sample).

    python benchmarks/probes/bc_saturation.py --checkpoint logs/RUN/checkpoint/checkpoint.pt   # saves the policy state
    python benchmarks/probes/bc_saturation.py                                                   # from the saved state

Writes ``results/bc_tune/saturation.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import torch as th
from common import ROOT, bc_gaussian, bc_gaussian_recipe, machine  # benchmarks/common.py

STATE = ROOT / "benchmarks" / "results" / "bc_tune" / "drifted_policy.pt"
OUT = ROOT / "benchmarks" / "results" / "bc_tune" / "saturation.json"
ENV = "sb3_dvla/MetaWorld-push-v3"
SATURATED = 1 - 1e-6
RECIPE = bc_gaussian_recipe(ENV)


def one_step_kl(state: dict, clip_mean: float | None, args: argparse.Namespace) -> dict:
    """Steps 1–3 of the module docstring for the weights ``state`` under ``clip_mean``."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import sb3_dvla  # noqa: F401  (registers the env ids)

    th.manual_seed(args.seed)
    env = VecNormalize(make_vec_env(ENV, n_envs=args.n_envs, seed=args.seed, env_kwargs=dict(chunk_size=8)),
                       norm_obs=False, norm_reward=True)  # fmt: skip
    model = bc_gaussian(env, ENV, seed=args.seed, policy_overrides=dict(clip_mean=clip_mean), n_steps=args.n_steps,
                        learning_rate=args.lr)  # fmt: skip
    if clip_mean is not None:  # the saved weights are an unclipped policy's: its mean layer is action_net.0 here
        state = {k.replace("action_net.", "action_net.0."): v for k, v in state.items()}
    model.policy.load_state_dict(state)
    _, callback = model._setup_learn(args.n_envs * args.n_steps)  # SB3's no-op callback (ConvertCallback(None))
    model.collect_rollouts(env, callback, model.rollout_buffer, args.n_steps)
    buffer = model.rollout_buffer
    n = args.n_envs * args.n_steps
    obs = th.as_tensor(buffer.observations.reshape(n, -1))  # (N, F)
    actions = th.as_tensor(buffer.actions.reshape(n, -1))  # (N, H·D) in [-1, 1]
    old = th.as_tensor(buffer.log_probs.reshape(n))  # (N,)
    advantages = th.as_tensor(buffer.advantages.reshape(n))
    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    saturated = (actions.abs() >= SATURATED).any(1)  # (N,) any entry at the clamp
    with th.no_grad():
        normal = model.policy.get_distribution(obs).distribution
        assert isinstance(normal, th.distributions.Normal)  # the Gaussian before the tanh
        mean = normal.mean  # (N, H·D) after the clip
    batch = th.randperm(n)[: args.batch]
    _, log_prob, _ = model.policy.evaluate_actions(obs[batch], actions[batch])
    ratio = th.exp(log_prob - old[batch])
    clip = RECIPE["clip_range"]
    clipped = th.clamp(ratio, 1 - clip, 1 + clip)
    loss = -th.min(ratio * advantages[batch], clipped * advantages[batch]).mean()
    model.policy.optimizer.zero_grad()
    loss.backward()
    model.policy.optimizer.step()
    with th.no_grad():
        _, new, _ = model.policy.evaluate_actions(obs, actions)
    log_ratio = new - old
    kl = (th.exp(log_ratio) - 1) - log_ratio  # (N,)

    def part(mask: th.Tensor) -> dict:
        return dict(samples=int(mask.sum()), mean_approx_kl=float(kl[mask].mean()) if mask.any() else None,
                    max_abs_log_ratio=float(log_ratio[mask].abs().max()) if mask.any() else None)  # fmt: skip

    return dict(clip_mean=clip_mean, max_abs_mean=float(mean.abs().max()),
                saturated_entries=float((actions.abs() >= SATURATED).float().mean()),
                approx_kl=float(kl.mean()), with_saturated_entry=part(saturated),
                without=part(~saturated))  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, default=None, help="a Resumable checkpoint.pt to save first")
    parser.add_argument("--lr", type=float, default=RECIPE["learning_rate"])
    parser.add_argument("--n-envs", type=int, default=RECIPE["n_envs"])
    parser.add_argument("--n-steps", type=int, default=RECIPE["n_steps"])
    parser.add_argument("--batch", type=int, default=RECIPE["batch_size"])
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--out", type=Path, default=OUT, help="where the record goes")
    args = parser.parse_args()
    th.set_num_threads(1)
    if args.checkpoint:
        saved = th.load(args.checkpoint, weights_only=False)
        th.save(dict(policy=saved["policy"], num_timesteps=saved["model"]["num_timesteps"]), STATE)
    saved = th.load(STATE, weights_only=False)
    rows = [one_step_kl(saved["policy"], clip, args) for clip in (None, 5.0)]
    record = dict(state=str(STATE.relative_to(ROOT)), decisions_trained=saved["num_timesteps"], env=ENV,
                  lr=args.lr, n_envs=args.n_envs, n_steps=args.n_steps, batch=args.batch, seed=args.seed,
                  machine=machine(), rows=rows)  # fmt: skip
    args.out.write_text(json.dumps(record, indent=1))
    for row in rows:
        print(json.dumps(row))


if __name__ == "__main__":
    main()
