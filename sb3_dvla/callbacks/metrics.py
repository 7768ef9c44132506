"""``DVLAMetrics``: the TensorBoard / CSV scalars of a DVLA PPO run, as one SB3 callback.

Shape legend: ``N`` snapshot rows (decisions), ``K`` denoising steps.

Logged (through the model's SB3 logger, so rl-zoo's ``--tensorboard-log`` and ``progress.csv`` get them):

- ``rollout/success_rate/<task>``: success over the last ``window`` finished episodes of each task
  (``info["task_name"]``, ``info["task_id"]`` or ``info["task"]``; SB3 itself logs the overall
  ``rollout/success_rate``);
  (the per-task keys go to TensorBoard and CSV, not to the console table: SB3 cuts its keys at 36 characters, and
  MT50's task names would collide there, e.g. ``button-press-topdown-v3`` / ``button-press-topdown-wall-v3``);
- ``rollout/env_steps``: simulator steps so far (``Σ info["chunk_steps"]``; one per decision for unchunked envs);
- ``rollout/dropped_episodes``: episodes ended by a lost env worker so far (``info["episode_dropped"]``,
  :class:`sb3_dvla.RayVecEnv`), once there is one;
- ``dvla/denoising_steps/<task>``: ``K`` each task decodes with, and ``dvla/denoising_steps_mean`` over the
  rollout's decisions (mixed in hybrid runs);
- after each PPO update, on (up to ``n_snapshot``) decisions of the rollout it trained on, with
  ``r = exp(log π_new(τ|s) − log π_old(τ|s))``: ``train/ratio_mean``, ``_std``, ``_min``, ``_max``,
  ``train/ratio_clip_fraction`` (``|r − 1| > ε``) and ``train/approx_kl_after_update`` (``E[(r − 1) − log r]``).
  With ``log_prob_reduction="mean"`` these read the per-token mean ratio that PPO clips, which understates how far
  a path moved by about its token count, so ``train/path_approx_kl_after_update`` adds the same estimate on the
  path's summed log-ratio ``N(τ) · log r``;
  PPO's own ``train/approx_kl`` is measured *before* each minibatch step and is exactly 0 with one epoch of
  one minibatch (the recipe), so it cannot show how far an update moved the policy; these can;
- ``train/entropy_step_<k>``: mean per-decision entropy of the tokens revealed at denoising step ``k``
  (replay's ``step_entropy``), and ``train/value_mean`` on the snapshot. SB3 logs ``train/value_loss``;
- ``train/kl_to_reference`` on the snapshot, for ``DVLAPolicy(entropy_term="reference_kl")`` (whose SB3
  ``train/entropy_loss`` is the mean KL of the minibatches, before each step).
"""

from __future__ import annotations

from collections import defaultdict, deque
from functools import partial
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import obs_as_tensor

from sb3_dvla.diffusion.distribution import n_counted
from sb3_dvla.policy import DVLAPolicy

#: the logger formats per-task keys skip: SB3's console table ("stdout", "log") cuts keys at 36 characters
PER_TASK_EXCLUDE = ("stdout", "log")


def _task_name(info: dict[str, Any]) -> str | None:
    """``info["task_name"]``, else ``task_<id>`` from ``info["task_id"]`` / ``info["task"]``, else ``None``."""
    if "task_name" in info:
        return str(info["task_name"])
    for key in ("task_id", "task"):
        if key in info:
            return f"task_{int(np.asarray(info[key]).reshape(-1)[0])}"
    return None


class DVLAMetrics(BaseCallback):
    """Per-task success, ``K`` per task, post-update ratio / KL statistics and per-step entropy.

    :param window: finished episodes per task in the success average (SB3 uses 100 overall).
    :param n_snapshot: decisions of each rollout replayed after the update for the ratio statistics.
    """

    def __init__(self, window: int = 100, n_snapshot: int = 1024, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.window = window
        self.n_snapshot = n_snapshot
        # partial, not a lambda over self: the state pickles on its own (sb3_dvla.Resumable checkpoints it)
        self.successes: dict[str, deque[float]] = defaultdict(partial(deque, maxlen=self.window))
        self.env_steps = 0
        self.dropped_episodes = 0
        self._snapshot: tuple[Any, th.Tensor, th.Tensor, th.Tensor] | None = None  # obs, codes, log π_old, K

    # ------------------------------------------------------------------ rollout side
    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            dropped = bool(info.get("episode_dropped", False))  # a lost worker's: no step was simulated
            self.dropped_episodes += dropped
            self.env_steps += int(info.get("chunk_steps", 0 if dropped else 1))
            if "episode" in info and "is_success" in info:
                task = _task_name(info)
                if task is not None:
                    self.successes[task].append(float(info["is_success"]))
        return True

    def _on_rollout_end(self) -> None:
        self.logger.record("rollout/env_steps", self.env_steps)
        if self.dropped_episodes:
            self.logger.record("rollout/dropped_episodes", self.dropped_episodes)
        for task, values in sorted(self.successes.items()):
            self.logger.record(f"rollout/success_rate/{task}", float(np.mean(values)), exclude=PER_TASK_EXCLUDE)
        policy = self.model.policy
        if not isinstance(policy, DVLAPolicy):
            return
        buffer = self.model.rollout_buffer  # type: ignore[attr-defined]
        n = buffer.buffer_size * buffer.n_envs
        rows = np.random.default_rng(self.num_timesteps).permutation(n)[: self.n_snapshot]
        flat = buffer.swap_and_flatten  # at rollout end the arrays are still (n_steps, n_envs, ...)
        obs = buffer.observations
        obs_rows = (
            {k: flat(v)[rows].copy() for k, v in obs.items()} if isinstance(obs, dict) else flat(obs)[rows].copy()
        )
        actions = th.as_tensor(flat(buffer.actions)[rows].copy())
        old_log_prob = th.as_tensor(flat(buffer.log_probs)[rows].copy()).reshape(-1)
        n_steps = policy.decode_path(actions).n_steps
        self._snapshot = (obs_rows, actions, old_log_prob, n_steps)
        self.logger.record("dvla/denoising_steps_mean", float(n_steps.float().mean()))
        spec = policy.steps.to_spec()
        if isinstance(spec, dict):
            for task, k in spec.items():
                self.logger.record(f"dvla/denoising_steps/{task}", int(k), exclude=PER_TASK_EXCLUDE)
        else:
            self.logger.record("dvla/denoising_steps/all", int(spec))  # type: ignore[arg-type]

    # ------------------------------------------------------------------ update side
    def _on_rollout_start(self) -> None:
        if self._snapshot is not None:  # the update on the previous rollout has run
            self._record_update_stats()

    def _record_update_stats(self) -> None:
        policy = self.model.policy
        assert isinstance(policy, DVLAPolicy) and self._snapshot is not None
        obs_rows, actions, old_log_prob, n_steps = self._snapshot
        self._snapshot = None
        with th.no_grad():
            out = policy.replay(obs_as_tensor(obs_rows, policy.device), actions)
            log_ratio = out.log_prob.cpu() - old_log_prob
            ratio = log_ratio.exp()
            values = policy.value_of(out.h0)
        n_steps = n_steps.to(out.step_entropy.device)
        clip = float(self.model.clip_range(self.model._current_progress_remaining))  # type: ignore[attr-defined]
        self.logger.record("train/ratio_mean", float(ratio.mean()))
        self.logger.record("train/ratio_std", float(ratio.std()) if ratio.numel() > 1 else 0.0)
        self.logger.record("train/ratio_min", float(ratio.min()))
        self.logger.record("train/ratio_max", float(ratio.max()))
        self.logger.record("train/ratio_clip_fraction", float(((ratio - 1).abs() > clip).float().mean()))
        self.logger.record("train/approx_kl_after_update", float(((ratio - 1) - log_ratio).mean()))
        if policy.log_prob_reduction != "sum":  # the ratio PPO clips is per token: also show the whole path's
            n = n_counted(policy.decode_path(actions), policy.log_prob_mode, policy.log_prob_reduction)
            path_log_ratio = log_ratio.double() * n
            path_kl = (path_log_ratio.exp() - 1) - path_log_ratio
            self.logger.record("train/path_approx_kl_after_update", float(path_kl.mean()))
        self.logger.record("train/value_mean", float(values.mean()))
        if out.kl is not None:  # entropy_term="reference_kl": the KL to the reference after the update
            self.logger.record("train/kl_to_reference", float(out.kl.mean()))
        for k in range(out.step_entropy.shape[1]):
            has_step = n_steps > k
            if policy.log_prob_mode == "final_step":
                has_step = n_steps == k + 1
            if has_step.any():
                self.logger.record(f"train/entropy_step_{k}", float(out.step_entropy[has_step, k].mean()))
