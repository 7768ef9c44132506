"""``ShardedVecEnv``: ``n`` envs in ``n_workers`` processes, each worker stepping its shard as a ``DummyVecEnv``.

SB3's ``SubprocVecEnv`` gives every env its own process. With 16 envs on a 2-core machine that is 16 processes
taking turns and 16 pipe round trips per step. Here the envs are split into ``n_workers`` contiguous shards
(``numpy.array_split`` order, so env ``i`` keeps its index); one ``step`` sends each worker its shard's actions,
the workers step their ``DummyVecEnv`` in parallel and the results are concatenated in env order. Observations,
rewards, dones, infos and ``reset_infos`` are exactly what a ``DummyVecEnv`` over the same env functions returns
(tested), so seeding (env ``i`` resets with ``seed + i``), ``env_method`` / ``get_attr`` / ``set_attr`` by index
and every VecEnv wrapper (``VariationGroups``, ``VecNormalize``) behave the same.

While the workers simulate, the main process waits; while the policy decides, the workers wait. So the policy
and the optimizer may use the cores too: ``torch.set_num_threads(n_workers)`` in the main process
(``benchmarks/rollout_throughput.py`` measures the layouts).

    make_vec_env("sb3_dvla/MetaWorld-reach-v3", n_envs=16, vec_env_cls=ShardedVecEnv,
                 vec_env_kwargs=dict(n_workers=2))
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices, VecEnvObs, VecEnvStepReturn


def serve(venv: VecEnv, cmd: str, data: Any) -> Any:
    """One command of a shard's server (a worker process or a Ray actor) on its ``venv``: the answer to send back.

    ``step`` also returns the shard's ``reset_infos``, ``reset`` takes the shard's options; the per-env commands
    take shard-local indices; ``vec_has`` / ``vec_method`` reach the shard's VecEnv itself (EnvPool's groups).
    """
    if cmd == "step":
        obs, rewards, dones, infos = venv.step(data)
        return obs, rewards, dones, infos, list(venv.reset_infos)
    if cmd == "reset":
        venv.set_options(data)
        obs = venv.reset()
        return obs, list(venv.reset_infos)
    if cmd == "seed":
        return venv.seed(data)
    if cmd == "spaces":
        return venv.observation_space, venv.action_space, venv.metadata, venv.render_mode
    if cmd == "get_attr":
        return venv.get_attr(data[0], data[1])
    if cmd == "set_attr":
        return venv.set_attr(data[0], data[1], data[2])
    if cmd == "env_method":
        return venv.env_method(data[0], *data[1], indices=data[3], **data[2])
    if cmd == "env_is_wrapped":
        return venv.env_is_wrapped(data[0], data[1])
    if cmd == "get_images":
        return venv.get_images()
    if cmd == "vec_has":  # the shard's VecEnv (not its envs) has this attribute
        return hasattr(venv, data)
    if cmd == "vec_method":  # a method of the shard's VecEnv: (name, args)
        return getattr(venv, data[0])(*data[1])
    raise NotImplementedError(f"shard server: unknown command {cmd!r}")


def _worker(remote: Any, parent_remote: Any, env_fns: CloudpickleWrapper) -> None:
    """Serve one shard over a pipe: ``(command, data)`` in, :func:`serve`'s answer out, until ``close``."""
    parent_remote.close()
    venv = DummyVecEnv(env_fns.var)
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if cmd == "close":
            venv.close()
            remote.close()
            break
        remote.send(serve(venv, cmd, data))


def _concat(parts: Sequence[Any]) -> Any:
    """Concatenate the shards' observations (arrays, or dicts of arrays) along the env axis."""
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return np.concatenate(parts)


def split_shards(n_envs: int, n_workers: int) -> list[np.ndarray]:
    """Contiguous shards of env indices, ``numpy.array_split`` order (env ``i`` keeps its index).

    :raises ValueError: for ``n_workers < 1`` or a non-integer count.
    """
    if int(n_workers) != n_workers or n_workers < 1:
        raise ValueError(f"n_workers must be an integer >= 1, got {n_workers!r}")
    return [s for s in np.array_split(np.arange(n_envs), min(int(n_workers), n_envs)) if s.size]


class ShardVecEnv(VecEnv):
    """The client side of a VecEnv whose envs live in shards served elsewhere (:func:`serve` answers there).

    Subclasses say how a command reaches shard ``w`` and how its answer comes back (:meth:`_send`,
    :meth:`_recv`) and how the servers stop (:meth:`_shutdown`); everything else (stepping, seeding,
    per-env access by global index) is here, so every transport returns exactly what a ``DummyVecEnv`` over the
    same env functions returns.
    """

    shards: list[np.ndarray]

    def _send(self, w: int, cmd: str, data: Any) -> None:
        raise NotImplementedError

    def _recv(self, w: int) -> Any:
        raise NotImplementedError

    def _shutdown(self) -> None:
        raise NotImplementedError

    def _start(self, n_envs: int) -> None:
        """Ask shard 0 for the spaces and initialise the VecEnv (call once the servers run)."""
        self._send(0, "spaces", None)
        observation_space, action_space, self.metadata, self.render_mode = self._recv(0)
        super().__init__(n_envs, observation_space, action_space)
        self.waiting, self.closed = False, False

    def _step_answer(self, w: int) -> Any:
        """Shard ``w``'s answer to the step sent last (a transport that recovers lost shards overrides it)."""
        return self._recv(w)

    # ------------------------------------------------------------------ stepping
    def step_async(self, actions: np.ndarray) -> None:
        for w, shard in enumerate(self.shards):
            self._send(w, "step", actions[shard[0] : shard[-1] + 1])
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        results = [self._step_answer(w) for w in range(len(self.shards))]
        self.waiting = False
        obs, rewards, dones, infos, reset_infos = zip(*results, strict=True)
        self.reset_infos = [info for part in reset_infos for info in part]
        infos_flat = [info for part in infos for info in part]
        return _concat(obs), np.concatenate(rewards), np.concatenate(dones), infos_flat

    def reset(self) -> VecEnvObs:
        for w, shard in enumerate(self.shards):
            seeds = [self._seeds[i] for i in shard]
            if seeds[0] is not None:  # VecEnv.seed(s) gives env i the seed s + i: the shard's base is its first
                assert seeds == list(range(seeds[0], seeds[0] + len(seeds))), seeds
                self._send(w, "seed", seeds[0])
                self._recv(w)
            self._send(w, "reset", [self._options[i] for i in shard])
        results = [self._recv(w) for w in range(len(self.shards))]
        obs, reset_infos = zip(*results, strict=True)
        self.reset_infos = [info for part in reset_infos for info in part]
        self._reset_seeds()
        self._reset_options()
        return _concat(obs)

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting:
            for w in range(len(self.shards)):
                self._recv(w)
        self._shutdown()
        self.closed = True

    def get_images(self) -> Sequence[np.ndarray | None]:
        for w in range(len(self.shards)):
            self._send(w, "get_images", None)
        return [image for w in range(len(self.shards)) for image in self._recv(w)]

    # ------------------------------------------------------------------ per-env access by global index
    def _route(self, indices: VecEnvIndices) -> list[tuple[int, list[int]]]:
        """``(worker, local indices)`` for the global ``indices``, in worker order."""
        wanted = set(self._get_indices(indices))
        routes = []
        for w, shard in enumerate(self.shards):
            local = [j for j, i in enumerate(shard) if int(i) in wanted]
            if local:
                routes.append((w, local))
        return routes

    def _ask(self, cmd: str, indices: VecEnvIndices, make: Callable[[list[int]], Any]) -> list[Any]:
        routes = self._route(indices)
        for w, local in routes:
            self._send(w, cmd, make(local))
        return [value for w, _ in routes for value in self._recv(w)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._ask("get_attr", indices, lambda local: (attr_name, local))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for w, local in self._route(indices):
            self._send(w, "set_attr", (attr_name, value, local))
            self._recv(w)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        return self._ask("env_method", indices, lambda local: (method_name, method_args, method_kwargs, local))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._ask("env_is_wrapped", indices, lambda local: (wrapper_class, local))


class ShardedVecEnv(ShardVecEnv):
    """A VecEnv over ``n_workers`` processes, each running a ``DummyVecEnv`` of a contiguous shard of the envs.

    :param env_fns: one function per env.
    :param n_workers: worker processes (at most ``len(env_fns)``).
    :param start_method: multiprocessing start method (default: ``forkserver`` where available, as SB3's
        ``SubprocVecEnv``).
    :raises ValueError: for ``n_workers < 1``.
    """

    def __init__(
        self, env_fns: list[Callable[[], gym.Env]], n_workers: int = 2, start_method: str | None = None
    ) -> None:
        self.shards = split_shards(len(env_fns), n_workers)
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.remotes, self.processes = [], []
        for shard in self.shards:
            remote, work_remote = ctx.Pipe()
            fns = CloudpickleWrapper([env_fns[i] for i in shard])
            process = ctx.Process(target=_worker, args=(work_remote, remote, fns), daemon=True)  # type: ignore[attr-defined]
            process.start()
            work_remote.close()
            self.remotes.append(remote)
            self.processes.append(process)
        self._start(len(env_fns))

    def _send(self, w: int, cmd: str, data: Any) -> None:
        self.remotes[w].send((cmd, data))

    def _recv(self, w: int) -> Any:
        return self.remotes[w].recv()

    def _shutdown(self) -> None:
        for remote in self.remotes:
            remote.send(("close", None))
        for process in self.processes:
            process.join()
