"""Runs that survive a restart: :class:`Resumable` checkpoints the whole training state and resumes from it.

``Resumable(path, callbacks)`` is a ``CallbackList`` around the run's other callbacks. After every ``every``-th
PPO update (at the start of the next rollout) and when training finishes it writes ``path/checkpoint.pt``
(a run stopped early by a callback keeps the last checkpoint taken between rollouts):

- the policy and optimizer state dicts (so the learning-rate ratio, Adam moments and step counts), and which
  parameters are frozen (a critic warm-up);
- the algorithm's counters and buffers: ``num_timesteps``, ``_n_updates``, ``_episode_num``, the episode-info
  and success buffers, ``_current_progress_remaining``, the SFT start (``init_from``);
- torch's, numpy's and Python's global RNG states (policy sampling, minibatch shuffling);
- the state of every wrapped callback (its attributes, except the model, env and logger references), e.g.
  ``CriticWarmup``'s update count and ``GroupAdvantage``'s pending groups;
- with ``env_state="pickle"``: the innermost ``DummyVecEnv`` and every ``VecEnvWrapper`` above it, pickled, plus
  the last observation, so that the resumed run continues the very episodes in flight.

When ``learn()`` starts and ``path/checkpoint.pt`` exists, everything above is restored before any wrapped
callback runs, and training continues to the same ``total_timesteps``: running the same command again resumes it.
Each start of ``learn()`` appends ``{"saved_at", "started_at", "num_timesteps"}`` to ``path/starts.jsonl``: the
Unix times of the restored checkpoint's writing (0 for a fresh start, which carries nothing over) and of the start.
What an interrupted process did after ``saved_at`` was discarded and is redone, so
:func:`sb3_dvla.curves.load_resumed_episodes` drops the episodes it finished (:func:`read_starts`).
With ``env_state="pickle"`` and a ``DummyVecEnv`` of picklable envs, the resumed run is bit-identical on CPU to one
that was never interrupted (tested). MuJoCo envs pickle without their simulator state, so the default,
``env_state="reset"``, starts fresh episodes at a resume instead: the episodes in flight at the checkpoint are
dropped (their decisions up to the last update were trained on), and callbacks with per-episode state are told
(``on_env_reset()``, e.g. ``GroupAdvantage`` drops its pending groups). An EnvPool VecEnv's variation streams
(:meth:`sb3_dvla.envs.envpool_backend.EnvPoolVecEnv.variation_state`) are saved too and continued at a resume.

rl-zoo's ``-i model.zip`` is different: it keeps the weights, optimizer state and ``num_timesteps`` stored in the
zip, but calls ``learn(n)`` with ``reset_num_timesteps=True``, so the counters, the learning-rate schedule, the
callbacks (a critic warm-up runs again) and the env restart, and it trains ``n`` *more* steps.
"""

from __future__ import annotations

import importlib
import io
import json
import random
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from sb3_dvla.checkpoints import atomic_write_bytes

CHECKPOINT_FILE = "checkpoint.pt"  #: the file a checkpoint folder holds (:attr:`Resumable.file`)
ENV_STATES = ("reset", "pickle")
MODEL_ATTRS = (
    "num_timesteps",
    "_n_updates",
    "_episode_num",
    "ep_info_buffer",
    "ep_success_buffer",
    "_current_progress_remaining",
    "init_from",
    "init_sft_info",
)
EPISODE_ATTRS = ("_last_obs", "_last_episode_starts", "_last_original_obs")  # only with the env's own state
WRAPPER_REFS = {"venv", "class_attributes"}  # the wrapped env; VecEnvWrapper's static copy of its class members
CALLBACK_REFS = {"model", "training_env", "logger", "locals", "globals", "parent", "callbacks", "callback"}

CallbackSpec = BaseCallback | Mapping[str, Mapping[str, Any]]
START_LOG = "starts.jsonl"  #: in the checkpoint folder, one line per start of learn()


def read_starts(path: str | Path) -> list[tuple[float | None, float]]:
    """``(saved_at, started_at)`` of every start of a run with checkpoint folder ``path`` (empty for a run older
    than this log; ``saved_at``: 0 for a fresh start, None for a checkpoint written before checkpoints kept it)."""
    log = Path(path) / START_LOG
    lines = log.read_text().splitlines() if log.exists() else []
    return [(entry["saved_at"], entry["started_at"]) for entry in map(json.loads, lines)]


def make_callback(spec: CallbackSpec) -> BaseCallback:
    """A callback, or ``{"dotted.ClassName": {kwargs}}`` as rl-zoo YAML writes one, built."""
    if isinstance(spec, BaseCallback):
        return spec
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise ValueError(f"a callback must be a BaseCallback or {{'module.ClassName': {{kwargs}}}}, got {spec!r}")
    ((name, kwargs),) = spec.items()
    module, _, cls = name.rpartition(".")
    return getattr(importlib.import_module(module), cls)(**(kwargs or {}))


def _vec_layers(env: VecEnv) -> tuple[list[VecEnvWrapper], VecEnv]:
    """The VecEnvWrappers from the outside in, and the innermost VecEnv."""
    layers = []
    while isinstance(env, VecEnvWrapper):
        layers.append(env)
        env = env.venv
    return layers, env


def _callback_state(callback: BaseCallback) -> dict[str, Any]:
    return {k: v for k, v in vars(callback).items() if k not in CALLBACK_REFS}


class Resumable(CallbackList):
    """Checkpoint the training state to ``path`` every ``every`` updates, and resume from it (module docstring).

    :param path: checkpoint folder (``checkpoint.pt`` inside).
    :param callbacks: the run's other callbacks: instances or rl-zoo style ``{"module.Class": {kwargs}}``.
    :param every: updates between checkpoints.
    :param env_state: ``"reset"`` (fresh episodes at a resume) or ``"pickle"`` (the env's own state).
    :raises ValueError: for ``every < 1`` or an unknown ``env_state``.
    """

    def __init__(
        self,
        path: str | Path,
        callbacks: Sequence[CallbackSpec] = (),
        every: int = 1,
        env_state: str = "reset",
        verbose: int = 0,
    ) -> None:
        super().__init__([make_callback(c) for c in callbacks])
        if int(every) != every or every < 1:
            raise ValueError(f"every must be an integer >= 1, got {every!r}")
        if env_state not in ENV_STATES:
            raise ValueError(f"env_state must be one of {ENV_STATES}, got {env_state!r}")
        self.verbose = verbose
        self.path = Path(path)
        self.every, self.env_state = int(every), env_state
        self._saved_at = -1  # _n_updates of the last checkpoint
        self.resumed_from: int | None = None  #: num_timesteps restored at the start of learn(), if any

    @property
    def file(self) -> Path:
        return self.path / CHECKPOINT_FILE

    # ------------------------------------------------------------------ events
    def _on_training_start(self) -> None:
        saved_at: float | None = 0.0  # a fresh start: whatever an earlier process did is not carried over
        if self.file.exists():
            state = th.load(self.file, map_location=self.model.device, weights_only=False)
            self._restore(state)
            saved_at = state.get("saved_at")
        entry = dict(saved_at=saved_at, started_at=time.time(), num_timesteps=self.model.num_timesteps)
        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.path / START_LOG, "a") as log:
            log.write(json.dumps(entry) + "\n")
        super()._on_training_start()

    def _on_rollout_start(self) -> None:
        updates = self.model._n_updates
        if updates > self._saved_at and updates > 0 and self._updates_done() % self.every == 0:
            self.save()
        super()._on_rollout_start()

    def _on_training_end(self) -> None:
        super()._on_training_end()
        if self.model.num_timesteps >= self.model._total_timesteps:  # finished; a stopped run keeps its last one
            self.save()

    def _updates_done(self) -> int:
        """PPO updates (train() calls) so far: rollouts of ``n_steps × n_envs`` decisions."""
        return self.model.num_timesteps // (self.model.n_steps * self.model.n_envs)  # type: ignore[attr-defined]

    # ------------------------------------------------------------------ state
    def save(self) -> None:
        """Write the checkpoint now (atomically: a crash mid-write keeps the previous one)."""
        model = self.model
        state: dict[str, Any] = {
            "policy": model.policy.state_dict(),
            "optimizer": model.policy.optimizer.state_dict(),
            "trainable": [p.requires_grad for p in model.policy.parameters()],  # e.g. frozen by CriticWarmup
            "model": {k: getattr(model, k) for k in MODEL_ATTRS if hasattr(model, k)},
            "rng": (th.get_rng_state(), np.random.get_state(), random.getstate()),
            "callbacks": [],
            "env_state": self.env_state,
            "saved_at": time.time(),
        }
        for child in self.callbacks:
            try:
                state["callbacks"].append(cloudpickle.dumps(_callback_state(child)))
            except Exception as err:  # e.g. a progress bar's terminal handle
                warnings.warn(f"{type(child).__name__}'s state cannot be saved ({err}); it restarts", stacklevel=2)
                state["callbacks"].append(None)
        if self.env_state == "pickle":
            layers, inner = _vec_layers(self.training_env)
            if not isinstance(inner, DummyVecEnv):
                raise ValueError(f"env_state='pickle' needs a DummyVecEnv inside, got {type(inner).__name__}")
            state["env"] = cloudpickle.dumps(
                ([{k: v for k, v in vars(w).items() if k not in WRAPPER_REFS} for w in layers], vars(inner))
            )
            state["episodes"] = {k: getattr(model, k) for k in EPISODE_ATTRS if hasattr(model, k)}
        streams = getattr(_vec_layers(self.training_env)[1], "variation_state", None)
        if self.env_state == "reset" and streams is not None and (variations := streams()) is not None:
            state["variations"] = variations  # EnvPool (or a RayVecEnv of EnvPool shards): continue its streams
        self.path.mkdir(parents=True, exist_ok=True)
        buffer = io.BytesIO()
        th.save(state, buffer)
        atomic_write_bytes(self.file, buffer.getvalue())
        self._saved_at = model._n_updates
        if self.verbose:
            print(f"checkpoint at {model.num_timesteps} steps -> {self.file}")

    def _restore(self, state: dict[str, Any]) -> None:
        model = self.model
        if state["env_state"] != self.env_state:
            raise ValueError(f"{self.file} was saved with env_state={state['env_state']!r}, not {self.env_state!r}")
        model.policy.load_state_dict(state["policy"])
        model.policy.optimizer.load_state_dict(state["optimizer"])
        for param, trainable in zip(model.policy.parameters(), state["trainable"], strict=True):
            param.requires_grad_(trainable)
        for key, value in state["model"].items():
            setattr(model, key, value)
        model._num_timesteps_at_start = model.num_timesteps  # fps counts this session's steps
        if self.env_state == "pickle":
            wrappers, inner_state = cloudpickle.loads(state["env"])
            layers, inner = _vec_layers(self.training_env)
            for layer, saved in zip(layers, wrappers, strict=True):
                vars(layer).update(saved)
            vars(inner).update(inner_state)
            for key, value in state["episodes"].items():
                setattr(model, key, value)
        if "variations" in state:  # EnvPool's variation streams continue where they were; fresh episodes
            streams: Any = _vec_layers(self.training_env)[1]
            streams.restore_variation_state(state["variations"])
            model._last_obs = self.training_env.reset()  # type: ignore[assignment]
            model._last_episode_starts = np.ones((self.training_env.num_envs,), dtype=bool)
        if len(state["callbacks"]) != len(self.callbacks):
            raise ValueError(f"{self.file} holds {len(state['callbacks'])} callbacks' state, this run has "
                             f"{len(self.callbacks)}: resume with the same callbacks")  # fmt: skip
        for child, saved in zip(self.callbacks, state["callbacks"], strict=True):
            if saved is not None:
                vars(child).update(cloudpickle.loads(saved))
            if self.env_state == "reset" and hasattr(child, "on_env_reset"):
                child.on_env_reset()
        torch_rng, np_rng, py_rng = state["rng"]
        th.set_rng_state(torch_rng)
        np.random.set_state(np_rng)
        random.setstate(py_rng)
        self._saved_at = model._n_updates
        self.resumed_from = model.num_timesteps
        if self.verbose:
            print(f"resumed from {self.file} at {model.num_timesteps} steps")
