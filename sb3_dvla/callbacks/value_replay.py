"""``ValueReplay``: refit the value head on recent rollouts before each PPO update, then recompute the advantages.

Why: with the recipe's 512 decisions per update a rollout holds about eight episodes, i.e. eight task variations
(object and goal placements). On a one-task Meta-World run most of the variance of the sparse return is *between*
variations (measured by benchmarks/variation_outcomes.py for the 10-demo push SFT policy), so a
critic fitted to one rollout at a time cannot learn ``V`` as a function of the variation, and PPO's advantages then
mostly say which variation an episode had, not which actions helped. The value head is a small MLP on the
first-pass state ``h⁽⁰⁾``, so it can be fitted on many more variations at little cost.

What, at the end of every rollout (after SB3 computed returns and advantages, before ``PPO.train``):

1. append the rollout's observations and value targets ``R`` (SB3's ``returns`` = GAE(λ) advantages + values,
   computed with the critic of that time) to a FIFO of the last ``n_rollouts`` rollouts;
2. recompute ``h⁽⁰⁾(s)`` with the current denoiser for every stored observation (no gradient: only the head
   learns here, whatever ``detach_value_input`` says) and minimise ``mean (V(h⁽⁰⁾) − R)²`` over the FIFO with
   Adam for ``n_epochs`` epochs of ``batch_size`` minibatches;
3. replace the rollout buffer's ``values`` by the refitted ``V(s_t)`` and rerun
   ``compute_returns_and_advantage`` with the refitted ``V`` of the last observation, so PPO's advantages (and its
   value-clipping anchor) use the refitted critic.

The actor is not touched, so the first-epoch PPO ratio is still exactly 1. Logged: ``train/value_replay_loss``
(last epoch), ``train/value_replay_ev_before`` / ``_after`` (explained variance of the rollout's targets by the
critic before and after the refit) and ``train/value_replay_size`` (decisions in the FIFO).

Shape legend: ``N`` decisions in the FIFO, ``T`` rollout steps per env, ``E`` envs.
"""

from __future__ import annotations

from collections import deque
from typing import cast

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.utils import explained_variance, obs_as_tensor

from sb3_dvla.policy import DVLAPolicy

Obs = np.ndarray | dict[str, np.ndarray]


def _flatten(obs: Obs) -> Obs:
    """``(T, E, *shape)`` buffer observations (or a dict of them) -> ``(T·E, *shape)``, time-major.

    The same order as ``buffer.returns.reshape(-1)``, which it is paired with. (``DVLAMetrics`` uses SB3's
    env-major ``swap_and_flatten`` on all the arrays it pairs; neither mixes the two orders.)
    """
    if isinstance(obs, dict):
        return {k: v.reshape(-1, *v.shape[2:]) for k, v in obs.items()}
    return obs.reshape(-1, *obs.shape[2:])


def _concat(parts: list[Obs]) -> Obs:
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}  # type: ignore[index]
    return np.concatenate(parts)  # type: ignore[arg-type]


def _rows(obs: Obs, idx: slice | np.ndarray) -> Obs:
    return {k: v[idx] for k, v in obs.items()} if isinstance(obs, dict) else obs[idx]


class ValueReplay(BaseCallback):
    """Fit the value head on the last ``n_rollouts`` rollouts before every PPO update (see the module docstring).

    :param n_rollouts: rollouts kept in the FIFO (the current one included); ``1`` refits on the current rollout.
    :param n_epochs: passes over the FIFO per update.
    :param batch_size: minibatch size of the refit.
    :param learning_rate: Adam step size of the refit; ``None``: the policy's value-head learning rate.
    :param feature_batch: observations per no-grad first pass when computing ``h⁽⁰⁾`` (memory only).
    """

    def __init__(
        self,
        n_rollouts: int = 8,
        n_epochs: int = 10,
        batch_size: int = 256,
        learning_rate: float | None = None,
        feature_batch: int = 2048,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        for name, value in (("n_rollouts", n_rollouts), ("n_epochs", n_epochs), ("batch_size", batch_size)):
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if learning_rate is not None and not learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0 (or None for the policy's value lr), got {learning_rate!r}")
        self.n_rollouts, self.n_epochs, self.batch_size = int(n_rollouts), int(n_epochs), int(batch_size)
        self.learning_rate = learning_rate
        self.feature_batch = feature_batch
        self.fifo: deque[tuple[Obs, np.ndarray]] = deque(maxlen=self.n_rollouts)
        self.optimizer: th.optim.Optimizer | None = None
        self.last_stats: dict[str, float] = {}  # the last refit's loss, ev_before, ev_after and size

    @property
    def policy(self) -> DVLAPolicy:
        return cast(DVLAPolicy, self.model.policy)

    def _on_training_start(self) -> None:
        policy = self.model.policy
        if not isinstance(policy, DVLAPolicy) or not isinstance(self.model, OnPolicyAlgorithm):
            raise TypeError(f"ValueReplay needs PPO with a DVLAPolicy, got {type(policy).__name__}")
        lr = self.learning_rate
        if lr is None:  # the value head's own lr: the policy's value_learning_rate, else PPO's lr
            lr = policy.value_learning_rate or float(self.model.lr_schedule(1.0))
        self.optimizer = th.optim.Adam(cast(th.nn.Module, policy.value_net).parameters(), lr=lr)

    def _h0(self, obs: Obs) -> th.Tensor:
        """``(N, E_h)`` first-pass states of ``obs`` under the current denoiser, without gradient."""
        policy = self.policy
        n = len(next(iter(obs.values()))) if isinstance(obs, dict) else len(obs)
        with th.no_grad():
            parts = [
                policy.first_pass(obs_as_tensor(_rows(obs, slice(i, i + self.feature_batch)), policy.device))
                for i in range(0, n, self.feature_batch)
            ]
        return th.cat(parts)

    def _on_rollout_end(self) -> None:
        buffer = cast(OnPolicyAlgorithm, self.model).rollout_buffer
        policy = self.policy
        assert self.optimizer is not None
        n_current = buffer.returns.size
        self.fifo.append((_flatten(buffer.observations), buffer.returns.reshape(-1).copy()))
        obs = _concat([o for o, _ in self.fifo])
        targets = th.as_tensor(np.concatenate([r for _, r in self.fifo]), dtype=th.float32, device=policy.device)
        h0 = self._h0(obs)  # (N, E_h)
        ev_before = explained_variance(buffer.values.reshape(-1), buffer.returns.reshape(-1))
        epoch_loss = float("nan")
        for _ in range(self.n_epochs):
            order = th.randperm(len(targets), device=policy.device)
            total = 0.0
            for start in range(0, len(targets), self.batch_size):
                idx = order[start : start + self.batch_size]
                loss = th.nn.functional.mse_loss(policy.value_of(h0[idx]).flatten(), targets[idx])
                self.optimizer.zero_grad()
                loss.backward()
                self.optimizer.step()
                total += float(loss.detach()) * len(idx)
            epoch_loss = total / len(targets)
        with th.no_grad():  # the current rollout is the FIFO's last n_current rows
            values = policy.value_of(h0[-n_current:]).flatten().cpu().numpy()
            last = policy.predict_values(obs_as_tensor(self.locals["new_obs"], policy.device))
        buffer.values = values.reshape(buffer.values.shape).astype(buffer.values.dtype)
        buffer.compute_returns_and_advantage(last_values=last, dones=self.locals["dones"])
        ev_after = explained_variance(values, targets[-n_current:].cpu().numpy())
        self.last_stats = dict(loss=epoch_loss, ev_before=float(ev_before), ev_after=float(ev_after), size=len(targets))
        for key, value in self.last_stats.items():
            self.logger.record(f"train/value_replay_{key}", value)

    def _on_step(self) -> bool:
        return True
