"""Environments shipped with sb3_dvla and their gymnasium registration."""

from __future__ import annotations

import gymnasium as gym

from sb3_dvla.envs.target_chunk import TargetChunkEnv

__all__ = ["TargetChunkEnv", "register_envs"]


def register_envs() -> None:
    """Register the ``sb3_dvla/...`` ids (string entry points, so specs serialise). Idempotent."""
    registrations = {
        "sb3_dvla/TargetChunk-v0": dict(entry_point="sb3_dvla.envs.target_chunk:TargetChunkEnv"),
        "sb3_dvla/TargetChunkDict-v0": dict(
            entry_point="sb3_dvla.envs.target_chunk:TargetChunkEnv", kwargs={"dict_obs": True}
        ),
    }
    for env_id, spec in registrations.items():
        if env_id not in gym.registry:
            gym.register(env_id, **spec)  # type: ignore[arg-type]
