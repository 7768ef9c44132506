"""Recipe pieces for the paper's PPO (App. C/D) that plug into stock SB3 PPO.

- :class:`ScaledLRAdamW`: AdamW whose parameter groups keep a fixed learning-rate *ratio*. SB3's PPO sets the same
  ``lr`` on every group before each update (``_update_learning_rate``); here group ``g`` steps with
  ``lr · lr_scale_g``, so an actor lr of 3e-5 and a value-head lr of 2e-3 stay 3e-5 / 2e-3 (and decay together
  under a schedule). ``DVLAPolicy(value_learning_rate=...)`` builds the groups.
- :class:`CriticWarmup`: a callback that freezes the actor (denoiser and features extractor) for the first
  ``n_updates`` PPO updates, so only the value head learns while the advantages are still meaningless.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback


class ScaledLRAdamW(th.optim.AdamW):
    """AdamW where each parameter group steps with ``group["lr"] * group["lr_scale"]`` (default scale 1)."""

    def step(self, closure: Callable[[], float] | None = None) -> Any:  # type: ignore[override]
        base = [group["lr"] for group in self.param_groups]
        for group in self.param_groups:
            group["lr"] = group["lr"] * group.get("lr_scale", 1.0)
        try:
            return super().step(closure)
        finally:
            for group, lr in zip(self.param_groups, base, strict=True):
                group["lr"] = lr  # what PPO set, so its logged learning_rate and next schedule step are unchanged


class CriticWarmup(BaseCallback):
    """Only the value head learns during the first ``n_updates`` PPO updates (the actor's parameters are frozen).

    :param n_updates: updates (rollout + train cycles) of warm-up; the paper uses 50 with 512 trajectories each.
    """

    def __init__(self, n_updates: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        if n_updates < 0:
            raise ValueError(f"n_updates must be >= 0, got {n_updates}")
        self.n_updates = n_updates
        self.updates_seen = 0

    def _actor_parameters(self) -> list[th.nn.Parameter]:
        policy = self.model.policy
        return [p for name, p in policy.named_parameters() if not name.startswith("value_net")]

    def _set_actor_trainable(self, trainable: bool) -> None:
        for p in self._actor_parameters():
            p.requires_grad_(trainable)

    def _on_rollout_end(self) -> None:
        # called right before PPO.train(): freeze for the first n_updates trainings, then release for good
        warming = self.updates_seen < self.n_updates
        self._set_actor_trainable(not warming)
        self.logger.record("train/critic_warmup", float(warming))
        self.updates_seen += 1

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._set_actor_trainable(True)
