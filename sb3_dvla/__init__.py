"""sb3_dvla: PPO over sampled denoising paths for masked discrete-diffusion action policies.

Importing the package registers ``"DVLAPolicy"`` with SB3's PPO and A2C, ``"SquashedGaussianPolicy"`` (the
Gaussian baseline that can start from the BC anchor) with PPO, and the ``sb3_dvla/...`` env ids, so
``PPO("DVLAPolicy", env)`` and ``python -m rl_zoo3.train --gym-packages sb3_dvla`` work.
"""

from sb3_dvla.callbacks.group_advantage import GroupAdvantage
from sb3_dvla.callbacks.init_from import InitFromBC, InitFromModel, load_policy_weights, load_reference_weights
from sb3_dvla.callbacks.metrics import DVLAMetrics
from sb3_dvla.callbacks.obs_statistics import RunningObsStatistics
from sb3_dvla.callbacks.resume import Resumable
from sb3_dvla.callbacks.value_replay import ValueReplay
from sb3_dvla.callbacks.warmup import CriticWarmup
from sb3_dvla.diffusion.distribution import DenoisingPathDistribution
from sb3_dvla.diffusion.path import DenoisingPath, PathCodec
from sb3_dvla.diffusion.schedule import reveal_counts
from sb3_dvla.diffusion.tokenizer import ActionTokenizer
from sb3_dvla.envs import TargetChunkEnv, register_envs
from sb3_dvla.envs.envpool_backend import EnvPoolVecEnv, make_envpool_vec_env
from sb3_dvla.envs.groups import VariationGroups
from sb3_dvla.envs.ray_vec_env import RayVecEnv
from sb3_dvla.envs.sharded import ShardedVecEnv
from sb3_dvla.envs.wrappers import ActionChunkWrapper
from sb3_dvla.gaussian import SquashedGaussianPolicy, register_gaussian_alias
from sb3_dvla.normalization import ObsStandardizer
from sb3_dvla.optim import ScaledLRAdamW
from sb3_dvla.policy import DVLAPolicy, register_policy_aliases

__version__ = "0.1.0"

__all__ = [
    "ActionChunkWrapper",
    "ActionTokenizer",
    "CriticWarmup",
    "DVLAMetrics",
    "DVLAPolicy",
    "DenoisingPath",
    "DenoisingPathDistribution",
    "EnvPoolVecEnv",
    "GroupAdvantage",
    "InitFromBC",
    "InitFromModel",
    "ObsStandardizer",
    "PathCodec",
    "RayVecEnv",
    "Resumable",
    "RunningObsStatistics",
    "ScaledLRAdamW",
    "ShardedVecEnv",
    "SquashedGaussianPolicy",
    "TargetChunkEnv",
    "ValueReplay",
    "VariationGroups",
    "load_policy_weights",
    "load_reference_weights",
    "make_envpool_vec_env",
    "reveal_counts",
]

register_policy_aliases()
register_gaussian_alias()
register_envs()
