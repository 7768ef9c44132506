"""The continuous behaviour-cloning anchor: an MSE-trained MLP on the same demonstration chunks as SFT.

Shape legend: ``B`` batch, ``F`` observation features, ``H`` chunk length, ``D`` action dims.

    â = a_low + (a_high − a_low) · (tanh(MLP(standardise(s))) + 1) / 2        (B, H, D)
    ℓ = Σ_{valid h, d} (â_{h,d} − a_{h,d})² / Σ valid

``standardise`` is :class:`sb3_dvla.ObsStandardizer` fitted on the training demos; ``valid`` drops the padding of
chunks that run past an episode's end (as in SFT). The anchor predicts a whole chunk from one observation and is
executed as the DVLA policy is (the chunk wrapper runs it open loop), so the two differ only in the action head:
continuous regression vs masked discrete diffusion. It answers SB3's ``predict`` (deterministic either way), so
the evaluation harness runs it unchanged:

    agent = train_bc(["sb3_dvla/metaworld-reach-v3/expert-v0"], "bc.pt", root="datasets")
    rows = evaluate_units(lambda _k: agent, task_units(["sb3_dvla/MetaWorld-reach-v3"]), [0], 50,
                          modes=["deterministic"], chunk_size=agent.chunk_size)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from torch import nn

from sb3_dvla.data.samples import load_chunk_samples, take_observations
from sb3_dvla.normalization import ObsStandardizer


@dataclass
class BCConfig:
    """Continuous BC settings."""

    hidden: tuple[int, ...] = (256, 256)
    epochs: int = 200
    batch_size: int = 256
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    val_fraction: float = 0.1  #: share of episodes held out; the epoch with the lowest validation loss is kept
    chunk_size: int = 8
    drop_partial_chunks: bool = False  #: train only on chunks that lie inside their episode (as SFTConfig)
    max_episodes: int | None = None
    seed: int = 0


class BCAgent(nn.Module):
    """``s -> (H, D)`` chunk by an MLP on standardised observations, squashed into the action bounds."""

    def __init__(self, observation_space: gym.Space, action_space: gym.spaces.Box, chunk_size: int,
                 hidden: tuple[int, ...] = (256, 256)) -> None:  # fmt: skip
        super().__init__()
        self.observation_space, self.action_space, self.chunk_size = observation_space, action_space, chunk_size
        self.normalizer = ObsStandardizer(observation_space)
        layers: list[nn.Module] = []
        width = self.normalizer.features_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        self.action_dim = int(np.prod(action_space.shape))
        self.net = nn.Sequential(*layers, nn.Linear(width, chunk_size * self.action_dim))
        self.low: th.Tensor
        self.high: th.Tensor
        self.register_buffer("low", th.as_tensor(np.asarray(action_space.low, dtype=np.float32)).reshape(-1))
        self.register_buffer("high", th.as_tensor(np.asarray(action_space.high, dtype=np.float32)).reshape(-1))

    def forward(self, obs: Any) -> th.Tensor:
        squashed = (th.tanh(self.net(self.normalizer(obs))).reshape(-1, self.chunk_size, self.action_dim) + 1) / 2
        return self.low + (self.high - self.low) * squashed  # (B, H, D)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:  # fmt: skip
        """SB3's ``predict``: ``(B, H, D)`` chunks for a batch (a single observation gives ``(H, D)``)."""
        single = not isinstance(observation, dict) and np.asarray(observation).ndim == 1
        if isinstance(observation, dict):
            obs: Any = {k: th.as_tensor(np.asarray(v), dtype=th.float32) for k, v in observation.items()}
        else:
            array = np.asarray(observation, dtype=np.float32)
            obs = th.as_tensor(array[None] if single else array)
        with th.no_grad():
            chunk = self(obs).numpy()
        return (chunk[0] if single else chunk), None


def train_bc(datasets: list[str], out: str | Path, *, root: str | Path = "datasets",
             config: BCConfig | None = None) -> BCAgent:  # fmt: skip
    """Train the anchor on Minari datasets of one env (``sb3-dvla collect``) and save it to ``out`` (torch file).

    :raises ValueError: for datasets of different spaces (via the chunk loader) or without a recorded env.
    """
    from sb3_dvla.data.samples import batch_obs, split_episodes
    from sb3_dvla.sft import dataset_env

    config = config or BCConfig()
    env_id, env_kwargs = dataset_env(datasets[0], root)
    make_kwargs = {k: v for k, v in env_kwargs.items() if k != "fixed_task"} | {"chunk_size": None}
    env = gym.make(env_id, **make_kwargs)
    samples = load_chunk_samples(datasets, config.chunk_size, root=root, max_episodes=config.max_episodes)
    th.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    train_idx, val_idx = split_episodes(samples, config.val_fraction, rng)
    if config.drop_partial_chunks:
        full: np.ndarray = np.asarray(samples.valid.all(axis=1))
        train_idx, val_idx = train_idx[full[train_idx]], val_idx[full[val_idx]]
    assert isinstance(env.action_space, gym.spaces.Box)
    agent = BCAgent(env.observation_space, env.action_space, config.chunk_size, config.hidden)
    obs = samples.observations
    agent.normalizer.fit(take_observations(obs, train_idx))
    target = th.as_tensor(samples.chunks, dtype=th.float32)  # (N, H, D)
    valid = th.as_tensor(samples.valid, dtype=th.float32).unsqueeze(-1).expand_as(target)  # (N, H, D)
    optimizer = th.optim.AdamW(agent.net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)

    def loss_of(index: np.ndarray) -> th.Tensor:
        err = (agent(batch_obs(obs, index)) - target[index]) ** 2 * valid[index]
        return err.sum() / valid[index].sum().clamp(min=1)

    best, best_state = float("inf"), {k: v.clone() for k, v in agent.state_dict().items()}
    for _ in range(config.epochs):
        order = rng.permutation(train_idx)
        for start in range(0, len(order), config.batch_size):
            loss = loss_of(order[start : start + config.batch_size])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        with th.no_grad():
            score = float(loss_of(val_idx if len(val_idx) else train_idx))
        if score < best:
            best, best_state = score, {k: v.clone() for k, v in agent.state_dict().items()}
    agent.load_state_dict(best_state)
    agent.eval()
    th.save(dict(state_dict=agent.state_dict(), config=asdict(config), env_id=env_id, env_kwargs=make_kwargs,
                 datasets=list(datasets), best_val_loss=best), out)  # fmt: skip
    return agent


def load_bc(path: str | Path) -> BCAgent:
    """The anchor saved by :func:`train_bc`."""
    saved = th.load(path, weights_only=False)
    env = gym.make(saved["env_id"], **saved["env_kwargs"])
    config = saved["config"]
    assert isinstance(env.action_space, gym.spaces.Box)
    agent = BCAgent(env.observation_space, env.action_space, config["chunk_size"], tuple(config["hidden"]))
    agent.load_state_dict(saved["state_dict"])
    return agent.eval()
