"""Import this module to make rl-zoo build a Meta-World id's envs as one batched :class:`EnvPoolVecEnv`.

The same hook as :mod:`sb3_dvla.envs.zoo_sharded` (rl-zoo's ``ExperimentManager.default_vec_env_cls``):

    python -m rl_zoo3.train --algo ppo --env sb3_dvla/MetaWorld-reach-v3 --conf-file zoo_configs/ppo.yml \\
        --gym-packages sb3_dvla sb3_dvla.envs.zoo_envpool ...

``sb3-dvla train --vec-env envpool`` adds it. ``SB3_DVLA_ENVPOOL_THREADS`` sets the threads per pool (default:
:class:`EnvPoolVecEnv`'s, one per task pool for MT10 / MT50, EnvPool's choice for one task).
"""

from __future__ import annotations

import os
from functools import partial

from rl_zoo3.exp_manager import ExperimentManager

from sb3_dvla.envs.envpool_backend import envpool_vec_env_from_fns

THREADS = int(os.environ["SB3_DVLA_ENVPOOL_THREADS"]) if "SB3_DVLA_ENVPOOL_THREADS" in os.environ else None

ExperimentManager.default_vec_env_cls = partial(envpool_vec_env_from_fns, num_threads=THREADS)  # type: ignore[assignment]
print(f"sb3_dvla.envs.zoo_envpool: rl-zoo envs are one EnvPoolVecEnv (num_threads={THREADS})", flush=True)
