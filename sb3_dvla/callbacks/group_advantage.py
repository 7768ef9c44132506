"""Same-variation group advantages (RLOO / GRPO style) for stock PPO, as a callback.

Shape legend: ``T`` = ``n_steps`` decisions per env in a rollout, ``N`` envs, ``G`` episodes per group.

With :class:`sb3_dvla.VariationGroups` on the VecEnv, the ``G`` episodes of a group start from the same task
variation. For a complete group with episode returns ``R_1 .. R_G`` (undiscounted: with the sparse 0/1 success
reward, the outcome), every decision of episode ``j`` gets the leave-one-out advantage

    A_j = R_j − (1 / (G − 1)) Σ_{m ≠ j} R_m                         (RLOO)

optionally divided by the group's standard deviation ``std(R) + eps`` (``scale="std"``, GRPO), and optionally
plus ``critic_coef`` times the critic's GAE advantage of that decision. The value head still trains on the GAE
returns: only ``rollout_buffer.advantages`` is rewritten, after SB3 computed it and before ``PPO.train()``
(``_on_rollout_end``). The actor is untouched, so the first-epoch ratio is still exactly 1.

Which decisions get a group advantage, explicitly:

- those of episodes that **ended in this rollout** and whose group is **complete** by the end of it (all ``G``
  returns known; returns of members that ended in earlier rollouts are remembered);
- every other decision (an episode still running at the rollout's end, cut by the boundary; the part of an episode
  that lay in an earlier rollout; an episode whose group is still incomplete) gets the ``fallback``: ``"zero"``
  (no policy gradient from it) or ``"critic"`` (its GAE advantage).

An episode that a lost env worker ended (``info["episode_dropped"]``, :class:`sb3_dvla.RayVecEnv`) leaves its group:
its decisions get the fallback and the group is complete with ``G − d`` returns (``d`` dropped; fewer than 2 left:
no baseline, the fallback for all).

``drop_uniform=True`` (dynamic sampling) removes groups whose ``G`` outcomes are all equal from the policy
gradient: their decisions get advantage 0 (as RLOO gives them anyway) and the others are multiplied by
``T·N / (T·N − n_dropped)``. PPO's clipped loss is positively homogeneous in the advantage
(``min(r·cA, clip(r)·cA) = c·min(r·A, clip(r)·A)`` for ``c > 0``), so this equals averaging the loss over the
kept decisions only. Use ``normalize_advantage=False`` with group advantages: PPO's per-minibatch
normalisation would subtract the minibatch mean from the zeros.

Logged each rollout: ``group/complete`` (groups completed), ``group/all_success``, ``group/all_fail`` (shares
of them), ``group/between_var`` and ``group/within_var`` (variance of the group means, mean within-group
variance), ``group/decision_share`` (share of the rollout's decisions with a group advantage), ``group/pending``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import unwrap_vec_wrapper

from sb3_dvla.envs.groups import VariationGroups

SCALES = ("none", "std")
FALLBACKS = ("zero", "critic")


def leave_one_out(returns: Sequence[float], scale: str = "none", eps: float = 1e-6) -> np.ndarray:
    """``(G,)`` advantages ``R_j − mean_{m≠j} R_m`` of one group, divided by ``std(R) + eps`` if ``scale="std"``.

    :raises ValueError: for fewer than 2 returns or an unknown ``scale``.
    """
    r = np.asarray(returns, dtype=np.float64)
    if r.size < 2:
        raise ValueError(f"a group needs at least 2 episodes for a leave-one-out baseline, got {r.size}")
    if scale not in SCALES:
        raise ValueError(f"scale must be one of {SCALES}, got {scale!r}")
    adv = r - (r.sum() - r) / (r.size - 1)
    return adv / (r.std() + eps) if scale == "std" else adv


@dataclass
class _Episode:
    """An episode being followed: its group and its decisions' buffer rows in the current rollout."""

    group: int = -1
    positions: list[int] = field(default_factory=list)
    ret: float = 0.0


class GroupAdvantage(BaseCallback):
    """Replace PPO's advantages by same-variation group advantages (see the module docstring).

    :param scale: ``"none"`` (RLOO) or ``"std"`` (GRPO: divide by the group's return std).
    :param fallback: advantage of decisions without a complete group: ``"zero"`` or ``"critic"`` (GAE).
    :param critic_coef: weight of the critic's GAE advantage added to the group advantage.
    :param drop_uniform: drop all-equal groups from the policy gradient (dynamic sampling).
    :raises ValueError: for an unknown ``scale`` / ``fallback`` or a negative ``critic_coef``.
    """

    def __init__(
        self,
        scale: str = "none",
        fallback: str = "zero",
        critic_coef: float = 0.0,
        drop_uniform: bool = False,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if scale not in SCALES:
            raise ValueError(f"scale must be one of {SCALES}, got {scale!r}")
        if fallback not in FALLBACKS:
            raise ValueError(f"fallback must be one of {FALLBACKS}, got {fallback!r}")
        if critic_coef < 0:
            raise ValueError(f"critic_coef must be >= 0, got {critic_coef}")
        self.scale, self.fallback, self.critic_coef, self.drop_uniform = scale, fallback, critic_coef, drop_uniform
        self.group_size = 0
        self.returns: dict[int, list[float]] = {}  #: group -> returns of its ended episodes (state across rollouts)
        self.dropped: dict[int, int] = {}  #: group -> its episodes a lost env worker dropped (RayVecEnv)
        self._open: list[_Episode] = []
        self._ended: list[tuple[int, int, list[int], float]] = []  # (env, group, positions, return), this rollout
        self._dropped_now: set[int] = set()  # groups that lost an episode in this rollout

    def _init_callback(self) -> None:
        groups = unwrap_vec_wrapper(self.training_env, VariationGroups)
        if groups is None:
            raise ValueError(
                "GroupAdvantage needs sb3_dvla.VariationGroups on the training VecEnv (in rl-zoo YAML: "
                "vec_env_wrapper: [{sb3_dvla.VariationGroups: {group_size: 8}}])"
            )
        assert isinstance(groups, VariationGroups)
        self.group_size = groups.group_size
        if not self._open:
            self._open = [_Episode() for _ in range(self.training_env.num_envs)]

    def on_env_reset(self) -> None:
        """The envs restarted (a resume with fresh episodes): episodes in flight and pending groups are gone."""
        self._open = [_Episode() for _ in range(self.training_env.num_envs)]
        self.returns, self.dropped = {}, {}

    def _on_rollout_start(self) -> None:
        for episode in self._open:
            episode.positions = []  # the previous rollout's rows are gone: those decisions had their fallback
        self._ended = []
        self._dropped_now = set()

    def size(self, group: int) -> int:
        """The returns group ``group`` has once complete: ``G`` less its dropped episodes."""
        return self.group_size - self.dropped.get(group, 0)

    def _on_step(self) -> bool:
        row = int(self.locals["n_steps"])  # the buffer row this step's decisions are stored in
        rewards, dones, infos = self.locals["rewards"], self.locals["dones"], self.locals["infos"]
        for i, episode in enumerate(self._open):
            if infos[i].get("episode_dropped"):  # its env was lost (RayVecEnv): out of its group, no advantage
                group = episode.group if episode.group != -1 else int(infos[i].get("variation_group", -1))
                self.dropped[group] = self.dropped.get(group, 0) + 1
                self._dropped_now.add(group)
                self._open[i] = _Episode()
                continue
            group = int(infos[i]["variation_group"])
            if episode.group not in (-1, group):
                raise RuntimeError(f"env {i}'s episode changed group mid-episode ({episode.group} -> {group})")
            episode.group = group
            episode.positions.append(row)
            episode.ret += float(rewards[i])
            if dones[i]:
                ret = float(infos[i]["episode"]["r"]) if "episode" in infos[i] else episode.ret  # Monitor: raw
                self.returns.setdefault(group, []).append(ret)
                self._ended.append((i, group, episode.positions, ret))
                self._open[i] = _Episode()
        return True

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer  # type: ignore[attr-defined]
        gae = buffer.advantages.copy()  # (T, N)
        adv = np.zeros_like(gae)
        has = np.zeros(gae.shape, dtype=bool)
        uniform = np.zeros(gae.shape, dtype=bool)
        touched = {g for _, g, _, _ in self._ended} | self._dropped_now
        complete = [g for g in touched if len(self.returns.get(g, [])) >= self.size(g)]
        for env, group, positions, ret in self._ended:
            n = self.size(group)
            returns = self.returns[group][:n]
            if len(returns) < n or n < 2:  # incomplete, or too few left for a baseline: the fallback
                continue
            values = leave_one_out(returns, self.scale)
            mine = values[returns.index(ret)]  # equal returns have equal advantages
            adv[positions, env] = mine
            has[positions, env] = True
            uniform[positions, env] = len(set(returns)) == 1
        adv = np.where(has, adv + self.critic_coef * gae, gae if self.fallback == "critic" else 0.0)
        if self.drop_uniform and uniform.any():
            adv[uniform] = 0.0
            adv *= uniform.size / max(uniform.size - int(uniform.sum()), 1)
        buffer.advantages = adv.astype(np.float32)
        self._log(complete, float(has.mean()))
        for g in complete:  # every member has ended: nothing later refers to it
            self.returns.pop(g, None)
            self.dropped.pop(g, None)

    def _log(self, complete: list[int], decision_share: float) -> None:
        self.logger.record("group/complete", len(complete))
        self.logger.record("group/decision_share", decision_share)
        self.logger.record("group/pending", len(self.returns) - len(complete))
        if not complete:
            return
        full = [g for g in complete if g not in self.dropped]
        if not full:
            return
        outcomes = np.array([self.returns[g][: self.group_size] for g in full])  # (n_groups, G)
        self.logger.record("group/all_success", float((outcomes.min(axis=1) > 0).mean()))
        self.logger.record("group/all_fail", float((outcomes.max(axis=1) <= 0).mean()))
        self.logger.record("group/between_var", float(outcomes.mean(axis=1).var()))
        self.logger.record("group/within_var", float(outcomes.var(axis=1).mean()))
