"""Import this module to make rl-zoo build its envs as :class:`sb3_dvla.RayVecEnv` (``DummyVecEnv`` shards).

The hook of :mod:`sb3_dvla.envs.zoo_sharded` (rl-zoo's ``ExperimentManager.default_vec_env_cls``), through
``--gym-packages``; ``sb3-dvla train --vec-env ray`` adds it. ``SB3_DVLA_WORKERS`` (default 2) sets the actors,
``SB3_DVLA_RAY_ADDRESS`` the cluster (``auto`` or ``host:port``; default: a local Ray started on demand).
"""

from __future__ import annotations

from rl_zoo3.exp_manager import ExperimentManager

from sb3_dvla.envs.ray_vec_env import zoo_vec_env_cls

ExperimentManager.default_vec_env_cls = zoo_vec_env_cls()  # type: ignore[assignment]
