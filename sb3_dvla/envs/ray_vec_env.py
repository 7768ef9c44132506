"""``RayVecEnv``: the envs in Ray actors, each stepping a contiguous shard as a ``DummyVecEnv``.

The contract of :class:`sb3_dvla.ShardedVecEnv` (same shards, same answers as a ``DummyVecEnv`` over the same env
functions: seeding, ``env_method`` / ``get_attr`` / ``set_attr`` by global index, every VecEnv wrapper), with each
shard served by a Ray actor instead of a local process, so the shards can sit on other machines of a Ray cluster.
PPO's update stays in the calling process: only the simulation is distributed.

- ``address=None``: a local Ray is started on first use (``ray.init()``; nothing to set up) and shut down when the
  last ``RayVecEnv`` that started it closes; ``"auto"`` or ``"host:port"`` joins a running cluster
  (``ray start --head`` there), which is left running. An already initialised Ray is used as it is.
- ``num_cpus``: the CPUs each actor reserves (Ray places it where they are free); ``spread=True`` asks Ray to put
  the actors on different nodes (``scheduling_strategy="SPREAD"``).

**Lost actors.** If an actor dies (its process or its node), the next call to it raises, and this class:

1. starts a new actor for the shard from the same env functions (Ray places it on a live node);
2. replays to each of its envs the ``env_method`` / ``set_attr`` calls made since that env's last reset (so a
   variation that :class:`~sb3_dvla.VariationGroups` pre-assigned for the next reset is kept); state set before
   that reset is lost;
3. at the next step, resets the shard's envs instead of stepping them and reports their episodes as ended:
   ``done = True``, reward 0, ``info["episode_dropped"] = True``, ``info["TimeLimit.truncated"] = True`` and the
   reset observation as ``terminal_observation``.

Each loss is counted (:attr:`restarts`, :attr:`dropped_episodes`) and warned about; :class:`~sb3_dvla.DVLAMetrics`
logs ``rollout/dropped_episodes`` and :class:`~sb3_dvla.GroupAdvantage` leaves a dropped episode out of its group.
The run goes on; after a loss it is no longer bit-identical to a ``DummyVecEnv`` run (the new envs' own RNGs
restart).

    make_vec_env("sb3_dvla/MetaWorld-reach-v3", n_envs=16, vec_env_cls=RayVecEnv,
                 vec_env_kwargs=dict(n_workers=2))
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_dvla.envs.sharded import ShardVecEnv, serve, split_shards

_OWNED: list[RayVecEnv] = []  #: open RayVecEnvs that share the Ray instance one of them started
JOURNALED = ("env_method", "set_attr")  #: the commands replayed to an env rebuilt after a loss


ShardMaker = Callable[[list[Callable[[], gym.Env]]], VecEnv]  #: a shard's env functions -> its VecEnv


def shard_maker(shard_vec_env: str | ShardMaker | None) -> ShardMaker:
    """``None`` / ``"dummy"``: ``DummyVecEnv``; ``"envpool"``: one :class:`~sb3_dvla.EnvPoolVecEnv` per shard
    (:func:`~sb3_dvla.envs.envpool_backend.envpool_vec_env_from_fns`); a callable is used as it is.

    :raises ValueError: for another name.
    """
    if shard_vec_env is None or shard_vec_env == "dummy":
        return DummyVecEnv
    if shard_vec_env == "envpool":
        from sb3_dvla.envs.envpool_backend import envpool_vec_env_from_fns

        return envpool_vec_env_from_fns
    if callable(shard_vec_env):
        return shard_vec_env
    raise ValueError(f"shard_vec_env must be 'dummy', 'envpool' or a callable, got {shard_vec_env!r}")


class ShardServer:
    """A Ray actor's state: one shard's VecEnv, answering :func:`sb3_dvla.envs.sharded.serve`."""

    def __init__(self, env_fns: list[Callable[[], gym.Env]], make: ShardMaker) -> None:
        self.venv: VecEnv = make(env_fns)

    def call(self, cmd: str, data: Any) -> Any:
        return serve(self.venv, cmd, data)

    def pid(self) -> int:
        import os

        return os.getpid()

    def node(self) -> str:
        import ray

        return str(ray.get_runtime_context().get_node_id())


def _lost_errors() -> tuple[type[BaseException], ...]:
    """The exceptions a call to a dead actor (or one on a dead node) raises."""
    from ray.exceptions import ActorDiedError, ActorUnavailableError, RayActorError

    return (RayActorError, ActorDiedError, ActorUnavailableError)


class RayVecEnv(ShardVecEnv):
    """A VecEnv whose shards are Ray actors (see the module docstring).

    :param env_fns: one function per env (sent to the actors with cloudpickle).
    :param n_workers: actors (at most ``len(env_fns)``).
    :param address: ``None`` (a local Ray, started here if none runs), ``"auto"`` or a head's ``"host:port"``.
    :param num_cpus: CPUs each actor reserves.
    :param spread: place the actors on different nodes where the cluster has them.
    :param max_restarts: lost actors replaced before a loss is raised instead (``-1``: no limit).
    :param shard_vec_env: each shard's VecEnv (:func:`shard_maker`): ``"dummy"`` (default) or ``"envpool"``;
        EnvPool shards keep their own same-variation groups (:attr:`native_groups`, ``set_group_size``) and
        variation streams (:meth:`variation_state`).
    :raises ValueError: for ``n_workers < 1``.
    """

    def __init__(
        self,
        env_fns: list[Callable[[], gym.Env]],
        n_workers: int = 2,
        address: str | None = None,
        num_cpus: float = 1.0,
        spread: bool = False,
        max_restarts: int = -1,
        shard_vec_env: str | ShardMaker | None = None,
    ) -> None:
        import ray

        self.shards = split_shards(len(env_fns), n_workers)
        self.owns_ray = False
        if not ray.is_initialized():
            ray.init(address=address, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
            self.owns_ray = address is None
        if self.owns_ray or (_OWNED and address is None):
            _OWNED.append(self)
        self.env_fns, self.make_shard = env_fns, shard_maker(shard_vec_env)
        self.max_restarts = int(max_restarts)
        options: dict[str, Any] = dict(num_cpus=num_cpus, max_restarts=0, max_task_retries=0)
        if spread:
            options["scheduling_strategy"] = "SPREAD"
        self._actor_cls = ray.remote(ShardServer).options(**options)
        self.actors = [self._new_actor(w) for w in range(len(self.shards))]
        self._pending: list[tuple[str, Any, Any] | None] = [None] * len(self.shards)  # (cmd, data, ObjectRef)
        self.journal: list[list[tuple[str, Any]]] = [[] for _ in env_fns]  #: per env, calls since its last reset
        self.shard_calls: list[list[tuple[str, Any]]] = [[] for _ in self.shards]  #: per shard, its VecEnv's setup
        self.stale = [False] * len(self.shards)  #: rebuilt shards whose running episodes are to be dropped
        self.answered = [False] * len(self.shards)  #: each shard's actor has answered a call
        self.restarts = 0  #: actors replaced after a loss
        self.dropped_episodes = 0  #: episodes ended by a loss
        self._start(len(env_fns))
        self._send(0, "vec_has", "set_group_size")
        self.native_groups = bool(self._recv(0))  #: the shards group their own sub-envs (EnvPool)

    def _new_actor(self, w: int) -> Any:
        return self._actor_cls.remote([self.env_fns[i] for i in self.shards[w]], self.make_shard)

    def _each_shard(self, name: str, args: list[tuple[Any, ...]]) -> list[Any]:
        """``shard_vec.name(*args[w])`` on every shard's VecEnv (remembered, and replayed to a rebuilt shard)."""
        for w in range(len(self.shards)):
            self.shard_calls[w].append(("vec_method", (name, args[w])))
            self._send(w, "vec_method", (name, args[w]))
        return [self._recv(w) for w in range(len(self.shards))]

    # ------------------------------------------------------------------ EnvPool shards
    def set_group_size(self, group_size: int) -> None:
        """Each shard's own groups of ``group_size`` sub-envs (EnvPool shards: ``native_groups``).

        :raises AttributeError: for shards without their own groups (``VariationGroups`` then assigns variations
            through ``env_method``, as on a ``DummyVecEnv``).
        """
        if not self.native_groups:
            raise AttributeError("this RayVecEnv's shards have no groups of their own (shard_vec_env='envpool' has)")
        self._each_shard("set_group_size", [(group_size,)] * len(self.shards))

    def variation_state(self) -> list[Any] | None:
        """Each EnvPool shard's variation streams, for :class:`~sb3_dvla.Resumable` (``None``: other shards)."""
        if not self.native_groups:
            return None
        for w in range(len(self.shards)):
            self._send(w, "vec_method", ("variation_state", ()))
        return [self._recv(w) for w in range(len(self.shards))]

    def restore_variation_state(self, states: list[Any]) -> None:
        """Continue each shard's streams of :meth:`variation_state` from the next reset on."""
        self._each_shard("restore_variation_state", [(state,) for state in states])

    # ------------------------------------------------------------------ transport
    def _send(self, w: int, cmd: str, data: Any) -> None:
        if cmd == "step" and self.stale[w]:  # a rebuilt shard: reset instead (_step_answer ends its episodes)
            cmd, data = "reset", [None] * len(self.shards[w])
        if cmd == "reset":
            self.stale[w] = False
            for i in self.shards[w]:
                self.journal[int(i)] = []
        elif cmd in JOURNALED:
            for j in data[2] if cmd == "set_attr" else data[3]:  # the shard-local indices it names
                self.journal[int(self.shards[w][j])].append((cmd, data))
        self._pending[w] = (cmd, data, self.actors[w].call.remote(cmd, data))

    def _recv(self, w: int) -> Any:
        import ray

        pending = self._pending[w]
        assert pending is not None, f"no call in flight to shard {w}"
        cmd, data, ref = pending
        self._pending[w] = None
        try:
            answer = ray.get(ref)
        except _lost_errors() as err:
            if not self.answered[w]:  # a new actor that never answered: its env functions fail, not a loss
                raise RuntimeError(f"RayVecEnv: shard {w}'s actor could not start: {err}") from err
            self._recover(w, err)
            self._send(w, cmd, data)  # again, to the new actor (a step becomes the shard's reset)
            return self._recv(w)
        self.answered[w] = True
        return answer

    def _recover(self, w: int, err: BaseException) -> None:
        """Replace shard ``w``'s lost actor and replay its envs' journals (module docstring)."""
        import ray

        if 0 <= self.max_restarts <= self.restarts:
            raise RuntimeError(f"RayVecEnv: shard {w}'s actor was lost after {self.restarts} restarts") from err
        ray.kill(self.actors[w], no_restart=True)
        self.restarts += 1
        warnings.warn(
            f"RayVecEnv: the actor of shard {w} (envs {int(self.shards[w][0])}-{int(self.shards[w][-1])}) was lost "
            f"({type(err).__name__}); restarted it (restart {self.restarts}); its running episodes are dropped",
            RuntimeWarning,
            stacklevel=3,
        )
        self.actors[w] = actor = self._new_actor(w)
        calls = self.shard_calls[w] + [call for i in self.shards[w] for call in self.journal[int(i)]]
        try:
            ray.get(actor.pid.remote())  # it starts (its env functions run)
            for cmd, data in {id(call): call for call in calls}.values():  # a call that named several envs: once
                ray.get(actor.call.remote(cmd, data))
        except _lost_errors() as again:
            raise RuntimeError(f"RayVecEnv: shard {w}'s new actor could not start: {again}") from again
        self.stale[w] = True

    def _step_answer(self, w: int) -> Any:
        answer = self._recv(w)
        shard = self.shards[w]
        if len(answer) == 5:  # a step: the envs that ended reset, their journals start again
            for j in np.flatnonzero(answer[2]):
                self.journal[int(shard[j])] = []
            if self.native_groups:  # shard-local group ids -> ids unique across the shards
                for info in answer[3]:
                    if "variation_group" in info:
                        info["variation_group"] = int(info["variation_group"]) * len(self.shards) + w
            return answer
        obs, reset_infos = answer  # the reset of a rebuilt shard: its episodes end here
        n = len(shard)
        self.dropped_episodes += n
        infos = [
            {"episode_dropped": True, "TimeLimit.truncated": True, "terminal_observation": _row(obs, j)}
            for j in range(n)
        ]
        return obs, np.zeros(n, dtype=np.float32), np.ones(n, dtype=bool), infos, reset_infos

    def _shutdown(self) -> None:
        import ray

        for actor in self.actors:
            ray.kill(actor, no_restart=True)
        if self in _OWNED:
            _OWNED.remove(self)
            if not _OWNED and ray.is_initialized():
                ray.shutdown()

    def actor_nodes(self) -> list[str]:
        """The Ray node id each shard's actor runs on."""
        import ray

        return [str(n) for n in ray.get([actor.node.remote() for actor in self.actors])]


def _row(obs: Any, j: int) -> Any:
    """Env ``j``'s observation out of a shard's batch (arrays, or dicts of arrays)."""
    return {k: v[j] for k, v in obs.items()} if isinstance(obs, dict) else obs[j]


def zoo_vec_env_cls(shard_vec_env: str | None = None) -> Callable[..., RayVecEnv]:
    """rl-zoo's ``default_vec_env_cls`` for ``--vec-env ray`` / ``ray-envpool`` (the hook modules
    :mod:`sb3_dvla.envs.zoo_ray`, :mod:`sb3_dvla.envs.zoo_ray_envpool`): ``SB3_DVLA_WORKERS`` actors (default 2)
    on the Ray at ``SB3_DVLA_RAY_ADDRESS`` (default: a local one, started on demand)."""
    import os
    from functools import partial

    workers = int(os.environ.get("SB3_DVLA_WORKERS", "2"))
    address = os.environ.get("SB3_DVLA_RAY_ADDRESS") or None
    print(f"sb3_dvla: rl-zoo envs are RayVecEnv(n_workers={workers}, address={address!r}, "
          f"shard_vec_env={shard_vec_env!r})", flush=True)  # fmt: skip
    return partial(RayVecEnv, n_workers=workers, address=address, shard_vec_env=shard_vec_env)
