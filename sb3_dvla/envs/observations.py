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
  - ``"task_id"`` (a multi-task id without ``instruction``): ``(T,)`` float32 one-hot;
  - Fetch keeps ``"achieved_goal"`` and ``"desired_goal"`` (a goal-conditioned env; its goal is also drawn).

A suite says what to draw, which task runs and where the state and proprioception sit through a
:class:`Source` (:func:`metaworld_source`, :func:`fetch_source`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_dvla.envs.instructions import MAX_TOKENS, VOCABULARY, tokenize
from sb3_dvla.envs.instructions import instruction as instruction_of  # `instruction` is also a flag here
from sb3_dvla.envs.rendering import SHARED, Camera

OBS_MODES = ("state", "pixels", "pixels+proprio")
PROPRIO_DIMS = 4  #: hand position (3) and gripper opening (1): the first state floats of every Meta-World task


@dataclass(frozen=True)
class Source:
    """What :class:`ObservationModes` reads from a suite.

    ``sim()``: the MuJoCo object of the scene (``model``, ``data``); ``task_name()``: the running task (a key of
    :data:`~sb3_dvla.envs.instructions.INSTRUCTIONS`); ``state(obs)``: ``(S,)``; ``proprio(obs)``: ``(4,)``;
    ``task_id(obs)``: ``(T,)`` one-hot of a multi-task id (``n_tasks`` > 0); ``goals``: keys of the suite's
    observation kept as they are (Fetch's ``achieved_goal`` / ``desired_goal``: a goal-conditioned env keeps them,
    and SB3's ``check_env`` requires them of one).
    """

    sim: Callable[[], Any]
    task_name: Callable[[], str]
    state: Callable[[Any], np.ndarray]
    proprio: Callable[[Any], np.ndarray]
    state_dims: int
    n_tasks: int = 0
    task_id: Callable[[Any], np.ndarray] | None = None
    goals: tuple[str, ...] = ()


def metaworld_source(base: Any, state_dims: int, n_tasks: int) -> Source:
    """A Meta-World task or MT10 / MT50 env: ``[state (S) ; one-hot (T)]``, hand position and gripper first."""
    return Source(sim=base.sim, task_name=lambda: str(base.task_name),
                  state=lambda obs: np.asarray(obs[:state_dims], dtype=np.float32),
                  proprio=lambda obs: np.asarray(obs[:PROPRIO_DIMS], dtype=np.float32),
                  state_dims=state_dims, n_tasks=n_tasks,
                  task_id=lambda obs: np.asarray(obs[state_dims : state_dims + n_tasks], dtype=np.float32))  # fmt: skip


def fetch_source(base: gym.Env, task: str) -> Source:
    """A Fetch env: its ``observation`` vector (gripper position first, the two finger widths at 9-10)."""

    def proprio(obs: dict[str, np.ndarray]) -> np.ndarray:
        o = obs["observation"]
        return np.array([*o[:3], o[9] + o[10]], dtype=np.float32)

    robot = base.unwrapped
    dims = int(base.observation_space["observation"].shape[0])  # type: ignore[index]
    return Source(sim=lambda: robot, task_name=lambda: task,
                  state=lambda obs: np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float32),
                  proprio=proprio, state_dims=dims + 3, goals=("achieved_goal", "desired_goal"))  # fmt: skip


def check_obs_mode(obs_mode: str) -> str:
    """``obs_mode`` if it is one of :data:`OBS_MODES`.

    :raises ValueError: otherwise, naming them.
    """
    if obs_mode not in OBS_MODES:
        raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {obs_mode!r}")
    return obs_mode


class ObservationModes(gym.ObservationWrapper):
    """The ``Dict`` observation of an observation mode (module docstring).

    :param env: the composed stack (chunk wrapper outermost).
    :param obs_mode: one of :data:`OBS_MODES`.
    :param instruction: the task's instruction (token ids) instead of the one-hot task id.
    :param source: where the scene, the task, the state and the proprioception come from.
    :param camera: the camera frames are drawn from: the scene's own, a preset (``"table"``) or a
        :class:`~sb3_dvla.envs.rendering.FreeCamera` (:mod:`sb3_dvla.envs.rendering`).
    :param image_size: ``s``, the square frame's side.
    :param paraphrase: with ``instruction``, the held-out paraphrase ``0..2`` instead of the training instruction.
    :param instruction_task: with ``instruction``, show this task's instruction instead of the running task's (a
        control: a policy that reads its instruction should then do that task, or fail).
    :raises ValueError: for an unknown mode, a paraphrase or instruction task without instructions, or a camera the
        scene lacks.
    :raises KeyError: for an ``instruction_task`` without an instruction.
    """

    def __init__(
        self,
        env: gym.Env,
        obs_mode: str,
        instruction: bool,
        source: Source,
        camera: Camera = "corner",
        image_size: int = 64,
        paraphrase: int | None = None,
        instruction_task: str | None = None,
    ) -> None:
        super().__init__(env)
        self.obs_mode, self.instruction = check_obs_mode(obs_mode), bool(instruction)
        if paraphrase is not None and not instruction:
            raise ValueError("paraphrase picks a held-out instruction: it needs instruction=True")
        if paraphrase is not None and paraphrase not in (0, 1, 2):
            raise ValueError(f"paraphrase must be 0, 1 or 2 (three held-out paraphrases per task), got {paraphrase!r}")
        if instruction_task is not None:
            if not instruction:
                raise ValueError("instruction_task picks the instruction shown: it needs instruction=True")
            instruction_of(instruction_task)  # raises KeyError for a task without an instruction
        self.source, self.paraphrase, self.instruction_task = source, paraphrase, instruction_task
        self.state_dims, self.n_tasks = source.state_dims, source.n_tasks
        self.camera, self.image_size = camera, int(image_size)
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
        for key in source.goals:
            keys[key] = env.observation_space[key]  # type: ignore[index]
        self.observation_space = spaces.Dict(keys)
        self.frame()  # fails now, with the scene's cameras, for a camera it lacks

    def frame(self) -> np.ndarray:
        """``(s, s, 3)`` uint8: the current scene from :attr:`camera`."""
        sim = self.source.sim()
        renderer = SHARED.get(self.source.task_name(), sim.model, self.image_size, self.image_size, self.camera)
        self.frames += 1
        return renderer.render(sim.data)

    def observation(self, observation: Any) -> dict[str, np.ndarray]:
        source, out = self.source, {}
        if self.obs_mode != "state":
            out["image"] = self.frame()
        if self.obs_mode == "pixels+proprio":
            out["proprio"] = source.proprio(observation)
        if self.obs_mode == "state":
            out["state"] = source.state(observation)
        if self.instruction:
            shown = self.instruction_task or source.task_name()
            out["instruction"] = tokenize(instruction_of(shown, self.paraphrase))
        elif self.n_tasks and source.task_id is not None:
            out["task_id"] = source.task_id(observation)
        for key in source.goals:
            out[key] = observation[key]
        return out

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """A goal-conditioned suite's reward (Fetch), as its env computes it (HER and SB3's checker call it)."""
        return self.env.unwrapped.compute_reward(achieved_goal, desired_goal, info)  # type: ignore[attr-defined]

    def close(self) -> None:  # the renderers are the process's (rendering.SHARED), other envs may draw with them
        super().close()


def observation_wrapper(obs_mode: str = "state", instruction: bool = False, **kwargs: Any) -> Any:
    """``None`` for today's observation (``state`` without instruction), else a function that wraps a composed
    stack in :class:`ObservationModes` with ``kwargs`` (``source``, ``camera``, ``image_size``, ``paraphrase``,
    ``instruction_task``)."""
    if check_obs_mode(obs_mode) == "state" and not instruction:
        for key in ("paraphrase", "instruction_task"):
            if kwargs.get(key) is not None:
                raise ValueError(f"{key} picks the instruction shown: it needs instruction=True")
        return None
    return lambda env: ObservationModes(env, obs_mode, instruction, **kwargs)
