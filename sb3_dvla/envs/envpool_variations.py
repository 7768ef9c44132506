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


def farama_following(task: str, env_seed: int, **compose_kwargs: Any) -> Any:
    """Farama's env for ``task`` in this package's wrapper stack, whose resets place EnvPool's variations
    ``(env_seed, 0), (env_seed, 1), ...``: the oracle the EnvPool backend is checked against.

    :param compose_kwargs: :func:`sb3_dvla.envs.compose.compose`'s (``chunk_size``, ``reward``, ``episode_steps``);
        the seed pool is ``[env_seed]`` (its draw is ignored).
    """
    from sb3_dvla.envs.compose import compose
    from sb3_dvla.envs.metaworld import MetaWorldTask

    class FollowingTask(MetaWorldTask):
        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            return super().reset(seed=None, options=options)

    base = FollowingTask(task)
    follow_envpool_variations(base._env, env_seed)
    return compose(base, seed_pool=[int(env_seed)], **compose_kwargs)
