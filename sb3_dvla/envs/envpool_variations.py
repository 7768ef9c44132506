"""EnvPool's task variations, reproduced in Farama's Meta-World env: the mapping between the two backends.

EnvPool's C++ Meta-World seeds one ``std::mt19937`` per sub-env, once, with the sub-env's *env seed* ``e``, and
draws every reset's random vector from it with ``std::uniform_real_distribution<double>(low, high)`` (libstdc++:
``u = (x₀ + 2³² x₁) / 2⁶⁴`` from two 32-bit outputs, ``r = (high − low) · u + low``). Its ``k``-th reset of that
sub-env is therefore a function of ``(e, k)`` alone: that pair *is* the variation on the EnvPool backend.

Farama's env draws the same vector from ``self.np_random.uniform(low, high, size)`` inside ``reset_model()``, with
the same rejection loops (goal too close to the object, ...), but calls ``reset_model()`` twice per ``reset()``
(``SawyerXYZEnv.reset`` and again through ``MujocoEnv.reset``), so each reset consumes two vectors and keeps the
second. :func:`follow_envpool_variations` gives a raw Farama env a generator with EnvPool's stream and makes both
calls of one reset draw the same numbers: its ``k``-th reset then places the goal and objects as EnvPool's
``(e, k)`` does (``tests/test_envpool_backend.py`` checks the first observations; ``benchmarks/envpool_verify.py``
checks all 50 tasks along expert episodes).

``numpy.random.MT19937`` with its legacy seeding is ``std::mt19937(seed)``: its ``random_raw`` outputs are the
C++ generator's 32-bit outputs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

TWO_32 = 2.0**32
TWO_64 = 2.0**64
#: the object quaternion's floats in a Meta-World observation, now (7-10) and one step back (25-28)
QUATERNION_FLOATS = (*range(7, 11), *range(25, 29))


def positions(obs: Any) -> np.ndarray:
    """A Meta-World observation (``(..., 39)``, or with the one-hot task id) without its object quaternions: what
    the two simulators are compared on (EnvPool's near-zero quaternion components differ from Farama's by ~1e-3
    on reach-v3 where the positions agree)."""
    return np.delete(np.asarray(obs, dtype=np.float64), QUATERNION_FLOATS, axis=-1)


class StdUniformStream:
    """``std::mt19937(seed)`` with libstdc++'s ``uniform_real_distribution<double>``, behind numpy's ``uniform``.

    :param seed: the 32-bit seed (EnvPool's env seed).
    """

    def __init__(self, seed: int) -> None:
        self._bits = np.random.MT19937(0)
        self._bits._legacy_seeding(int(seed))

    def uniform(self, low: Any = 0.0, high: Any = 1.0, size: int | tuple[int, ...] | None = None) -> Any:
        """``r_i = (high_i − low_i) · u_i + low_i`` in C order, two 32-bit draws per ``u_i`` (low word first)."""
        shape = np.broadcast_shapes(np.shape(low), np.shape(high)) if size is None else np.shape(np.empty(size))
        lows = np.broadcast_to(np.asarray(low, dtype=np.float64), shape).ravel()
        highs = np.broadcast_to(np.asarray(high, dtype=np.float64), shape).ravel()
        raw = self._bits.random_raw(2 * lows.size).astype(np.float64).reshape(-1, 2)  # (n, 2): x₀, x₁
        u = (raw[:, 0] + raw[:, 1] * TWO_32) / TWO_64
        u = np.where(u >= 1.0, np.nextafter(1.0, 0.0), u)  # generate_canonical's guard
        out = (highs - lows) * u + lows
        return out.reshape(shape) if shape else float(out[0])

    @property
    def state(self) -> Any:
        """The generator's state (to rewind it)."""
        return self._bits.state

    @state.setter
    def state(self, value: Any) -> None:
        self._bits.state = value


def follow_envpool_variations(raw_env: Any, env_seed: int) -> StdUniformStream:
    """Make a raw Farama Meta-World env's resets (without a seed) draw EnvPool's variations ``(env_seed, k)``.

    Both ``reset_model()`` calls of one ``reset()`` start from the same generator state, so the reset consumes
    one vector, as EnvPool's does. Do not pass ``seed=`` to its ``reset`` afterwards (that re-seeds numpy's
    generator).

    :param raw_env: a ``metaworld`` ``SawyerXYZEnv`` with ``seeded_rand_vec`` on (:class:`MetaWorldTask` sets it).
    :param env_seed: EnvPool's env seed of the sub-env to follow.
    :return: the installed stream.
    """
    stream = StdUniformStream(env_seed)
    raw_env.np_random = stream
    reset_model, reset = raw_env.reset_model, raw_env.reset
    mark: list[Any] = []

    def same_draws_reset_model(*args: Any, **kwargs: Any) -> Any:
        stream.state = mark[-1]
        return reset_model(*args, **kwargs)

    def marked_reset(*args: Any, **kwargs: Any) -> Any:
        mark[:] = [stream.state]
        return reset(*args, **kwargs)

    raw_env.reset_model, raw_env.reset = same_draws_reset_model, marked_reset
    return stream


def farama_following(task: str, env_seed: int, fixed_task: int | None = None, **compose_kwargs: Any) -> Any:
    """Farama's env for a suite task (or MT10 / MT50) in this package's wrapper stack, whose resets place EnvPool's
    variations: the oracle the EnvPool backend is checked against, and the Farama side of a paired evaluation.

    A seeded reset restarts the stream at ``(env_seed, 0)``; later resets continue it, as
    :class:`sb3_dvla.envs.envpool_backend.EnvPoolEnv` does. MT10 / MT50 keep one stream per task and pick tasks
    with ``default_rng(env_seed)``, as :class:`~sb3_dvla.envs.envpool_backend.EnvPoolVecEnv` does. ``info`` has
    ``variation_seed`` (``env_seed``) and ``variation_episode`` (of the task's stream).

    :param compose_kwargs: :func:`sb3_dvla.envs.compose.compose`'s ``chunk_size``, ``reward``, ``episode_steps``.
    """
    from sb3_dvla.envs.compose import compose
    from sb3_dvla.envs.metaworld import BENCHMARKS, MetaWorldMultiTask, MetaWorldTask

    class FollowingTask(MetaWorldTask):
        def __init__(self, name: str, **kwargs: Any) -> None:
            super().__init__(name, **kwargs)
            self._episode = -1

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            if seed is not None or self._episode < 0:
                follow_envpool_variations(self._env, env_seed)
                self._episode = -1
            self._episode += 1
            obs, info = super().reset(seed=None, options=options)
            return obs, {**info, "variation_seed": int(env_seed), "variation_episode": self._episode}

    class FollowingMultiTask(MetaWorldMultiTask):
        def _env(self, task_id: int) -> MetaWorldTask:
            if task_id not in self._envs:
                self._envs[task_id] = FollowingTask(self.tasks[task_id], **self._task_kwargs)
            return self._envs[task_id]

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            if seed is not None or not hasattr(self, "_tasks_rng"):
                self._tasks_rng = np.random.default_rng(int(env_seed))
                self._restart = set(range(len(self.tasks)))
            self._current = (
                self.fixed_task if self.fixed_task is not None else int(self._tasks_rng.integers(len(self.tasks)))
            )
            restart = self._current in self._restart
            self._restart.discard(self._current)
            state, info = self._env(self._current).reset(seed=0 if restart else None)
            return self._obs(state), {**info, "task_id": self._current}

    base = FollowingMultiTask(task, fixed_task=fixed_task) if task in BENCHMARKS else FollowingTask(task)
    return compose(base, seed_pool=None, **compose_kwargs)
