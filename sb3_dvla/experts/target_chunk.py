"""The exact expert of the TargetChunk test env: emits the bin centre of each target token."""

from __future__ import annotations

import numpy as np

from sb3_dvla.envs.target_chunk import TargetChunkEnv


class TargetChunkExpert:
    """Knows the targets (from the env's ``target_seed``) and counts steps since :meth:`reset`.

    :param env_kwargs: the TargetChunk kwargs the data is collected with (defaults: the registered env).
    """

    name = "target-chunk-oracle"

    def __init__(self, **env_kwargs: int) -> None:
        env = TargetChunkEnv(**env_kwargs)  # type: ignore[arg-type]
        self.targets, self.n_bins = env.targets, env.n_bins
        self._t = 0

    def reset(self) -> None:
        self._t = 0

    def act(self, obs: np.ndarray | dict) -> np.ndarray:
        one_hot = obs["task_id"] if isinstance(obs, dict) else obs
        target = self.targets[int(np.argmax(one_hot)), self._t]
        self._t += 1
        return (-1.0 + (target + 0.5) * 2.0 / self.n_bins).astype(np.float32)
