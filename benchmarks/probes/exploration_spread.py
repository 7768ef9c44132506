"""How far each policy's *sampled* actions spread around its greedy chunk on the same states: the exploration that
PPO's updates act on, for the DVLA vs BC-Gaussian gap on push-v3 (benchmarks/results/rl/headline.md).

For every state ``s`` of a fixed set, each policy draws ``N`` chunks ``a⁽¹⁾ … a⁽ᴺ⁾ ∈ [-1, 1]^{H×D}`` (its own
rollout sampling: the DVLA policy's K-step denoising at T = 1, the Gaussian's ``tanh(μ + σ ε)``) and the script
reports, averaged over states and the ``H·D`` entries ``j``:

- ``spread``: the per-entry standard deviation ``std_n a⁽ⁿ⁾_j`` (ddof 0);
- ``frozen``: the fraction of entries whose ``N`` draws are all equal (a discrete policy's exploration can be
  exactly zero there);
- ``off_greedy``: ``mean_n |a⁽ⁿ⁾_j − ā_j|`` with ``ā`` the policy's greedy chunk.

Protocol: the states are every decision of 8 greedy episodes of the push-v3 10-demo SFT zip (evaluation seeds
0–7 of ``sb3_dvla/MetaWorld-push-v3``, chunk 8 × 4); ``N`` = 64 draws per state, torch seed 0, one thread. The
policies: that SFT zip (issue 16's, raw observations; also at rollout temperature 1.6), the defaults SFT zip of the
BC anchor's demos (standardised observations), the DVLA run trained from the first at the BC-Gaussian's PPO step
(``mt1-push-sft10-k2-gaussrecipe-s0``), the BC anchor as the BC-Gaussian run's first update samples it
(``σ = exp(log_std_init) = exp(−1)`` before the tanh, ``zoo_configs/ppo_gaussian_bc.yml``) and the BC-Gaussian
run's final model (``hl-gauss-bc-push-s0``).

    python benchmarks/probes/exploration_spread.py   # writes benchmarks/results/exploration_spread.{json,md}
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
import torch as th
from common import RL_RESULTS, bc_gaussian, publish  # benchmarks/common.py
from experiments import ONE_TASK_DEFAULTS, PUSH_MT1, PUSH_MT1_SFT  # benchmarks/experiments.py

ENV, SFT = PUSH_MT1, PUSH_MT1_SFT  #: issue 16's SFT zip, raw observations (the earlier one-task cells)
DEFAULT_SFT, ANCHOR = ONE_TASK_DEFAULTS[PUSH_MT1]  #: standardised observations (hl-dvla-push) and its BC anchor
DVLA_RL = RL_RESULTS / "models" / "mt1-push-sft10-k2-gaussrecipe-s0.zip"
GAUSS_RL = RL_RESULTS / "models" / "hl-gauss-bc-push-s0.zip"
EPISODES, DRAWS = 8, 64
HOT = 1.6  #: SimpleVLA-RL's rollout temperature, the scale.md push-v3 cell "rollout T = 1.6 from the start"

Sampler = Callable[[np.ndarray, bool], np.ndarray]  # (S, obs_dim), deterministic -> (S, H, D)


def states(sft: Path, episodes: int = EPISODES) -> np.ndarray:
    """Every decision's observation of ``episodes`` greedy episodes of the SFT zip: ``(S, obs_dim)``."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    import sb3_dvla  # noqa: F401  (registers the env ids)

    model = PPO.load(sft, device="cpu")
    env = gym.make(ENV)
    seen = []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            seen.append(np.asarray(obs, dtype=np.float32))
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    env.close()
    return np.stack(seen)


def model_sampler(model: Any) -> Sampler:
    """An SB3 model's ``predict``, as chunks."""
    shape = tuple(model.action_space.shape or ())

    def sample(obs: np.ndarray, deterministic: bool) -> np.ndarray:
        return np.asarray(model.predict(obs, deterministic=deterministic)[0]).reshape(len(obs), *shape)

    return sample


def sb3_sampler(path: Path, temperature: float | None = None) -> Sampler:
    """A saved SB3 model's ``predict``; ``temperature``: a DVLA policy's rollout temperature instead of its own."""
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    if temperature is not None:
        from sb3_dvla import DVLAPolicy

        if not isinstance(model.policy, DVLAPolicy):
            raise ValueError(f"{path} holds a {type(model.policy).__name__}: only a DVLAPolicy has a temperature")
        model.policy.temperature = temperature
    return model_sampler(model)


def anchor_sampler(path: Path) -> Sampler:
    """The BC-Gaussian before its first update: the YAML's policy with the anchor's weights copied in
    (``common.bc_gaussian``), sampled by ``predict``."""
    import gymnasium as gym

    return model_sampler(bc_gaussian(gym.make(ENV), ENV, seed=0, anchor=path))


def spread_of(sample: Sampler, obs: np.ndarray, draws: int = DRAWS) -> dict[str, float]:
    """``spread``, ``frozen`` and ``off_greedy`` (module docstring) of one policy on the states ``obs``."""
    greedy = sample(obs, True)  # (S, H, D)
    drawn = np.stack([sample(obs, False) for _ in range(draws)])  # (N, S, H, D)
    return dict(
        spread=float(drawn.std(axis=0).mean()),
        frozen=float((drawn == drawn[:1]).all(axis=0).mean()),
        off_greedy=float(np.abs(drawn - greedy[None]).mean()),
    )


def markdown(record: dict) -> str:
    lines = ["| policy | spread (std per entry) | frozen entries | mean abs(sampled - greedy) |", "|---|---|---|---|"]
    for row in record["rows"]:
        lines.append(f"| {row['policy']} | {row['spread']:.4f} | {row['frozen']:.3f} | {row['off_greedy']:.4f} |")
    intro = __doc__.split("\n\n")[0].replace("\n", " ")
    return (f"# Sampled-action spread on push-v3 (benchmarks/probes/exploration_spread.py)\n\n{intro}\n\n"
            f"{record['states']} states, {record['draws']} draws each; actions in [-1, 1].\n\n"
            + "\n".join(lines) + "\n")  # fmt: skip


def main() -> None:
    th.set_num_threads(1)
    th.manual_seed(0)
    obs = states(SFT, EPISODES)  # constants read at call time
    policies: list[tuple[str, Sampler]] = [
        (f"DVLA SFT ({SFT.name}, K = 2)", sb3_sampler(SFT)),
        (f"DVLA SFT, defaults ({DEFAULT_SFT.name}: standardised observations), K = 2", sb3_sampler(DEFAULT_SFT)),
        (f"DVLA SFT at rollout T = {HOT} (the `-paper-group-T{HOT}` runs' sampling)", sb3_sampler(SFT, HOT)),
        (f"DVLA after RL at the BC-Gaussian's PPO step ({DVLA_RL.stem})", sb3_sampler(DVLA_RL)),
        (f"BC-Gaussian at its start ({ANCHOR.name}, sigma = exp(-1))", anchor_sampler(ANCHOR)),
        (f"BC-Gaussian after RL ({GAUSS_RL.stem})", sb3_sampler(GAUSS_RL)),
    ]
    rows = []
    for name, sample in policies:
        th.manual_seed(0)
        rows.append(dict(policy=name, **spread_of(sample, obs, DRAWS)))
        print(rows[-1], flush=True)
    record = dict(env=ENV, states=len(obs), draws=DRAWS, episodes=EPISODES, rows=rows)
    publish("exploration_spread", record, markdown)


if __name__ == "__main__":
    main()
