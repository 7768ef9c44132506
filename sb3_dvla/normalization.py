"""Observation standardisation inside the policy: ``ObsStandardizer``, an SB3 features extractor.

Shape legend: ``B`` batch, ``F`` flattened observation features (all keys of a Dict observation, concatenated in
the space's key order, as SB3's ``CombinedExtractor`` does).

    features = clip((flatten(obs) − μ) / σ, −c, c)                 (hidden = ())
    features = MLP_ReLU(clip((flatten(obs) − μ) / σ, −c, c))       (hidden = (W_1, ..., W_n): F -> W_n)

``μ`` and ``σ`` are buffers of the policy, so they are saved in the model zip, loaded with it and applied
identically in SFT, RL rollouts, replay and ``predict``; nothing depends on ``VecNormalize``. Until
:meth:`ObsStandardizer.fit` is called (``sb3-dvla sft`` calls it with the training demos' observations) they are
``μ = 0, σ = 1``: the identity. Constant features (``σ < eps``) get ``σ = 1``; the others are floored at
``min_std`` (in the observation's own units): ``σ ← max(σ, min_std)``. The floor matters on small demo sets, where
a feature that barely moves in the demos (such as a gripper opening) would otherwise be magnified many times
over and fitted as if it carried the action; ``benchmarks/sft_sweep.py`` measures it.

Use it with ``DVLAPolicy(normalize_observations=True)`` (or ``features_extractor_class=sb3_dvla.ObsStandardizer``).
When the env is also wrapped in ``VecNormalize(norm_obs=True)`` the observations would be standardised twice:
:class:`sb3_dvla.InitFromModel` refuses that combination.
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
    :raises ValueError: for image or other non-Box observations.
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
    ) -> None:
        parts = observation_space.spaces if isinstance(observation_space, spaces.Dict) else {None: observation_space}
        for key, space in parts.items():
            if not isinstance(space, spaces.Box) or is_image_space(space, check_channels=False):
                raise ValueError(f"ObsStandardizer needs flat Box observations, got {space!r} for key {key!r}")
        dim = sum(get_flattened_obs_dim(space) for space in parts.values())
        widths = (dim, *hidden)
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

    def fit(self, observations: np.ndarray | dict[str, np.ndarray]) -> None:
        """Set ``μ, σ`` from a batch of observations (arrays, or a dict of arrays for Dict spaces).

        :raises ValueError: for an empty batch or missing keys.
        """
        if isinstance(observations, dict):
            obs: Any = {k: th.as_tensor(np.asarray(v)) for k, v in observations.items()}
        else:
            obs = th.as_tensor(np.asarray(observations))
        flat = self._flatten(obs).double()
        if flat.shape[0] < 2:
            raise ValueError(f"fitting observation statistics needs at least 2 observations, got {flat.shape[0]}")
        mean, std = flat.mean(0), flat.std(0)
        # constant features pass through centred; the others are floored at min_std
        std = th.where(std < self.eps, th.ones_like(std), std.clamp(min=self.min_std))
        with th.no_grad():
            self.mean.copy_(mean.float())
            self.std.copy_(std.float())
            self.fitted.fill_(True)

    def forward(self, observations: Any) -> th.Tensor:
        standardised = ((self._flatten(observations) - self.mean) / self.std).clamp(-self.clip, self.clip)  # (B, F)
        return self.encoder(standardised)
