"""Import this module to make rl-zoo build its envs as :class:`sb3_dvla.ShardedVecEnv` (2 worker processes).

rl-zoo's ``ExperimentManager.default_vec_env_cls`` is its hook for VecEnv classes its ``--vec-env`` flag does not
name ("for special VecEnv like Brax, IsaacLab"); importing a module through ``--gym-packages`` is how an rl-zoo
command line sets it, so the printed zoo command is the same run:

    python -m rl_zoo3.train --algo ppo --env sb3_dvla/MetaWorld-reach-v3 --conf-file zoo_configs/ppo.yml \
        --gym-packages sb3_dvla sb3_dvla.envs.zoo_sharded ...

``sb3-dvla train --vec-env sharded`` adds it. ``SB3_DVLA_WORKERS`` (default 2) sets the number of workers.
"""

from __future__ import annotations

import os
from functools import partial

from rl_zoo3.exp_manager import ExperimentManager

from sb3_dvla.envs.sharded import ShardedVecEnv

WORKERS = int(os.environ.get("SB3_DVLA_WORKERS", "2"))
ExperimentManager.default_vec_env_cls = partial(ShardedVecEnv, n_workers=WORKERS)  # type: ignore[assignment]
print(f"sb3_dvla.envs.zoo_sharded: rl-zoo envs are ShardedVecEnv(n_workers={WORKERS})", flush=True)
