"""Hyperparameter search for DVLA PPO through rl-zoo's own optimizer (``python -m rl_zoo3.train --optimize``).

Import the hook module :mod:`sb3_dvla.zoo_optimize` through ``--gym-packages`` (``sb3-dvla train --optimize``
adds it) and each Optuna trial of rl-zoo's ``ExperimentManager`` samples, with :func:`sample_dvla_params`:

- ``learning_rate`` (the actor's; log-uniform in [3e-6, 1e-4]) and ``clip_range`` (0.1, 0.2, 0.3);
- ``denoising_steps`` K (1, 2, 4) and the rollout ``temperature`` T (uniform in [0.5, 1.6]), into the
  entry's ``policy_kwargs`` (with an SFT start's architecture kept);
- the same-variation ``group_size`` G (4, 8, 16), for entries whose callbacks use ``GroupAdvantage``
  (``VariationGroups`` around the trial's envs);
- ``critic_warmup`` updates (0, 2, 5, 10): a ``CriticWarmup`` callback (none at 0).

rl-zoo runs each trial unseeded and scores it by its ``TrialEvalCallback``: the mean episode reward of
``--eval-episodes`` greedy episodes on the eval env, which with the sparse reward is the success rate. Those
episodes are drawn from the **validation** seed pool unless ``--eval-env-kwargs`` sets a ``seed_pool``
(selection on the validation pool, as :mod:`sb3_dvla.protocol` asks).

Several workers share one study through ``--storage`` and ``--study-name``: a journal file (``logs/study.log``,
the one-machine default, safe on NFS) or a database URL (``postgresql://...``; such storages get Optuna's
heartbeat here, so a trial whose worker died is failed after ``HEARTBEAT_GRACE`` seconds on any machine). On
every storage a trial is marked with its worker (host, PID); a new trial first fails the running trials of
workers of its host that no longer exist, so a killed worker leaves a failed trial and the study goes on.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable
from typing import Any

import optuna
from optuna.trial import TrialState
from rl_zoo3 import hyperparams_opt
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import get_wrapper_class

from sb3_dvla.envs import suite_of

LEARNING_RATE = (3e-6, 1e-4)
CLIP_RANGES = (0.1, 0.2, 0.3)
DENOISING_STEPS = (1, 2, 4)
TEMPERATURE = (0.5, 1.6)
GROUP_SIZES = (4, 8, 16)
CRITIC_WARMUPS = (0, 2, 5, 10)
HEARTBEAT_INTERVAL, HEARTBEAT_GRACE = 30, 120  #: seconds (database storages)
WORKER = "worker"  #: the trial user attribute naming its worker, ``"host:pid"``


def sample_dvla_params(trial: optuna.Trial, grouped: bool) -> dict[str, Any]:
    """One trial's DVLA settings (module docstring): ``model`` (PPO kwargs), ``policy_kwargs`` (merged into the
    entry's), ``group_size`` (``None`` for entries without group advantages) and ``critic_warmup``."""
    model = dict(
        learning_rate=trial.suggest_float("learning_rate", *LEARNING_RATE, log=True),
        clip_range=trial.suggest_categorical("clip_range", CLIP_RANGES),
    )
    policy_kwargs = dict(
        denoising_steps=trial.suggest_categorical("denoising_steps", DENOISING_STEPS),
        temperature=trial.suggest_float("temperature", *TEMPERATURE),
    )
    group_size = trial.suggest_categorical("group_size", GROUP_SIZES) if grouped else None
    warmup = trial.suggest_categorical("critic_warmup", CRITIC_WARMUPS)
    return dict(model=model, policy_kwargs=policy_kwargs, group_size=group_size, critic_warmup=warmup)


def _name(spec: Any) -> str:
    return next(iter(spec)) if isinstance(spec, dict) else str(spec)


def fail_dead_workers(study: optuna.Study) -> list[int]:
    """Fail the running trials whose worker (:data:`WORKER`) ran on this host and has exited; their numbers."""
    host = socket.gethostname()
    failed = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = str(trial.user_attrs.get(WORKER, ""))
        where, _, pid = worker.rpartition(":")
        if where != host or not pid.isdigit() or _alive(int(pid)):
            continue
        try:
            study.tell(trial.number, state=TrialState.FAIL)
            failed.append(trial.number)
        except (RuntimeError, ValueError):  # finished or failed meanwhile by another worker
            continue
    return failed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


_objective: Callable[[ExperimentManager, optuna.Trial], float] = ExperimentManager.objective


def objective(self: ExperimentManager, trial: optuna.Trial) -> float:
    """rl-zoo's objective with :func:`sample_dvla_params` in place of its PPO sampler (module docstring)."""
    trial.set_user_attr(WORKER, f"{socket.gethostname()}:{os.getpid()}")
    for number in fail_dead_workers(trial.study):
        print(f"sb3_dvla.tuning: trial {number}'s worker has exited: failed", flush=True)
    callbacks = list(self.specified_callbacks or [])
    grouped = any("GroupAdvantage" in _name(c) for c in callbacks)
    sampled = sample_dvla_params(trial, grouped)
    policy_kwargs = {**(self._hyperparams.get("policy_kwargs") or {}), **sampled["policy_kwargs"]}
    params = {**sampled["model"], "policy_kwargs": policy_kwargs}
    trial_callbacks = [c for c in callbacks if "CriticWarmup" not in _name(c)]
    if sampled["critic_warmup"]:
        trial_callbacks.insert(0, {"sb3_dvla.CriticWarmup": {"n_updates": sampled["critic_warmup"]}})
    saved = (self.specified_callbacks, self.vec_env_wrapper, self.eval_env_kwargs)
    sampler = hyperparams_opt.HYPERPARAMS_SAMPLER[self.algo]
    self.specified_callbacks = trial_callbacks
    if sampled["group_size"] is not None:
        groups = [{"sb3_dvla.VariationGroups": {"group_size": sampled["group_size"]}}]
        self.vec_env_wrapper = get_wrapper_class({"vec_env_wrapper": groups}, "vec_env_wrapper")
    if suite_of(self.env_name.gym_id)[0] in ("metaworld", "fetch"):  # the suites with seed pools
        self.eval_env_kwargs = {"seed_pool": "validation", **(self.eval_env_kwargs or {})}
    hyperparams_opt.HYPERPARAMS_SAMPLER[self.algo] = lambda *_args: params
    self._dvla_trial = True  # type: ignore[attr-defined]  # create_envs: this trial's training envs have groups
    try:
        return _objective(self, trial)
    finally:
        self.specified_callbacks, self.vec_env_wrapper, self.eval_env_kwargs = saved
        hyperparams_opt.HYPERPARAMS_SAMPLER[self.algo] = sampler
        self._dvla_trial = False  # type: ignore[attr-defined]


_create_envs: Callable[..., Any] = ExperimentManager.create_envs


def create_envs(self: ExperimentManager, n_envs: int, eval_env: bool = False, no_log: bool = False) -> Any:
    """rl-zoo's ``create_envs``; while optimising, only a trial's training envs get ``VariationGroups`` (a
    training device): rl-zoo's one-env set-up env (read for its spaces) and a trial's eval env (one env by default)
    would refuse groups, and groups of eval episodes would repeat variations."""
    if not self.optimize_hyperparameters or (getattr(self, "_dvla_trial", False) and not eval_env):
        return _create_envs(self, n_envs, eval_env, no_log)
    wrapper, self.vec_env_wrapper = self.vec_env_wrapper, without_groups(self.vec_env_wrapper)
    try:
        return _create_envs(self, n_envs, eval_env, no_log)
    finally:
        self.vec_env_wrapper = wrapper


def without_groups(wrapper: Callable[[Any], Any] | None) -> Callable[[Any], Any] | None:
    """rl-zoo's ``vec_env_wrapper`` (``rl_zoo3.utils.get_wrapper_class``'s ``wrap_env``, which applies its
    ``wrapper_classes`` with their ``wrapper_kwargs``) without :class:`sb3_dvla.VariationGroups`; ``None`` when
    nothing else is left.

    :raises TypeError: for a wrapper that is not rl-zoo's ``wrap_env`` (its wrappers cannot be read).
    """
    from sb3_dvla.envs.groups import VariationGroups

    if wrapper is None:
        return None
    cells = dict(zip(wrapper.__code__.co_freevars, [c.cell_contents for c in wrapper.__closure__ or ()], strict=True))
    if "wrapper_classes" not in cells or "wrapper_kwargs" not in cells:
        raise TypeError(f"cannot read the wrappers of {wrapper!r} (not rl-zoo's get_wrapper_class output)")
    kept = [(cls, kw) for cls, kw in zip(cells["wrapper_classes"], cells["wrapper_kwargs"], strict=True)
            if not (isinstance(cls, type) and issubclass(cls, VariationGroups))]  # fmt: skip
    if not kept:
        return None

    def wrap_env(env: Any) -> Any:
        for cls, kwargs in kept:
            env = cls(env, **kwargs)
        return env

    return wrap_env


def heartbeat_storage(storage: Any) -> Any:
    """A database URL as an ``RDBStorage`` with a heartbeat (a dead worker's trial fails after the grace period);
    anything else as it is."""
    if isinstance(storage, str) and "://" in storage:
        return optuna.storages.RDBStorage(storage, heartbeat_interval=HEARTBEAT_INTERVAL, grace_period=HEARTBEAT_GRACE)
    return storage


_optimization: Callable[[ExperimentManager], None] = ExperimentManager.hyperparameters_optimization


def hyperparameters_optimization(self: ExperimentManager) -> None:
    """rl-zoo's search, with database storages given a heartbeat (:func:`heartbeat_storage`); workers that start
    together on a new database retry the creation of its tables."""
    create = optuna.create_study

    def create_with_heartbeat(*args: Any, storage: Any = None, **kwargs: Any) -> optuna.Study:
        from sqlalchemy.exc import IntegrityError

        for attempt in range(3):
            try:
                return create(*args, storage=heartbeat_storage(storage), **kwargs)
            except IntegrityError:  # workers starting together race to create the tables: the loser joins
                if attempt == 2:
                    raise
                time.sleep(1.0 + attempt)
        raise AssertionError("unreachable")

    optuna.create_study = create_with_heartbeat  # type: ignore[assignment]
    try:
        _optimization(self)
    finally:
        optuna.create_study = create  # type: ignore[assignment]


def install() -> None:
    """Make rl-zoo's ``--optimize`` use :func:`objective`, :func:`create_envs` and
    :func:`hyperparameters_optimization`; the hook module :mod:`sb3_dvla.zoo_optimize` calls it."""
    ExperimentManager.objective = objective  # type: ignore[method-assign]
    ExperimentManager.create_envs = create_envs  # type: ignore[method-assign]
    ExperimentManager.hyperparameters_optimization = hyperparameters_optimization  # type: ignore[method-assign]
    print("sb3_dvla.tuning: rl-zoo's --optimize samples DVLA settings (sb3_dvla.tuning.sample_dvla_params)", flush=True)
