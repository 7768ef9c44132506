"""Same-variation groups of episodes across a VecEnv (for group baselines, GRPO / RLOO style).

:class:`VariationGroups` hands out task variations in *groups*: each variation seed drawn from the envs' training
pool is given to ``G = group_size`` consecutive episode starts, whichever envs they happen on. Every step's info
then names the episode's group:

- ``info["variation_group"]``: an int, unique per group for the life of the wrapper;
- ``info["variation_seed"]``: the group's variation seed (the same for all ``G`` episodes of a group).

How it works: each env keeps one variation *pre-assigned* for its next reset
(:meth:`sb3_dvla.envs.seeding.SeedPoolWrapper.set_next_variation`, reached through SB3's public ``env_method``, so
``DummyVecEnv`` and ``SubprocVecEnv`` both work). When an env's episode ends, SB3 auto-resets it with that
variation and the wrapper assigns the one after. So a group's ``G`` slots are taken in the order the envs start
their episodes, and the number of groups in flight stays about ``n_envs / G + n_envs``. The wrapper checks every
reset against what it assigned (``reset_infos``) and raises on a mismatch: variations never mix silently.

On :class:`sb3_dvla.envs.envpool_backend.EnvPoolVecEnv`, which cannot reset to a given variation, the wrapper
sets the VecEnv's own groups instead (a VecEnv with ``native_groups = True`` and ``set_group_size``: ``G``
sub-envs share an env seed, so their ``k``-th episodes share a variation) and passes its infos through; a
:class:`~sb3_dvla.RayVecEnv` of EnvPool shards forwards it to each shard.

The envs must have a :class:`~sb3_dvla.envs.seeding.SeedPoolWrapper` (every ``sb3_dvla/MetaWorld-*`` and
``sb3_dvla/Fetch*`` id has one). In rl-zoo YAML: ``vec_env_wrapper: [{sb3_dvla.VariationGroups: {group_size: 8}}]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn


class VariationGroups(VecEnvWrapper):
    """Give each task variation to ``group_size`` episodes (see the module docstring).

    :param venv: a VecEnv of envs with a seed pool.
    :param group_size: ``G >= 2`` episodes per variation.
    :param seed: seed of the variation draws (``PPO(seed=...)`` reseeds it through :meth:`seed`).
    :raises ValueError: for ``G < 2`` or envs without a seed pool.
    """

    def __init__(self, venv: VecEnv, group_size: int = 8, seed: int | None = None) -> None:
        super().__init__(venv)
        if int(group_size) != group_size or group_size < 2:
            raise ValueError(f"group_size must be an integer >= 2 (a group of 1 has no baseline), got {group_size!r}")
        self.group_size = int(group_size)
        self.native = bool(getattr(venv, "native_groups", False))  #: the VecEnv groups its own sub-envs (EnvPool)
        if self.native:
            venv.set_group_size(self.group_size)  # type: ignore[attr-defined]
        try:
            self.pool: tuple[int, ...] = tuple(venv.get_attr("pool", indices=[0])[0])
        except AttributeError as err:
            raise ValueError(
                "VariationGroups needs envs with a seed pool (sb3_dvla.envs.seeding.SeedPoolWrapper), e.g. the "
                "sb3_dvla/MetaWorld-* and sb3_dvla/Fetch* ids"
            ) from err
        self._rng = np.random.default_rng(seed)
        self._group = -1  # id of the group slots are taken from
        self._variation = -1
        self._slots_left = 0
        n = self.num_envs
        self.current: list[tuple[int, int]] = [(-1, -1)] * n  #: (group, variation) of each env's running episode
        #: ... of its next episode
        self.upcoming: list[tuple[int, int]] = [] if self.native else [self._assign(i) for i in range(n)]

    def _assign(self, env_index: int) -> tuple[int, int]:
        """Take the next group slot for env ``env_index``'s next reset."""
        if self._slots_left == 0:
            self._group += 1
            self._variation = int(self.pool[int(self._rng.integers(len(self.pool)))])
            self._slots_left = self.group_size
        self._slots_left -= 1
        self.venv.env_method("set_next_variation", self._variation, indices=[env_index])
        return self._group, self._variation

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Reseed the envs (SB3: env ``i`` with ``seed + i``) and the group draws; the next reset starts new groups."""
        self._rng = np.random.default_rng(seed)
        self._slots_left = 0
        if not self.native:
            self.upcoming = [self._assign(i) for i in range(self.num_envs)]
        return self.venv.seed(seed)

    def _started(self, env_index: int, reset_info: dict[str, Any]) -> None:
        """Env ``env_index`` just reset: check the variation it drew, and pre-assign its next one."""
        expected = self.upcoming[env_index]
        got = reset_info.get("variation_seed")
        if got != expected[1]:
            raise RuntimeError(
                f"env {env_index} reset with variation {got}, but VariationGroups assigned {expected[1]}: the env "
                "must not be reset with a seed pool other than its SeedPoolWrapper's, nor reset outside this wrapper"
            )
        self.current[env_index] = expected
        self.upcoming[env_index] = self._assign(env_index)

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        if self.native:
            return obs
        for i in range(self.num_envs):
            self._started(i, self.venv.reset_infos[i])
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        if self.native:
            return obs, rewards, dones, infos
        for i, info in enumerate(infos):
            info["variation_group"], info["variation_seed"] = self.current[i]  # the episode this step belongs to
            if dones[i]:
                self._started(i, self.venv.reset_infos[i])
        return obs, rewards, dones, infos
