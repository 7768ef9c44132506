"""Observation standardisation inside the policy: ``ObsStandardizer``, an SB3 features extractor.

Shape legend: ``B`` batch, ``F`` flattened observation features (all keys of a Dict observation, concatenated in
the space's key order, as SB3's ``CombinedExtractor`` does).

    z = clip((flatten(obs) − μ) / σ, −c, c)                        (B, F)
    features = z                                                   (hidden = (), task_dims = 0)
    features = MLP_ReLU(z)                                         (hidden = (W_1, ..., W_n): F -> W_n)

Explicit task conditioning (``task_dims = N > 0``): the last ``N`` raw observation features are a one-hot task id
``e`` (MT10 / MT50 observations end with one), and the features gain the per-task copy of ``z``::

    features = [z ; e_1·z ; ... ; e_N·z]                           (B, F + N·F), then the MLP if any

so the policy's linear conditioning map ``W·features`` becomes ``W_0·z + W_t·z`` for task ``t``: a shared and a
per-task map of the observation, instead of a shared map plus the additive task embedding that the one-hot
inside ``z`` alone gives.

``μ`` and ``σ`` are buffers of the policy, so they are saved in the model zip, loaded with it and applied
identically in SFT, RL rollouts, replay and ``predict``; nothing depends on ``VecNormalize``. Until
:meth:`ObsStandardizer.fit` is called (``sb3-dvla sft`` calls it with the training demos' observations) or
:meth:`ObsStandardizer.set_statistics` (the running estimate of :class:`sb3_dvla.RunningObsStatistics`, for RL
without demos) they are ``μ = 0, σ = 1``: the identity. Constant features (``σ < eps``) get ``σ = 1``; the
others are floored at ``min_std`` (in the observation's own units): ``σ ← max(σ, min_std)``. The floor matters on
small demo sets, where
a feature that barely moves in the demos (such as a gripper opening) would otherwise be magnified many times
over and fitted as if it carried the action; ``benchmarks/sft_sweep.py`` measures it.

Use it with ``DVLAPolicy(normalize_observations=True)`` (or ``features_extractor_class=sb3_dvla.ObsStandardizer``).
When the env is also wrapped in ``VecNormalize(norm_obs=True)`` the observations would be standardised twice:
:class:`sb3_dvla.InitFromModel` and :class:`sb3_dvla.RunningObsStatistics` refuse that combination
(:func:`refuse_double_standardisation`).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim, is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class ObsStandardizer(BaseFeaturesExtractor):
    """Flatten a Box or Dict observation and standardise it with stored statistics (see the module docstring).

    :param observation_space: Box, or Dict of Box, observations (no images).
    :param clip: ``c``, the bound of the standardised features.
    :param eps: features with ``σ < eps`` in the fitted batch count as constant (``σ = 1``).
    :param min_std: the floor of every other feature's ``σ``.
    :param hidden: widths of an optional ReLU MLP on the standardised features (its output, ReLU included, is the
        features); ``()`` = none, the features are the standardised observation.
    :param task_dims: ``N``, the length of the one-hot task id that ends the flattened observation (0: none); see
        the module docstring.
    :raises ValueError: for image or other non-Box observations, or ``task_dims`` outside ``[0, F)``.
    """

    mean: th.Tensor  #: ``(F,)`` μ (a buffer)
    std: th.Tensor  #: ``(F,)`` σ (a buffer)
    fitted: th.Tensor  #: whether :meth:`fit` has run (a buffer, so it travels in the zip)

    def __init__(
        self,
        observation_space: spaces.Space,
        clip: float = 10.0,
        eps: float = 1e-6,
        min_std: float = 0.0,
        hidden: tuple[int, ...] = (),
        task_dims: int = 0,
    ) -> None:
        parts = observation_space.spaces if isinstance(observation_space, spaces.Dict) else {None: observation_space}
        for key, space in parts.items():
            if not isinstance(space, spaces.Box) or is_image_space(space, check_channels=False):
                raise ValueError(f"ObsStandardizer needs flat Box observations, got {space!r} for key {key!r}")
        dim = sum(get_flattened_obs_dim(space) for space in parts.values())
        if not 0 <= task_dims < dim:
            raise ValueError(
                f"task_dims={task_dims} must lie in [0, {dim}) for a {dim}-feature observation: pass the length of "
                "the one-hot task id that ends the observation (10 for MT10), or 0 for none"
            )
        self.task_dims = int(task_dims)
        self._task_ids_checked = False  #: whether a batch has shown the one-hot layout (fit or the first forward)
        widths = (dim * (1 + self.task_dims), *hidden)
        super().__init__(observation_space, widths[-1])
        layers: list[nn.Module] = []
        for a, b in itertools.pairwise(widths):
            layers += [nn.Linear(a, b), nn.ReLU()]
        self.encoder = nn.Sequential(*layers)  #: ``()``: no layers, the identity
        self.keys = list(parts)
        self.clip, self.eps, self.min_std = float(clip), float(eps), float(min_std)
        if self.min_std < 0:
            raise ValueError(f"min_std must be >= 0, got {min_std}")
        self.register_buffer("mean", th.zeros(dim))
        self.register_buffer("std", th.ones(dim))
        self.register_buffer("fitted", th.tensor(False))

    def _flatten(self, obs: Any) -> th.Tensor:
        if self.keys == [None]:
            return obs.reshape(obs.shape[0], -1).float()
        return th.cat([obs[k].reshape(obs[k].shape[0], -1).float() for k in self.keys], dim=1)

    def flat_features(self, observations: np.ndarray | dict[str, np.ndarray]) -> np.ndarray:
        """A batch of raw observations (an array, or a dict of arrays for Dict spaces) as ``(B, F)`` float64, in
        the order the standardisation reads them.

        :raises ValueError: for missing keys.
        """
        if isinstance(observations, dict):
            missing = [k for k in self.keys if k not in observations]
            if missing:
                raise ValueError(f"observations lack the keys {missing} of the observation space")
            obs: Any = {k: th.as_tensor(np.asarray(v)) for k, v in observations.items()}
        else:
            obs = th.as_tensor(np.asarray(observations))
        return self._flatten(obs).double().numpy()

    def fit(self, observations: np.ndarray | dict[str, np.ndarray]) -> None:
        """Set ``μ, σ`` from a batch of observations (arrays, or a dict of arrays for Dict spaces): their mean and
        their (unbiased) standard deviation, through :meth:`set_statistics`.

        :raises ValueError: for fewer than 2 observations or missing keys.
        """
        flat = self.flat_features(observations)
        if flat.shape[0] < 2:
            raise ValueError(f"fitting observation statistics needs at least 2 observations, got {flat.shape[0]}")
        if self.task_dims:
            self._check_task_ids(th.as_tensor(flat[:, -self.task_dims :]))
        self.set_statistics(flat.mean(0), flat.std(0, ddof=1))

    def set_statistics(self, mean: np.ndarray, std: np.ndarray) -> None:
        """Set ``μ = mean`` and ``σ = std`` ``(F,)``, with the rule of the module docstring: a feature with
        ``σ < eps`` gets ``σ = 1``, every other ``σ ← max(σ, min_std)``.

        :raises ValueError: for arrays that are not ``(F,)`` or not finite.
        """
        mean, std = np.asarray(mean, dtype=np.float64), np.asarray(std, dtype=np.float64)
        if mean.shape != self.mean.shape or std.shape != self.std.shape:
            raise ValueError(f"statistics must have shape {tuple(self.mean.shape)}, got {mean.shape} / {std.shape}")
        if not (np.isfinite(mean).all() and np.isfinite(std).all()):
            raise ValueError("observation statistics must be finite")
        std = np.where(std < self.eps, 1.0, np.maximum(std, self.min_std))
        with th.no_grad():
            self.mean.copy_(th.as_tensor(mean, dtype=th.float32))
            self.std.copy_(th.as_tensor(std, dtype=th.float32))
            self.fitted.fill_(True)

    def _check_task_ids(self, ids: th.Tensor) -> None:
        """Raise unless every row of ``ids`` ``(B, N)`` is one-hot (the layout ``task_dims`` promises)."""
        if not (((ids == 0) | (ids == 1)).all() and (ids.sum(1) == 1).all()):
            raise ValueError(
                f"task_dims={self.task_dims}: the observation's last {self.task_dims} features are not a one-hot "
                "task id in these observations; pass the one-hot's length (10 for sb3_dvla/MetaWorld-MT10-v3), "
                "or task_dims=0"
            )
        self._task_ids_checked = True

    def forward(self, observations: Any) -> th.Tensor:
        flat = self._flatten(observations)  # (B, F)
        z = ((flat - self.mean) / self.std).clamp(-self.clip, self.clip)  # (B, F)
        if self.task_dims:
            task = flat[:, -self.task_dims :]  # (B, N), the raw one-hot
            if not self._task_ids_checked:  # once: an unfitted extractor (RL without demos) checks its first batch
                self._check_task_ids(task)
            z = th.cat([z, (task.unsqueeze(2) * z.unsqueeze(1)).flatten(1)], dim=1)  # (B, F + N·F): [z ; z·e_0 ; ...]
        return self.encoder(z)


def refuse_double_standardisation(model: Any) -> None:
    """Raise if ``model``'s policy standardises observations itself (an ``ObsStandardizer`` features extractor)
    and its env is also wrapped in ``VecNormalize(norm_obs=True)``.

    :raises ValueError: for that combination, saying what to change.
    """
    normalize = model.get_vec_normalize_env()
    extractor = getattr(model.policy, "features_extractor", None)
    if normalize is not None and normalize.norm_obs and isinstance(extractor, ObsStandardizer):
        raise ValueError(
            "the policy standardises observations itself (normalize_observations / ObsStandardizer) and the env "
            "is wrapped in VecNormalize(norm_obs=True): they would be standardised twice. Use norm_obs=False"
        )
