"""gymnasium-robotics Fetch tasks (v4, MuJoCo bindings) as seeded, chunked, success-reward envs.

Observations stay a ``Dict`` (``observation``, ``achieved_goal``, ``desired_goal``), which ``DVLAPolicy`` reads
with SB3's ``CombinedExtractor``, so the goal structure is kept. Fetch's ``reset(seed=v)`` already selects a
reproducible goal and object placement; the seed pool picks ``v``. ``reward="dense"`` uses the ``...Dense-v4``
variant's shaped reward. :func:`make_fetch` installs :func:`sb3_dvla.envs.fetch_fast.robot_get_obs` (the same
observations; a step takes about 0.76× the time).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sb3_dvla.envs.compose import compose
from sb3_dvla.envs.seeding import SeedPoolSpec

TASKS: tuple[str, ...] = ("FetchReach", "FetchPush", "FetchPickAndPlace", "FetchSlide")
EPISODE_STEPS = 50  # gymnasium-robotics' limit for the Fetch tasks


def make_fetch(
    task: str,
    chunk_size: int | None = 8,
    reward: str = "sparse",
    episode_steps: int = EPISODE_STEPS,
    seed_pool: SeedPoolSpec = "train",
    obs_mode: str = "state",
    instruction: bool = False,
    camera: str = "external_camera_0",
    image_size: int = 64,
    paraphrase: int | None = None,
    instruction_task: str | None = None,
    **kwargs: Any,
) -> gym.Env:
    """Entry point of ``sb3_dvla/Fetch<Task>-v4``.

    :param task: one of :data:`TASKS`.
    :param chunk_size: ``H`` inner steps per action, or ``None`` for the per-step env.
    :param reward: ``"sparse"`` (1 at the first success, then terminate) or ``"dense"`` (negative goal distance).
    :param episode_steps: inner-step limit.
    :param seed_pool: variation seeds: ``"train"``, ``"eval"`` or a list.
    :param obs_mode, instruction, camera, image_size, paraphrase, instruction_task: the observation mode
        (:mod:`sb3_dvla.envs.observations`; ``state`` there is ``observation`` and ``desired_goal``).
    :param kwargs: passed to the gymnasium-robotics env (``render_mode``, ``width``, ``height``, ...).
    """
    from sb3_dvla.envs.observations import fetch_source, observation_wrapper

    views = dict(camera=camera, image_size=image_size, paraphrase=paraphrase, instruction_task=instruction_task)
    observation_wrapper(obs_mode, instruction, **views)  # checks the mode now
    if task not in TASKS:
        raise ValueError(f"unknown Fetch task {task!r}; valid tasks: {', '.join(TASKS)}")
    import gymnasium_robotics  # imported here: it is slow and prints a notice, and only Fetch ids need it

    from sb3_dvla.envs import fetch_fast  # imports gymnasium_robotics' mujoco_utils

    gym.register_envs(gymnasium_robotics)
    fetch_fast.install()  # the robot observation without its per-joint Python, the same arrays to the bit
    variant = "Dense" if reward == "dense" else ""
    # max_episode_steps=-1: no TimeLimit from gymnasium; compose() puts ours inside the chunk wrapper.
    base = gym.make(f"{task}{variant}-v4", max_episode_steps=-1, disable_env_checker=True, **kwargs)
    observe = observation_wrapper(obs_mode, instruction, source=fetch_source(base, task), **views)
    return compose(base, chunk_size=chunk_size, reward=reward, episode_steps=episode_steps, seed_pool=seed_pool,
                   observation=observe)  # fmt: skip
