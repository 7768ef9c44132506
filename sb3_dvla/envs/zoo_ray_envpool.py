"""Import this module to make rl-zoo build a Meta-World id's envs as :class:`sb3_dvla.RayVecEnv` of EnvPool shards.

As :mod:`sb3_dvla.envs.zoo_ray`, each actor stepping its shard as one :class:`sb3_dvla.EnvPoolVecEnv`;
``sb3-dvla train --vec-env ray-envpool`` adds it.
"""

from __future__ import annotations

from rl_zoo3.exp_manager import ExperimentManager

from sb3_dvla.envs.ray_vec_env import zoo_vec_env_cls

ExperimentManager.default_vec_env_cls = zoo_vec_env_cls("envpool")  # type: ignore[assignment]
