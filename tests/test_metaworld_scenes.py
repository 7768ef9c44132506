"""MT10 / MT50 keep at most ``max_scenes`` task scenes per env, and episodes do not change.

What makes it safe: a seeded reset of a Meta-World task does not depend on what its scene did before (checked on
all 50 tasks), and the seed pool seeds every reset of the suite ids.
"""

from __future__ import annotations

import gc
import weakref

import gymnasium as gym
import numpy as np
import pytest

from sb3_dvla.envs.metaworld import TASKS, MetaWorldMultiTask, MetaWorldTask


def _steps(env: gym.Env, seed: int, n: int) -> np.ndarray:
    """``(n + 1, 39)`` observations: the reset with ``seed``, then ``n`` steps of a fixed action."""
    obs = [env.reset(seed=seed)[0]]
    action = np.array([0.3, -0.2, 0.1, 0.5], dtype=np.float32)
    obs += [env.step(action)[0] for _ in range(n)]
    return np.stack(obs)


def test_a_seeded_reset_does_not_depend_on_the_scenes_history():
    for task in TASKS:
        env = MetaWorldTask(task)
        fresh = _steps(env, seed=7, n=3)
        _steps(env, seed=123, n=12)  # another variation, pushed around
        again = _steps(env, seed=7, n=3)
        env.close()
        np.testing.assert_array_equal(fresh, again, err_msg=task)


def _episodes(max_scenes: int | None) -> tuple[np.ndarray, list[int], MetaWorldMultiTask]:
    env = gym.make("sb3_dvla/MetaWorld-MT10-v3", max_scenes=max_scenes)
    rows, tasks = [], []
    env.reset(seed=3)
    for episode in range(14):
        obs, info = env.reset(seed=100 + episode)
        rows.append(obs)
        tasks.append(info["task_id"])
        rows += [env.step(np.full((8, 4), 0.2 * (-1) ** episode, dtype=np.float32))[0] for _ in range(2)]
    base = env.unwrapped
    assert isinstance(base, MetaWorldMultiTask)
    return np.stack(rows), tasks, base


def test_bounded_scenes_give_the_same_episodes(max_scenes: int = 2):
    kept, kept_tasks, all_scenes = _episodes(None)
    bounded, tasks, base = _episodes(max_scenes)
    assert tasks == kept_tasks and len(set(tasks)) > max_scenes  # the episodes met more tasks than it keeps
    assert len(base._envs) <= max_scenes < base.scenes_built  # scenes were closed, then built again
    assert all_scenes.scenes_built == len(set(tasks))
    np.testing.assert_array_equal(bounded, kept)


def test_unseeded_resets_of_rebuilt_scenes_are_reproducible_and_vary():
    """The suite ids seed every reset (their seed pool); the bare env also takes unseeded ones."""

    def starts() -> tuple[np.ndarray, list[int], MetaWorldMultiTask]:
        env = MetaWorldMultiTask("MT10", max_scenes=1)
        env.reset(seed=3)
        rows, tasks = [], []
        for _ in range(8):
            obs, info = env.reset()
            rows.append(obs)
            tasks.append(info["task_id"])
        return np.stack(rows), tasks, env

    first, tasks, env = starts()
    np.testing.assert_array_equal(first, starts()[0])
    repeated = [t for t in set(tasks) if tasks.count(t) > 1]
    assert repeated and env.scenes_built > len(set(tasks))  # a task met again, its scene rebuilt in between
    for task in repeated:  # a rebuilt scene does not restart its constructor's stream: another variation
        rows = first[[i for i, t in enumerate(tasks) if t == task]]
        assert len({row.tobytes() for row in rows}) == len(rows), f"task {task} repeated a variation"


def test_an_evicted_scene_is_freed_at_once():
    """No reference cycle keeps a closed scene (its ~21 MB) until Python's cyclic collector runs."""
    env = MetaWorldMultiTask("MT10", fixed_task=0, max_scenes=1)
    env.reset(seed=0)
    scene = weakref.ref(env._envs[0].sim())
    gc.disable()
    try:
        env.fixed_task = 1
        env.reset(seed=0)  # builds task 1's scene, closes task 0's
        assert scene() is None, "the evicted scene is still referenced"
    finally:
        gc.enable()


def test_bad_max_scenes_say_what_to_change():
    with pytest.raises(ValueError, match="max_scenes must be >= 1"):
        MetaWorldMultiTask("MT10", max_scenes=0)
    with pytest.raises(ValueError, match="use max_scenes=None"):
        MetaWorldMultiTask("MT10", max_scenes=2).build_tasks()
    with pytest.raises(ValueError, match="drop max_scenes"):
        gym.make("sb3_dvla/MetaWorld-reach-v3", max_scenes=2)
