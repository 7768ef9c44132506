"""``CriticWarmup``: only the value head learns during the first ``n_updates`` PPO updates.

The actor (denoiser and features extractor) is frozen while the advantages still come from an untrained critic.
"""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback

from sb3_dvla.policy import DVLAPolicy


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

    def _set_actor_trainable(self, trainable: bool) -> None:
        policy = self.model.policy
        assert isinstance(policy, DVLAPolicy), "CriticWarmup needs a DVLAPolicy model"
        for p in policy.actor_parameters():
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
