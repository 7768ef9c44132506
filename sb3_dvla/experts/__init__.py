"""Scripted experts behind one interface: ``reset()`` at an episode start, ``act(obs)`` for one inner action.

Chunks come from the same interface: ``ActionChunkWrapper.step_with(lambda h, obs: expert.act(obs))`` runs a
whole chunk closed loop and returns the executed ``(H, D)`` actions (see :func:`expert_chunk`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_dvla.envs.wrappers import ActionChunkWrapper
from sb3_dvla.experts.base import Expert
from sb3_dvla.experts.fetch import FetchPickAndPlaceExpert, FetchPushExpert, FetchReachExpert
from sb3_dvla.experts.metaworld import MetaWorldExpert
from sb3_dvla.experts.target_chunk import TargetChunkExpert

__all__ = ["Expert", "ExpertAgent", "MetaWorldExpert", "TargetChunkExpert", "expert_chunk", "make_expert"]

_FETCH: dict[str, type[Expert]] = {
    "FetchReach": FetchReachExpert,
    "FetchPush": FetchPushExpert,
    "FetchPickAndPlace": FetchPickAndPlaceExpert,
}


def make_expert(env_id: str) -> Expert:
    """The scripted expert of a registered ``sb3_dvla/...`` id.

    :raises ValueError: for an id without an expert (FetchSlide, TargetChunk).
    """
    from sb3_dvla.envs import metaworld, suite_of

    if not env_id.startswith("sb3_dvla/"):
        env_id = f"sb3_dvla/{env_id}"
    suite, task = suite_of(env_id)
    if suite == "metaworld" and task is not None:
        return MetaWorldExpert(metaworld.benchmark_tasks(env_id) or (task,))
    if suite == "target_chunk":
        return TargetChunkExpert()
    if suite == "fetch" and task in _FETCH:
        return _FETCH[task]()
    raise ValueError(
        f"no scripted expert for {env_id!r}; experts exist for Meta-World ids, TargetChunk and {sorted(_FETCH)}"
    )


def expert_chunk(env: ActionChunkWrapper, expert: Expert) -> tuple[np.ndarray, Any, float, bool, bool, dict]:
    """One closed-loop expert chunk: ``(executed (h, D), obs, reward, terminated, truncated, info)``."""
    executed, obs, reward, terminated, truncated, info = env.step_with(lambda _h, o: expert.act(o))
    return executed, obs, float(reward), terminated, truncated, info


class ExpertAgent:
    """SB3-style ``predict`` for a *stateless* expert on a per-step env (``chunk_size=1``): lets the evaluation
    harness measure an expert exactly as it measures a model.

    :raises ValueError: for an expert that keeps episode state (it cannot be shared by parallel envs).
    """

    def __init__(self, expert: Expert) -> None:
        if not getattr(expert, "stateless", False):
            raise ValueError(f"{expert.name} keeps episode state; ExpertAgent needs a stateless expert")
        self.expert = expert

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> tuple:
        """``(n, 1, D)`` one-step chunks for a batch of observations."""
        n = len(next(iter(obs.values()))) if isinstance(obs, dict) else len(obs)
        rows = [{k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i] for i in range(n)]
        return np.stack([self.expert.act(row) for row in rows])[:, None, :], None
