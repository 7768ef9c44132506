"""Meta-World v3 tasks as seeded, chunked, success-reward gymnasium envs (single task, MT10, MT50).

Meta-World ignores ``reset(seed=...)``; its task variation (goal and object placement) is drawn from the env's
``np_random`` at reset when the variation is not frozen. :class:`MetaWorldTask` therefore re-seeds the raw env
with the variation seed ``v`` on ``reset(seed=v)`` and unfreezes the variation, with the goal observable (as in
Meta-World's MT benchmarks). :class:`MetaWorldMultiTask` samples a task per episode and appends the task's
one-hot id to the 39-float state, so ``DVLAPolicy(task_slice=(39, 39 + N))`` can pick a per-task ``K``.

Observation: ``Box(39,)`` float32 (hand, gripper, two object poses, the previous step's 18, goal; values leave
Meta-World's declared bounds, so the space is unbounded), or ``Box(39 + N,)`` for MT10/MT50. Action: ``Box(4,)``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import metaworld
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sb3_dvla.envs import metaworld_fast
from sb3_dvla.envs.compose import compose
from sb3_dvla.envs.metaworld_tasks import BENCHMARKS, EPISODE_STEPS, check_episode_limit, check_task
from sb3_dvla.envs.metaworld_tasks import STATE_DIM as STATE_DIM  # re-exported
from sb3_dvla.envs.metaworld_tasks import TASKS as TASKS  # re-exported: sb3_dvla.envs.metaworld.TASKS
from sb3_dvla.envs.seeding import SeedPoolSpec

BACKENDS = ("metaworld", "envpool")  #: the simulators behind the suite ids (make_metaworld's backend=)


def benchmark_tasks(env_id: str) -> tuple[str, ...] | None:
    """The task list of an MT10/MT50 id (``sb3_dvla/MetaWorld-MT10-v3``), ``None`` for any other id."""
    from sb3_dvla.envs import suite_of

    suite, task = suite_of(env_id)
    return BENCHMARKS.get(task or "") if suite == "metaworld" else None


def _raw_env(task: str, render_mode: str | None, camera_name: str | None, width: int, height: int) -> Any:
    env = metaworld.ALL_V3_ENVIRONMENTS[check_task(task)](
        render_mode=render_mode,  # type: ignore[arg-type]
        camera_name=camera_name,
        width=width,
        height=height,
    )
    # Variation drawn from np_random at every reset (what set_task would freeze), goal visible.
    env._freeze_rand_vec = False
    env.seeded_rand_vec = True
    env._set_task_called = True
    env._partially_observable = False
    del env.sawyer_observation_space  # cached with the goal bounds of the partially observable setting
    metaworld_fast.bind(env)  # Meta-World's per-step code without its Python overhead, the same results
    return env


class MetaWorldTask(gym.Env):
    """One Meta-World task; ``reset(seed=v)`` selects variation ``v`` reproducibly.

    :param task: a name in :data:`TASKS`.
    :param render_mode: ``None`` or ``"rgb_array"`` (``MUJOCO_GL=egl`` on a headless machine).
    """

    metadata = {"render_modes": ["rgb_array"]}  # noqa: RUF012  (gymnasium declares it as an instance attribute)

    def __init__(
        self,
        task: str,
        render_mode: str | None = None,
        camera_name: str | None = None,
        width: int = 128,
        height: int = 128,
    ) -> None:
        self.task = task
        self._env = _raw_env(task, render_mode, camera_name, width, height)
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._env.seed(seed)
        obs, info = self._env.reset()
        return obs.astype(np.float32), {**info, "task_name": self.task}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, _, truncated, info = self._env.step(np.asarray(action, dtype=np.float32))
        # Meta-World's own truncation at max_path_length is left to the TimeLimit outside (same length).
        return obs.astype(np.float32), float(reward), False, bool(truncated), info

    def render(self) -> Any:
        return self._env.render()

    def sim(self) -> Any:
        """What a camera draws: the MuJoCo env (``model``, ``data``) of this task."""
        return self._env

    @property
    def task_name(self) -> str:
        return self.task

    def close(self) -> None:
        self._env.close()
        metaworld_fast.unbind(self._env)  # no cycle left: the scene is freed with this env


class MetaWorldMultiTask(gym.Env):
    """MT10 / MT50 as one env: each ``reset(seed=v)`` picks a task (uniformly, from ``v``) and variation ``v``.

    The observation is ``[state (39) ; one-hot task id (N)]``; ``info["task_id"]`` and ``info["task_name"]``
    name the task. ``fixed_task`` pins the task (one env per task, see :func:`make_metaworld_vec_env`).
    Per-task envs are built on first use (building all 50 takes tens of seconds).

    Each built task holds its MuJoCo scene, about 21 MB (meshes, their BVH, textures): 16 MT10 envs that met every
    task hold 160 of them, 3.4 GB. ``max_scenes`` keeps at most that many per env, the least recently used closed
    when another is built (a rebuild costs about 0.2 s, once per episode whose task was evicted). A seeded reset
    does not depend on the scene's history (``tests/test_metaworld_scenes.py``), and the seed pool seeds every
    reset, so episodes are the same as with all scenes kept. An unseeded reset of a new or rebuilt scene seeds it
    from this env's generator (a kept scene's continues its own).

    :param benchmark: ``"MT10"`` or ``"MT50"``.
    :param fixed_task: task index to always use, or ``None`` to sample.
    :param max_scenes: task scenes kept at once (``None``: all that were met).
    :raises ValueError: for an unknown benchmark, a ``fixed_task`` out of range or ``max_scenes`` below 1.
    """

    metadata = {"render_modes": ["rgb_array"]}  # noqa: RUF012

    def __init__(
        self, benchmark: str = "MT10", fixed_task: int | None = None, max_scenes: int | None = None, **task_kwargs: Any
    ) -> None:
        if benchmark not in BENCHMARKS:
            raise ValueError(f"unknown benchmark {benchmark!r}; use one of {sorted(BENCHMARKS)}")
        self.tasks = BENCHMARKS[benchmark]
        if fixed_task is not None and not 0 <= fixed_task < len(self.tasks):
            raise ValueError(f"fixed_task must be in [0, {len(self.tasks)}), got {fixed_task}")
        if max_scenes is not None and int(max_scenes) < 1:
            raise ValueError(f"max_scenes must be >= 1 (task scenes kept per env) or None (all), got {max_scenes}")
        self.fixed_task = fixed_task
        self.max_scenes = None if max_scenes is None else int(max_scenes)
        self._task_kwargs = task_kwargs
        self._envs: OrderedDict[int, MetaWorldTask] = OrderedDict()  # least recently used first
        self.scenes_built = 0  #: task scenes built so far (rebuilds included)
        self._current = 0
        n = len(self.tasks)
        self.observation_space = spaces.Box(-np.inf, np.inf, (STATE_DIM + n,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.render_mode = task_kwargs.get("render_mode")

    @property
    def task_slice(self) -> tuple[int, int]:
        """Where the one-hot task id sits in the observation (for ``DVLAPolicy(task_slice=...)``)."""
        return STATE_DIM, STATE_DIM + len(self.tasks)

    def build_tasks(self) -> None:
        """Build every task's env now (they are built on first use; a long run has them all).

        :raises ValueError: with ``max_scenes`` below the number of tasks (they could not all be kept).
        """
        if self.max_scenes is not None and self.max_scenes < len(self.tasks):
            raise ValueError(f"build_tasks() keeps all {len(self.tasks)} scenes: max_scenes={self.max_scenes} "
                             "allows fewer (use max_scenes=None)")  # fmt: skip
        for task_id in range(len(self.tasks)):
            self._env(task_id)

    def _env(self, task_id: int) -> MetaWorldTask:
        env = self._envs.get(task_id)
        if env is None:
            env = self._envs[task_id] = MetaWorldTask(self.tasks[task_id], **self._task_kwargs)
            self.scenes_built += 1
            while self.max_scenes is not None and len(self._envs) > self.max_scenes:
                self._envs.popitem(last=False)[1].close()
        self._envs.move_to_end(task_id)
        return env

    def _obs(self, state: np.ndarray) -> np.ndarray:
        one_hot = np.zeros(len(self.tasks), dtype=np.float32)
        one_hot[self._current] = 1.0
        return np.concatenate([state, one_hot])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if self.fixed_task is not None:
            self._current = self.fixed_task
        else:
            self._current = int(self.np_random.integers(len(self.tasks)))
        if seed is None and self._current not in self._envs:  # a new scene's generator: from this env's (Meta-World
            seed = int(self.np_random.integers(2**31))  # would seed it from the OS's entropy)
        state, info = self._env(self._current).reset(seed=seed)
        return self._obs(state), {**info, "task_id": self._current}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        state, reward, terminated, truncated, info = self._env(self._current).step(action)
        return self._obs(state), reward, terminated, truncated, {**info, "task_id": self._current}

    def render(self) -> Any:
        return self._env(self._current).render()

    def sim(self) -> Any:
        """What a camera draws: the MuJoCo env (``model``, ``data``) of the current task."""
        return self._env(self._current).sim()

    @property
    def task_name(self) -> str:
        """The current episode's task."""
        return self.tasks[self._current]

    def close(self) -> None:
        for env in self._envs.values():
            env.close()


def make_metaworld(
    task: str,
    chunk_size: int | None = 8,
    reward: str = "sparse",
    episode_steps: int = EPISODE_STEPS,
    seed_pool: SeedPoolSpec = "train",
    backend: str = "metaworld",
    obs_mode: str = "state",
    instruction: bool = False,
    camera: str = "corner",
    image_size: int = 64,
    paraphrase: int | None = None,
    instruction_task: str | None = None,
    **task_kwargs: Any,
) -> gym.Env:
    """Entry point of ``sb3_dvla/MetaWorld-<task>``, ``-MT10-v3`` and ``-MT50-v3``: seeded, chunked, success reward.

    :param task: a Meta-World v3 task name, ``"MT10"`` or ``"MT50"``.
    :param chunk_size: ``H`` inner steps per action, or ``None`` for the per-step env.
    :param reward: ``"sparse"`` (1 at the first success, then terminate) or ``"dense"`` (Meta-World's v2 reward).
    :param episode_steps: inner-step limit (at most Meta-World's 500).
    :param seed_pool: variation seeds to draw from: ``"train"``, ``"eval"`` or a list.
    :param backend: ``"metaworld"`` (Farama's Python env) or ``"envpool"`` (EnvPool's C++ port,
        :mod:`sb3_dvla.envs.envpool_backend`: its variations are ``(env seed, episode)`` streams; no rendering).
    :param obs_mode: ``"state"``, ``"pixels"`` or ``"pixels+proprio"`` (:mod:`sb3_dvla.envs.observations`: a
        ``Dict`` with an ``image`` rendered once per decision).
    :param instruction: the task's instruction tokens instead of the one-hot task id.
    :param camera: the camera of ``image`` (a scene camera, ``"table"``: the table upright from its far corner, or a
        :class:`~sb3_dvla.envs.rendering.FreeCamera`); ``image_size``: its side in pixels.
    :param paraphrase: with ``instruction``, a held-out paraphrase ``0..2`` (evaluation of language).
    :param instruction_task: with ``instruction``, another task's instruction shown instead (a control).
    :param task_kwargs: ``render_mode``, ``camera_name``, ``width``, ``height``; ``fixed_task`` and ``max_scenes``
        (:class:`MetaWorldMultiTask`: task scenes kept per env) for MT10/MT50.
    :raises ValueError: for an unknown backend or observation mode, or rendering kwargs or observation modes on the
        EnvPool backend.
    """
    from sb3_dvla.envs.observations import metaworld_source, observation_wrapper

    views = dict(camera=camera, image_size=image_size, paraphrase=paraphrase, instruction_task=instruction_task)
    observe = observation_wrapper(obs_mode, instruction, **views)  # None: today's Box
    if backend not in BACKENDS:
        raise ValueError(f"unknown Meta-World backend {backend!r}: use backend='metaworld' (Farama's env, the "
                         "default) or backend='envpool' (EnvPool's C++ port)")  # fmt: skip
    if backend == "envpool":
        from sb3_dvla.envs.envpool_backend import EnvPoolEnv

        extra = set(task_kwargs) - {"fixed_task"}
        if observe is not None:
            raise ValueError(f"backend='envpool' has state observations only (obs_mode={obs_mode!r}, instruction="
                             f"{instruction!r}): use backend='metaworld' for pixels or instructions")  # fmt: skip
        if extra:
            raise ValueError(f"backend='envpool' does not take {sorted(extra)} (it does not render here): drop them "
                             "or use backend='metaworld'")  # fmt: skip
        return EnvPoolEnv(task, chunk_size=chunk_size, reward=reward, episode_steps=episode_steps,
                          seed_pool=seed_pool, **task_kwargs)  # fmt: skip
    check_episode_limit(episode_steps)
    if "max_scenes" in task_kwargs and task not in BENCHMARKS:
        raise ValueError(f"max_scenes bounds the task scenes of MT10 / MT50; {task!r} is one task (one scene): "
                         "drop max_scenes")  # fmt: skip
    base: gym.Env = (
        MetaWorldMultiTask(task, **task_kwargs) if task in BENCHMARKS else MetaWorldTask(task, **task_kwargs)
    )
    if observe is not None:
        source = metaworld_source(base, STATE_DIM, len(BENCHMARKS[task]) if task in BENCHMARKS else 0)
        observe = observation_wrapper(obs_mode, instruction, source=source, **views)
    return compose(base, chunk_size=chunk_size, reward=reward, episode_steps=episode_steps, seed_pool=seed_pool,
                   observation=observe)  # fmt: skip


def make_metaworld_vec_env(
    benchmark: str = "MT10",
    seed: int = 0,
    vec_env_cls: type[DummyVecEnv] | type[SubprocVecEnv] = DummyVecEnv,
    tasks: Sequence[int] | None = None,
    **kwargs: Any,
) -> VecEnv:
    """An SB3 VecEnv with one env per task of ``benchmark`` (``tasks`` selects a subset by index).

    Each env is seeded ``seed + index``; ``kwargs`` go to :func:`make_metaworld` (``chunk_size``, ``reward``, ...).
    """
    from stable_baselines3.common.monitor import Monitor

    indices = list(range(len(BENCHMARKS[benchmark]))) if tasks is None else list(tasks)

    def factory(index: int) -> Callable[[], gym.Env]:
        return lambda: Monitor(make_metaworld(benchmark, fixed_task=index, **kwargs), info_keywords=("is_success",))

    venv = vec_env_cls([factory(i) for i in indices])
    venv.seed(seed)  # env i resets with seed + i
    return venv
