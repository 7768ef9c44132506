"""Observation modes of the suite envs: state, camera pixels, pixels + proprioception, with or without an
instruction in place of the one-hot task id.

``gym.make(id, obs_mode="state" | "pixels" | "pixels+proprio", instruction=False | True, camera=..., image_size=...)``
on a Meta-World id wraps its stack in :class:`ObservationModes`, outermost, so a frame is rendered once per
*decision* (after the whole action chunk), not once per simulator step. Shape legend: ``S`` state floats, ``T``
tasks of a multi-task id, ``L`` instruction tokens, ``s`` the image side.

- ``obs_mode="state"``, ``instruction=False``: today's ``Box`` (state, and the one-hot task id on MT10 / MT50): no
  wrapper at all.
- Otherwise a ``Dict``:
  - ``"image"``: ``(s, s, 3)`` uint8, channel-last, bounds 0-255 (what SB3's ``is_image_space`` accepts), from
    :class:`~sb3_dvla.envs.rendering.FastRenderer` at ``camera``;
  - ``"proprio"`` (``pixels+proprio``): ``(4,)`` float32, the hand position and the gripper opening (the first 4
    state floats);
  - ``"state"`` (``state`` mode): ``(S,)`` float32;
  - ``"instruction"`` (``instruction=True``): ``(L,)`` int64 token ids of the episode's task
    (:mod:`sb3_dvla.envs.instructions`); the one-hot task id is then *not* in the observation;
  - ``"task_id"`` (a multi-task id without ``instruction``): ``(T,)`` float32 one-hot.

The base env says what to draw and which task runs through ``sim()`` (an object with ``model`` and ``data``)
and ``task_name`` (:class:`~sb3_dvla.envs.metaworld.MetaWorldTask`, ``MetaWorldMultiTask``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_dvla.envs.instructions import MAX_TOKENS, VOCABULARY, instruction, tokenize
from sb3_dvla.envs.rendering import FastRenderer

OBS_MODES = ("state", "pixels", "pixels+proprio")
PROPRIO_DIMS = 4  #: hand position (3) and gripper opening (1): the first state floats of every Meta-World task


def check_obs_mode(obs_mode: str) -> str:
    """``obs_mode`` if it is one of :data:`OBS_MODES`.

    :raises ValueError: otherwise, naming them.
    """
    if obs_mode not in OBS_MODES:
        raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {obs_mode!r}")
    return obs_mode


class ObservationModes(gym.ObservationWrapper):
    """The ``Dict`` observation of an observation mode (module docstring).

    :param env: the composed stack (chunk wrapper outermost) of a base env with ``sim()`` and ``task_name``.
    :param obs_mode: one of :data:`OBS_MODES`.
    :param instruction: the task's instruction (token ids) instead of the one-hot task id.
    :param state_dims: ``S``, the state floats before the one-hot task id.
    :param n_tasks: ``T`` (0: a single-task id, no one-hot).
    :param camera: the camera frames are drawn from.
    :param image_size: ``s``, the square frame's side.
    :param paraphrase: with ``instruction``, the held-out paraphrase ``0..2`` instead of the training instruction.
    :raises ValueError: for an unknown mode, a paraphrase without instructions, or a camera the scene lacks.
    """

    def __init__(
        self,
        env: gym.Env,
        obs_mode: str,
        instruction: bool,
        state_dims: int,
        n_tasks: int = 0,
        camera: str = "corner",
        image_size: int = 64,
        paraphrase: int | None = None,
    ) -> None:
        super().__init__(env)
        self.obs_mode, self.instruction = check_obs_mode(obs_mode), bool(instruction)
        if paraphrase is not None and not instruction:
            raise ValueError("paraphrase picks a held-out instruction: it needs instruction=True")
        if paraphrase is not None and paraphrase not in (0, 1, 2):
            raise ValueError(f"paraphrase must be 0, 1 or 2 (three held-out paraphrases per task), got {paraphrase!r}")
        self.state_dims, self.n_tasks, self.paraphrase = int(state_dims), int(n_tasks), paraphrase
        self.camera, self.image_size = camera, int(image_size)
        self._renderers: dict[int, FastRenderer] = {}  # one per scene (a multi-task id has one per task)
        self.frames = 0  #: frames rendered (one per reset and per decision)
        keys: dict[str, spaces.Space] = {}
        if obs_mode != "state":
            keys["image"] = spaces.Box(0, 255, (self.image_size, self.image_size, 3), dtype=np.uint8)
        if obs_mode == "pixels+proprio":
            keys["proprio"] = spaces.Box(-np.inf, np.inf, (PROPRIO_DIMS,), dtype=np.float32)
        if obs_mode == "state":
            keys["state"] = spaces.Box(-np.inf, np.inf, (self.state_dims,), dtype=np.float32)
        if self.instruction:
            keys["instruction"] = spaces.Box(0, len(VOCABULARY) + 1, (MAX_TOKENS,), dtype=np.int64)
        elif self.n_tasks:
            keys["task_id"] = spaces.Box(0.0, 1.0, (self.n_tasks,), dtype=np.float32)
        self.observation_space = spaces.Dict(keys)
        self.frame()  # fails now, with the scene's cameras, for a camera it lacks

    def frame(self) -> np.ndarray:
        """``(s, s, 3)`` uint8: the current scene from :attr:`camera`."""
        sim = self.env.unwrapped.sim()  # type: ignore[attr-defined]
        renderer = self._renderers.get(id(sim.model))
        if renderer is None:
            renderer = FastRenderer(sim.model, self.image_size, self.image_size, self.camera)
            self._renderers[id(sim.model)] = renderer
        self.frames += 1
        return renderer.render(sim.data)

    def observation(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        state = np.asarray(observation, dtype=np.float32)
        out: dict[str, np.ndarray] = {}
        if self.obs_mode != "state":
            out["image"] = self.frame()
        if self.obs_mode == "pixels+proprio":
            out["proprio"] = state[:PROPRIO_DIMS].copy()
        if self.obs_mode == "state":
            out["state"] = state[: self.state_dims].copy()
        if self.instruction:
            task = str(self.env.unwrapped.task_name)  # type: ignore[attr-defined]
            out["instruction"] = tokenize(instruction(task, self.paraphrase))
        elif self.n_tasks:
            out["task_id"] = state[self.state_dims : self.state_dims + self.n_tasks].copy()
        return out

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
        super().close()


def observation_wrapper(obs_mode: str = "state", instruction: bool = False, **kwargs: Any) -> Any:
    """``None`` for today's state ``Box`` (``state`` without instruction), else a function that wraps a composed
    stack in :class:`ObservationModes` with ``kwargs``."""
    if check_obs_mode(obs_mode) == "state" and not instruction:
        if kwargs.get("paraphrase") is not None:
            raise ValueError("paraphrase picks a held-out instruction: it needs instruction=True")
        return None
    return lambda env: ObservationModes(env, obs_mode, instruction, **kwargs)
