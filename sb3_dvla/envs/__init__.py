"""Environments shipped with sb3_dvla and their gymnasium registration.

After ``import sb3_dvla`` (or ``--gym-packages sb3_dvla`` in rl_zoo3) these ids exist, all with string entry
points so their specs serialise (Minari needs that):

- ``sb3_dvla/TargetChunk-v0``, ``sb3_dvla/TargetChunkDict-v0``: the tiny test task;
- ``sb3_dvla/MetaWorld-<task>`` for every Meta-World v3 task (e.g. ``sb3_dvla/MetaWorld-pick-place-v3``),
  ``sb3_dvla/MetaWorld-MT10-v3`` and ``sb3_dvla/MetaWorld-MT50-v3``;
- ``sb3_dvla/Fetch{Reach,Push,PickAndPlace,Slide}-v4``.

Suite ids take ``chunk_size``, ``reward`` (``"sparse"``/``"dense"``), ``episode_steps`` and ``seed_pool``.
"""

from __future__ import annotations

import gymnasium as gym

from sb3_dvla.envs.target_chunk import TargetChunkEnv

__all__ = ["TargetChunkEnv", "register_envs", "registered_ids", "suite_of"]

SUITES = {  # entry-point module -> suite name
    "sb3_dvla.envs.metaworld": "metaworld",
    "sb3_dvla.envs.fetch": "fetch",
    "sb3_dvla.envs.target_chunk": "target_chunk",
}


def suite_of(env_id: str) -> tuple[str | None, str | None]:
    """``(suite, task)`` of a registered id, read from its gymnasium spec: ``("metaworld", "reach-v3")``,
    ``("metaworld", "MT10")``, ``("fetch", "FetchPush")``, ``("target_chunk", None)``; ``(None, None)`` for an id
    this package does not register."""
    spec = gym.registry.get(env_id)
    if spec is None or not isinstance(spec.entry_point, str):
        return None, None
    suite = SUITES.get(spec.entry_point.partition(":")[0])
    return (suite, spec.kwargs.get("task")) if suite is not None else (None, None)


def _registrations() -> dict[str, dict]:
    from sb3_dvla.envs import fetch, metaworld

    target = "sb3_dvla.envs.target_chunk:make_target_chunk"
    regs: dict[str, dict] = {
        "sb3_dvla/TargetChunk-v0": dict(entry_point=target),
        "sb3_dvla/TargetChunkDict-v0": dict(entry_point=target, kwargs={"dict_obs": True}),
    }
    for task in (*metaworld.TASKS, "MT10-v3", "MT50-v3"):
        name = task.removesuffix("-v3") if task.startswith("MT") else task
        regs[f"sb3_dvla/MetaWorld-{task}"] = dict(
            entry_point="sb3_dvla.envs.metaworld:make_metaworld", kwargs={"task": name}
        )
    for task in fetch.TASKS:
        regs[f"sb3_dvla/{task}-v4"] = dict(entry_point="sb3_dvla.envs.fetch:make_fetch", kwargs={"task": task})
    return regs


def registered_ids() -> list[str]:
    """Every id this package registers."""
    return list(_registrations())


def register_envs() -> None:
    """Register the ``sb3_dvla/...`` ids. Idempotent."""
    for env_id, spec in _registrations().items():
        if env_id not in gym.registry:
            gym.register(env_id, **spec)
