"""``RunningObsStatistics``: the policy's observation standardisation estimated from the rollouts themselves.

For RL without demos (``DVLAPolicy(normalize_observations=True)`` and no SFT zip), the statistics that
``sb3-dvla sft`` would fit on the demos come from every observation the run has seen instead. Shape legend:
``B`` observations in a batch, ``F`` flattened features.

Running moments (``n``, ``μ``, ``M2``), merged batch by batch (Chan, Golub and LeVeque's parallel update) with a
batch of ``m`` observations of mean ``μ_B`` and sum of squared deviations ``M2_B``::

    δ = μ_B − μ                                               (F,)
    n' = n + m,   μ' = μ + δ·m/n',   M2' = M2 + M2_B + δ²·n·m/n'
    σ = sqrt(M2' / (n' − 1))                                  (the unbiased std, as ObsStandardizer.fit uses)

then ``ObsStandardizer.set_statistics(μ', σ)`` (constant features σ = 1, the ``min_std`` floor).

Exactness: the statistics change only at the start of a rollout, from the observations of the rollouts before it
(the first rollout uses the run's initial observations), and stay fixed while the rollout is collected and while
PPO trains on it. So every replayed log-prob uses exactly the statistics its path was sampled with, and the first
minibatch's ratio stays exactly 1. (``VecNormalize`` instead moves its statistics at every step and stores
normalised observations in the buffer; here the buffer holds the raw ones.)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from torch import nn

from sb3_dvla.normalization import ObsStandardizer, refuse_double_standardisation


class RunningObsStatistics(BaseCallback):
    """Standardise the policy's observations with a running estimate over every rollout observation (see the
    module docstring).

    For a policy whose statistics were not fitted from demos; a policy that already has fitted statistics at the
    first rollout (an SFT zip loaded by :class:`sb3_dvla.InitFromModel`, or ``ObsStandardizer.fit``) is refused,
    because moving them would change what the SFT policy sees. A :attr:`DVLAPolicy.reference` keeps its own
    statistics. The moments are attributes, so :class:`sb3_dvla.Resumable` checkpoints and restores them.

    :raises ValueError: (at the first rollout) without an ``ObsStandardizer`` in the policy, with statistics
        already fitted, or with ``VecNormalize(norm_obs=True)`` on the env.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.count = 0  #: ``n``, observations merged so far
        self.mean: np.ndarray | None = None  #: ``(F,)`` ``μ``
        self.m2: np.ndarray | None = None  #: ``(F,)`` ``M2``
        self.pending: list[Any] = []  #: raw observation batches (arrays or dicts of arrays) since the last merge

    def _standardizers(self) -> list[ObsStandardizer]:
        """The policy's ObsStandardizer modules, the frozen reference's excluded."""
        policy = self.model.policy
        reference = getattr(policy, "reference", None)
        skip = {id(m) for m in reference.modules()} if isinstance(reference, nn.Module) else set()
        return [m for m in policy.modules() if isinstance(m, ObsStandardizer) and id(m) not in skip]

    def _check_first_rollout(self) -> None:
        extractors = self._standardizers()
        if not extractors:
            raise ValueError(
                "RunningObsStatistics estimates the statistics of the policy's ObsStandardizer: build the policy "
                "with policy_kwargs=dict(normalize_observations=True)"
            )
        if any(bool(e.fitted) for e in extractors):
            raise ValueError(
                "the policy's observation statistics are already fitted (from demos by sb3-dvla sft, or by "
                "ObsStandardizer.fit); RunningObsStatistics would move what that policy sees. Drop the callback"
            )
        refuse_double_standardisation(self.model)

    def _on_rollout_start(self) -> None:
        if self.count == 0 and not self.pending:  # the run's first rollout: its initial observations
            self._check_first_rollout()
            self.pending.append(_copy(self.model._last_obs))
        self._merge()

    def _on_step(self) -> bool:
        self.pending.append(_copy(self.locals["new_obs"]))  # flattened once per rollout, in _merge
        return True

    def _merge(self) -> None:
        """Fold :attr:`pending` into the moments and set every standardiser's ``μ, σ`` from them (needs n ≥ 2)."""
        if not self.pending:
            return
        extractors = self._standardizers()
        batch = np.concatenate([extractors[0].flat_features(obs) for obs in self.pending])  # (B, F)
        self.pending = []
        m, batch_mean = len(batch), batch.mean(0)
        batch_m2 = ((batch - batch_mean) ** 2).sum(0)
        if self.mean is None or self.m2 is None:
            self.count, self.mean, self.m2 = m, batch_mean, batch_m2
        else:
            n = self.count + m
            delta = batch_mean - self.mean
            self.mean = self.mean + delta * m / n
            self.m2 = self.m2 + batch_m2 + delta**2 * self.count * m / n
            self.count = n
        if self.count < 2:
            return
        std = np.sqrt(self.m2 / (self.count - 1))
        for extractor in extractors:
            extractor.set_statistics(self.mean, std)
        self.logger.record("train/obs_statistics_count", self.count)


def _copy(obs: Any) -> Any:
    """A copy of a VecEnv observation batch (an array, or a dict of arrays), safe from buffers reused later."""
    return {k: np.array(v) for k, v in obs.items()} if isinstance(obs, dict) else np.array(obs)
