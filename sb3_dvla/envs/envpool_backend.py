"""EnvPool's C++ Meta-World behind an SB3 ``VecEnv``, with this package's suite semantics (``backend="envpool"``).

Shape legend: ``N`` sub-envs, ``H`` chunk length, ``D = 4`` action dims, ``S = 39`` state floats, ``T`` tasks of
an MT10 / MT50 id (its one-hot id follows the state).

One decision of sub-env ``n`` runs up to ``H`` inner steps: per inner step, the active sub-envs of each task are
sent to that task's pool at once, then collected (EnvPool's C++ threads step them in parallel, every pool's at
the same time). The rules are the Farama stack's
(:func:`sb3_dvla.envs.compose.compose`), applied to arrays: the time limit counts inner steps; the reward is
:func:`sb3_dvla.envs.success.success_reward` (sparse: 1 at the first success, which terminates; dense: the suite's
shaped reward); a chunk stops at the inner step that terminates or truncates; the info carries ``chunk_steps``,
``inner_steps``, ``is_success`` (the last executed inner step's), ``chunk_any_success``, ``task_id`` /
``task_name``, and SB3's ``terminal_observation`` / ``TimeLimit.truncated``. A finished sub-env is reset at once
(SB3's auto-reset), by an explicit ``reset(env_id)``, so EnvPool's own auto-reset never runs.

**Variations.** EnvPool seeds each sub-env's generator once, with its env seed ``e``, and its ``k``-th reset is
a function of ``(e, k)`` (:mod:`sb3_dvla.envs.envpool_variations` reproduces it in Farama's env). Variation
seeds cannot be handed to a reset, so the seed pools are mapped: the env seeds are drawn, without replacement,
from the pool (``"train"`` ``[0, 1000)``, ``"validation"``, ``"test"``: disjoint streams), by an RNG seeded with
:meth:`seed`'s seed; ``info["variation_seed"]`` is ``e`` and ``info["variation_episode"]`` is ``k``. So the
training pool is 1000 streams of fresh variations, not 1000 variations, and two runs (or two models' evaluations)
with the same seed and envs meet the same variations in the same slots.

**Groups.** With ``group_size = G`` (what :class:`sb3_dvla.VariationGroups` sets on this VecEnv) the sub-envs
``jG .. jG+G−1`` share one env seed, so their ``k``-th episodes share a task and a variation;
``info["variation_group"]`` is ``k · (N / G) + j``. :class:`sb3_dvla.GroupAdvantage` reads it as from the Farama
wrapper.

**Tasks.** MT10 / MT50 keep one EnvPool pool per task with a slot per sub-env (built on first use); a sub-env
picks its next task with its own RNG seeded by ``e`` (members of a group pick alike), and the variation of slot
``n`` of task ``t`` advances only when sub-env ``n`` picks ``t``.

**Resume.** :meth:`variation_state` / :meth:`restore_variation_state` carry the seeds, the reset counts and the
task RNGs (:class:`sb3_dvla.Resumable` saves and restores them): the next reset replays each slot's resets (one
batched reset per count) and continues every stream where it stopped. The episodes in flight restart, as with
Farama's envs under ``env_state="reset"`` (their MuJoCo state is not kept), so a resumed run is not bit-identical
to an uninterrupted one.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_dvla.envs.compose import check_episode_steps
from sb3_dvla.envs.metaworld_tasks import BENCHMARKS, EPISODE_STEPS, STATE_DIM, check_episode_limit, check_task
from sb3_dvla.envs.seeding import SeedPoolSpec, resolve_pool
from sb3_dvla.envs.success import check_reward, success_reward
from sb3_dvla.envs.wrappers import check_chunk_size

ACTION_DIM = 4
INSTALL = "pip install 'sb3_dvla[envpool]' (envpool>=1.2.5 and envpool-assets)"
#: tasks whose EnvPool 1.2.5 episodes differ from Farama's on the same variation (benchmarks/envpool_verify.py,
#: results/envpool_verify.md); EnvPoolVecEnv warns when it runs one
KNOWN_DIFFERENCES = {
    "dial-turn-v3": "the scripted expert never succeeds on EnvPool (always on Farama's env)",
    "hammer-v3": "EnvPool's goal moves further at every reset of a stream",
    "shelf-place-v3": "EnvPool's goal moves further at every reset of a stream",
    "window-close-v3": "the observed object position is offset by 0.2",
    "disassemble-v3": "the first observation differs by up to 0.2; expert success differs on 2 of 10 episodes",
    "box-close-v3": "expert success differs on 1 of 10 episodes",
    "door-lock-v3": "the first observation differs by about 0.01",
    "door-unlock-v3": "the first observation differs by about 0.01",
}


def envpool_task_id(task: str) -> str:
    """``"pick-place-v3"`` -> ``"MetaWorld/PickPlace-v3"`` (EnvPool's registered id)."""
    name, version = task.rsplit("-", 1)
    return "MetaWorld/" + "".join(part[:1].upper() + part[1:] for part in name.split("-")) + f"-{version}"


def import_envpool() -> Any:
    """``envpool``, or an ``ImportError`` that says how to install it."""
    try:
        import envpool
    except ImportError as err:
        raise ImportError(f"backend='envpool' needs EnvPool: {INSTALL}") from err
    return envpool


def draw_env_seeds(pool: Sequence[int], seed: int | None, n: int) -> np.ndarray:
    """``n`` distinct env seeds from a seed pool, drawn by ``default_rng(seed)`` (the rule of every EnvPool env).

    :raises ValueError: if the pool has fewer than ``n`` seeds.
    """
    if n > len(pool):
        raise ValueError(f"{n} env seeds needed but the seed pool has {len(pool)}")
    return np.random.default_rng(seed).choice(np.asarray(pool), size=n, replace=False).astype(np.int64)


class EnvPoolVecEnv(VecEnv):
    """A Meta-World suite id's envs (one task, MT10 or MT50) as batched EnvPool sub-envs (module docstring).

    :param task: a Meta-World v3 task name, ``"MT10"`` or ``"MT50"``.
    :param n_envs: ``N`` sub-envs.
    :param chunk_size: ``H`` inner steps per action (``None``: the per-step env, actions ``(N, 4)``).
    :param reward: ``"sparse"`` or ``"dense"``.
    :param episode_steps: inner-step limit (at most 500).
    :param seed_pool: where the env seeds come from: ``"train"``, ``"validation"``, ``"test"`` or a list.
    :param fixed_task: MT10 / MT50: always this task index.
    :param group_size: ``G`` sub-envs per shared env seed (``N`` must be a multiple), or ``None``.
    :param num_threads: EnvPool threads per pool; ``None``: 1 per task pool for MT10 / MT50 (the pools run at
        once, so one each fills the cores without oversubscribing them), EnvPool's default for one task.
    :raises ValueError: for an unknown task, a bad chunk size, reward, limit, group size or an empty pool.
    """

    render_mode = None  # no rendering (read by SB3's VecEnv.__init__)
    spec: Any = None  #: the registered id's spec, when made from one (make_envpool_vec_env)

    def __init__(
        self,
        task: str,
        n_envs: int = 1,
        chunk_size: int | None = 8,
        reward: str = "sparse",
        episode_steps: int = EPISODE_STEPS,
        seed_pool: SeedPoolSpec = "train",
        fixed_task: int | None = None,
        group_size: int | None = None,
        num_threads: int | None = None,
    ) -> None:
        import_envpool()
        self.tasks: tuple[str, ...] = BENCHMARKS[task] if task in BENCHMARKS else (check_task(task),)
        self.multi_task = task in BENCHMARKS
        if fixed_task is not None and not (self.multi_task and 0 <= fixed_task < len(self.tasks)):
            raise ValueError(f"fixed_task must be a task index of an MT10 / MT50 id, got {fixed_task!r} for {task!r}")
        chunk_size = None if chunk_size is None else check_chunk_size(chunk_size)
        self.reward = check_reward(reward)
        self.episode_steps = check_episode_limit(check_episode_steps(episode_steps))
        differing = [name for name in self.tasks if name in KNOWN_DIFFERENCES]
        if differing and (fixed_task is None or self.tasks[fixed_task] in differing):
            shown = differing if fixed_task is None else [self.tasks[fixed_task]]
            listed = "; ".join(f"{n}: {KNOWN_DIFFERENCES[n]}" for n in shown)
            warnings.warn(f"on EnvPool these tasks differ from Farama's env: {listed} (benchmarks/results/"
                          "envpool_verify.md); backend='metaworld' runs Farama's", stacklevel=2)  # fmt: skip
        self.task, self.fixed_task, self.chunk_size = task, fixed_task, chunk_size
        self.pool = resolve_pool(seed_pool)
        self.num_threads = (1 if self.multi_task else 0) if num_threads is None else int(num_threads)
        n_obs = STATE_DIM + (len(self.tasks) if self.multi_task else 0)
        obs_space = spaces.Box(-np.inf, np.inf, (n_obs,), dtype=np.float32)
        inner = (ACTION_DIM,) if chunk_size is None else (chunk_size, ACTION_DIM)
        super().__init__(int(n_envs), obs_space, spaces.Box(-1.0, 1.0, inner, dtype=np.float32))
        self.group_size = 1
        self._base_seed: int | None = None
        self._pools: dict[int, Any] = {}
        self._stale = True  # seeds or groups changed: rebuild the pools at the next reset
        self._replay: dict[str, Any] | None = None  # a saved variation state to continue at that reset
        if group_size is not None:
            self.set_group_size(group_size)

    native_groups = True  #: VariationGroups sets this VecEnv's own groups (set_group_size)

    # --- configuration --------------------------------------------------------------------------------------
    @property
    def task_slice(self) -> tuple[int, int]:
        """Where the one-hot task id sits in an MT10 / MT50 observation."""
        return STATE_DIM, STATE_DIM + len(self.tasks)

    def set_group_size(self, group_size: int) -> None:
        """Share one env seed between each ``G`` consecutive sub-envs (their ``k``-th episodes: one variation).

        :raises ValueError: for ``G < 2`` or ``N`` not a multiple of ``G``.
        """
        if int(group_size) != group_size or group_size < 2 or self.num_envs % int(group_size):
            raise ValueError(f"group_size must be an integer >= 2 dividing n_envs={self.num_envs}, got {group_size!r}")
        self.group_size, self._stale = int(group_size), True

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Draw the env seeds from the pool with ``default_rng(seed)`` at the next reset (new streams)."""
        self._base_seed, self._stale = seed, True
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def _build(self) -> None:
        """Draw the env seeds (one per group, without replacement) and start every stream at episode 0."""
        drawn = draw_env_seeds(self.pool, self._base_seed, self.num_envs // self.group_size)
        self.env_seeds = np.repeat(drawn, self.group_size)  # (N,)
        self._task_rngs = [np.random.default_rng(int(e)) for e in self.env_seeds]
        self._resets = np.zeros((len(self.tasks), self.num_envs), dtype=np.int64)  # (T, N) resets per slot
        self._episodes = np.zeros(self.num_envs, dtype=np.int64)  # (N,) episodes started by each sub-env
        self._close_pools()
        self._stale = False

    def _pool(self, task_index: int) -> Any:
        if task_index not in self._pools:
            envpool = import_envpool()
            self._pools[task_index] = envpool.make_gymnasium(
                envpool_task_id(self.tasks[task_index]), num_envs=self.num_envs,
                env_seed=[int(e) for e in self.env_seeds], partially_observable=False,
                num_threads=self.num_threads, max_episode_steps=EPISODE_STEPS,
            )  # fmt: skip
        return self._pools[task_index]

    def build_pools(self) -> None:
        """Build every task's pool now (they are built on first use; a long MT10 / MT50 run has them all)."""
        if self._stale:
            self.reset()
        for t in range(len(self.tasks)):
            self._pool(t)

    # --- resets ---------------------------------------------------------------------------------------------
    def _next_task(self, n: int) -> int:
        if not self.multi_task:
            return 0
        if self.fixed_task is not None:
            return self.fixed_task
        return int(self._task_rngs[n].integers(len(self.tasks)))

    def _by_task(self, ids: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
        if not self.multi_task:
            yield 0, ids
            return
        for t in np.unique(self._current[ids]):
            yield int(t), ids[self._current[ids] == t]

    def _reset_ids(self, ids: np.ndarray) -> None:
        """Start the next episode of sub-envs ``ids``: pick each one's task, reset its slot (batched per task)."""
        for n in ids:
            self._current[n] = self._next_task(int(n))
        for t, group in self._by_task(ids):
            state, _ = self._pool(t).reset(group)
            self._state[group] = state
            self._resets[t, group] += 1
        self._steps[ids] = 0
        self._episodes[ids] += 1
        for n in ids:
            self.reset_infos[n] = self._episode_info(int(n))

    def _episode_info(self, n: int) -> dict[str, Any]:
        t = int(self._current[n])
        k = int(self._resets[t, n]) - 1
        info: dict[str, Any] = {"variation_seed": int(self.env_seeds[n]), "variation_episode": k}
        if self.group_size > 1:  # a group: the j-th episodes of one block (one task, one variation)
            j = int(self._episodes[n]) - 1
            info["variation_group"] = j * (self.num_envs // self.group_size) + n // self.group_size
        if self.multi_task:
            info |= {"task_id": t, "task_name": self.tasks[t]}
        return info

    def _observations(self) -> np.ndarray:
        """``(N, S [+ T])`` float32: the state, and the one-hot task id for MT10 / MT50."""
        obs = self._state.astype(np.float32)
        if not self.multi_task:
            return obs
        one_hot = np.zeros((self.num_envs, len(self.tasks)), dtype=np.float32)
        one_hot[np.arange(self.num_envs), self._current] = 1.0
        return np.concatenate([obs, one_hot], axis=1)

    def reset(self) -> VecEnvObs:
        if self._stale:
            self._build()
            if self._replay is not None:
                self._replay_resets(self._replay)
                self._replay = None
        self._current = np.zeros(self.num_envs, dtype=np.int64)  # (N,) task of each sub-env's episode
        self._state = np.zeros((self.num_envs, STATE_DIM))  # (N, S) float64, as EnvPool returns it
        self._steps = np.zeros(self.num_envs, dtype=np.int64)  # (N,) inner steps of the running episode
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_ids(np.arange(self.num_envs))
        return self._observations()

    # --- steps ----------------------------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1, ACTION_DIM)  # (N, H, D)

    def step_wait(self) -> VecEnvStepReturn:
        n_envs, horizon = self.num_envs, self._actions.shape[1]
        rewards = np.zeros(n_envs)
        active = np.ones(n_envs, dtype=bool)
        terminated, truncated = np.zeros(n_envs, dtype=bool), np.zeros(n_envs, dtype=bool)
        success, any_success = np.zeros(n_envs, dtype=bool), np.zeros(n_envs, dtype=bool)
        chunk_steps = np.zeros(n_envs, dtype=np.int64)
        for h in range(horizon):
            running = np.flatnonzero(active)
            if running.size == 0:
                break
            batches = list(self._by_task(running))
            for t, ids in batches:  # every task's pool steps at once (its own threads), then all are collected
                self._pool(t).send(self._actions[ids, h], ids)
            for t, sent in batches:
                state, shaped, _, limit, info = self._pool(t).recv()
                ids = np.asarray(info["env_id"])  # rows come back in EnvPool's order
                assert len(ids) == len(sent), "EnvPool returned another number of sub-envs than it was sent"
                self._state[ids] = state
                self._steps[ids] += 1
                chunk_steps[ids] += 1
                flag = np.asarray(info["success"]) > 0
                reward, ends = success_reward(flag, np.asarray(shaped, dtype=np.float64), self.reward)
                rewards[ids] += reward
                success[ids], any_success[ids] = flag, any_success[ids] | flag
                terminated[ids] = ends
                truncated[ids] = np.asarray(limit, dtype=bool) | (self._steps[ids] >= self.episode_steps)
                active[ids] = ~(terminated[ids] | truncated[ids])
        dones = terminated | truncated
        self.last_terminated, self.last_truncated = terminated, truncated  # (N,) both flags, before the auto-reset
        obs = self._observations()
        infos: list[dict[str, Any]] = []
        for n in range(n_envs):
            info = self._episode_info(n) | {
                "chunk_steps": int(chunk_steps[n]), "inner_steps": int(self._steps[n]),
                "is_success": bool(success[n]), "chunk_any_success": bool(any_success[n]),
                "TimeLimit.truncated": bool(truncated[n] and not terminated[n]),
            }  # fmt: skip
            if dones[n]:
                info["terminal_observation"] = obs[n]
            infos.append(info)
        finished = np.flatnonzero(dones)
        if finished.size:
            self._reset_ids(finished)
            obs = self._observations()
        return obs, rewards.astype(np.float32), dones, infos

    # --- resume ---------------------------------------------------------------------------------------------
    def variation_state(self) -> dict[str, Any]:
        """What :meth:`restore_variation_state` needs to continue every variation stream where it is now."""
        return dict(base_seed=self._base_seed, group_size=self.group_size, env_seeds=self.env_seeds.copy(),
                    resets=self._resets.copy(), episodes=self._episodes.copy(),
                    task_rngs=[r.bit_generator.state for r in self._task_rngs])  # fmt: skip

    def restore_variation_state(self, state: dict[str, Any]) -> None:
        """Continue the streams of :meth:`variation_state` from the next :meth:`reset` on: it rebuilds the pools,
        replays each slot's resets (batched, one call per count) and starts fresh episodes.

        :raises ValueError: at that reset, if the seed no longer draws the saved env seeds.
        """
        self._base_seed, self.group_size = state["base_seed"], int(state["group_size"])
        self._replay, self._stale = state, True

    def _replay_resets(self, state: dict[str, Any]) -> None:
        if not np.array_equal(self.env_seeds, state["env_seeds"]):
            raise ValueError("the saved env seeds are not the ones this VecEnv draws: resume with the same seed")
        target = np.asarray(state["resets"])  # (T, N)
        for t in np.flatnonzero(target.sum(axis=1)):
            for count in range(int(target[t].max())):
                self._pool(int(t)).reset(np.flatnonzero(target[t] > count))
        self._resets, self._episodes = target.copy(), np.asarray(state["episodes"]).copy()
        for rng, saved in zip(self._task_rngs, state["task_rngs"], strict=True):
            rng.bit_generator.state = saved

    # --- the rest of SB3's VecEnv interface -----------------------------------------------------------------
    def _close_pools(self) -> None:
        for pool in self._pools.values():
            pool.close()
        self._pools = {}

    def close(self) -> None:
        self._close_pools()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """This VecEnv's own attribute (``pool``, ``task_slice``, ...), once per indexed sub-env."""
        value = getattr(self, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"EnvPool sub-envs have no settable attributes ({attr_name!r})")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any) -> list:
        if method_name == "set_next_variation":
            raise ValueError("EnvPool cannot reset to a given variation seed: use EnvPoolVecEnv(group_size=G) or "
                             "VariationGroups, which sets it, for same-variation groups")  # fmt: skip
        raise AttributeError(f"EnvPool sub-envs have no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        raise NotImplementedError("rendering through EnvPool is not supported here: use backend='metaworld'")


class EnvPoolEnv(gym.Env):
    """One sub-env of :class:`EnvPoolVecEnv` as a gymnasium env (``gym.make(id, backend="envpool")``).

    ``reset(seed=s)`` draws the env seed from the pool with ``default_rng(s)`` and starts its stream; later
    resets continue it (variation ``(e, k)``). Use :class:`EnvPoolVecEnv` (``make_envpool_vec_env``) for speed:
    here every step is one EnvPool call for one env.

    :param task: a Meta-World v3 task name, ``"MT10"`` or ``"MT50"``.
    :param kwargs: :class:`EnvPoolVecEnv`'s (``chunk_size``, ``reward``, ``episode_steps``, ``seed_pool``,
        ``fixed_task``).
    """

    metadata = {"render_modes": []}  # noqa: RUF012  (gymnasium declares it as an instance attribute)
    render_mode = None

    def __init__(self, task: str, **kwargs: Any) -> None:
        self.venv = EnvPoolVecEnv(task, n_envs=1, num_threads=1, **kwargs)
        self.observation_space, self.action_space = self.venv.observation_space, self.venv.action_space
        self.pool = self.venv.pool
        self._pending: tuple[np.ndarray, dict[str, Any]] | None = None  # the auto-reset episode, not yet returned

    @property
    def task_slice(self) -> tuple[int, int]:
        return self.venv.task_slice

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None or not hasattr(self.venv, "env_seeds"):
            self.venv.seed(seed)
            first: Any = self.venv.reset()
            return first[0], dict(self.venv.reset_infos[0])
        if self._pending is not None:
            obs, info = self._pending
        else:
            self.venv._reset_ids(np.arange(1))
            obs, info = self.venv._observations()[0], dict(self.venv.reset_infos[0])
        self._pending = None
        return obs, info

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        step: Any = self.venv.step(np.asarray(action)[None])  # the VecEnv's obs is one array, not a dict
        obs, rewards, dones, infos = step
        info = infos[0]
        if not dones[0]:
            return obs[0], float(rewards[0]), False, False, info
        self._pending = obs[0], dict(self.venv.reset_infos[0])
        info.pop("TimeLimit.truncated")
        terminal = info.pop("terminal_observation")
        terminated, truncated = bool(self.venv.last_terminated[0]), bool(self.venv.last_truncated[0])
        return terminal, float(rewards[0]), terminated, truncated, info

    def close(self) -> None:
        self.venv.close()


MONITOR_KEYWORDS = ("is_success", "inner_steps")


def make_envpool_vec_env(
    env_id: str,
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    monitor_file: str | None = None,
    info_keywords: Sequence[str] = MONITOR_KEYWORDS,
    **vec_env_kwargs: Any,
) -> VecEnv:
    """``make_vec_env`` for the EnvPool backend: ``VecMonitor(EnvPoolVecEnv(...))`` of a Meta-World suite id.

    :param env_id: ``sb3_dvla/MetaWorld-<task>``, ``-MT10-v3`` or ``-MT50-v3``.
    :param env_kwargs: the id's kwargs (``chunk_size``, ``reward``, ``episode_steps``, ``seed_pool``,
        ``fixed_task``; ``backend`` is ignored).
    :param monitor_file: SB3 monitor file prefix (``<prefix>.monitor.csv``), or ``None``.
    :param info_keywords: info keys the monitor records per episode (MT10 / MT50 add ``task_id``).
    :param vec_env_kwargs: ``group_size``, ``num_threads``.
    :raises ValueError: for an id that is not a Meta-World suite id.
    """
    from stable_baselines3.common.vec_env import VecMonitor

    from sb3_dvla.envs import suite_of

    suite, task = suite_of(env_id)
    if suite != "metaworld" or task is None:
        raise ValueError(f"the EnvPool backend runs the sb3_dvla/MetaWorld-* ids, not {env_id!r}")
    kwargs = {k: v for k, v in (env_kwargs or {}).items() if k not in ("backend", "task")}  # the id names the task
    venv = EnvPoolVecEnv(task, n_envs=n_envs, **kwargs, **vec_env_kwargs)
    venv.spec = gym.spec(env_id)  # VecMonitor writes its id in the monitor file
    venv.seed(seed)
    return VecMonitor(venv, filename=monitor_file, info_keywords=tuple(info_keywords))


def envpool_vec_env_from_fns(env_fns: Sequence[Any], **vec_env_kwargs: Any) -> VecEnv:
    """A ``vec_env_cls`` for SB3's ``make_vec_env`` / rl-zoo: the env functions' id, kwargs and monitor file, as
    one :func:`make_envpool_vec_env` (the first function is called once to read them, then closed).
    """
    from stable_baselines3.common.monitor import Monitor

    probe = env_fns[0]()
    spec = probe.unwrapped.spec
    monitor, layer = None, probe
    while monitor is None and isinstance(layer, gym.Wrapper):
        monitor = layer if isinstance(layer, Monitor) else None
        layer = layer.env
    path = None
    if monitor is not None and monitor.results_writer is not None:
        path = monitor.results_writer.file_handler.name.removesuffix(".monitor.csv")
    keywords = monitor.info_keywords if monitor is not None else MONITOR_KEYWORDS
    probe.close()
    # SB3's make_vec_env asks every env for render_mode="rgb_array"; EnvPoolVecEnv does not render
    env_kwargs = {k: v for k, v in spec.kwargs.items() if k != "render_mode"}
    return make_envpool_vec_env(spec.id, len(env_fns), env_kwargs=env_kwargs, monitor_file=path,
                                info_keywords=keywords, **vec_env_kwargs)  # fmt: skip
