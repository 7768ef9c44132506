"""Recipe pieces for the paper's PPO (App. C/D) that plug into stock SB3 PPO.

- :class:`ScaledLRAdamW`: AdamW whose parameter groups keep a fixed learning-rate *ratio*. SB3's PPO sets the same
  ``lr`` on every group before each update (``_update_learning_rate``); here group ``g`` steps with
  ``lr · lr_scale_g``, so an actor lr of 3e-5 and a value-head lr of 2e-3 stay 3e-5 / 2e-3 (and decay together
  under a schedule). ``DVLAPolicy(value_learning_rate=...)`` builds the groups.
- :class:`InitFromModel`: a callback that copies the policy weights of a saved model (an SFT checkpoint) into
  the model being trained before its first rollout, so the YAML's hyperparameters, optimizer, ``K`` and
  log-prob mode apply to SFT weights (rl-zoo's ``-i`` would keep the checkpoint's own policy kwargs).
- :class:`CriticWarmup`: a callback that freezes the actor (denoiser and features extractor) for the first
  ``n_updates`` PPO updates, so only the value head learns while the advantages are still meaningless.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_dvla.policy import is_value_head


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

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Load moments and hyperparameters, but keep this optimizer's ``lr_scale`` per group.

        The scale is a property of the policy that built the optimizer (``value_learning_rate / learning_rate``),
        not training state: a zip saved under another learning rate (e.g. an SFT checkpoint continued with
        rl-zoo's ``-i``) must not bring its own ratio back.
        """
        scales = [group.get("lr_scale", 1.0) for group in self.param_groups]
        super().load_state_dict(state_dict)  # raises if the group structure differs
        for group, scale in zip(self.param_groups, scales, strict=True):
            group["lr_scale"] = scale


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
        return [p for name, p in policy.named_parameters() if not is_value_head(name)]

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


def load_policy_weights(policy: BasePolicy, path: str | Path) -> dict[str, Any]:
    """Copy the policy parameters stored in the SB3 zip ``path`` into ``policy`` (in place, optimizer untouched).

    Every actor tensor (all but ``value_net.*``) must match. The value head is copied when its tensors match too;
    otherwise (e.g. an MLP ``value_net_arch`` over an SFT zip's linear head, which SFT never trains) ``policy``
    keeps its own freshly initialised head and a warning says so.

    :return: the zip's saved attributes (``policy_kwargs``, ``sft_info``, ...).
    :raises FileNotFoundError: if there is no such zip.
    :raises ValueError: if the actor architectures or action spaces differ, naming the zip's ``policy_kwargs``.
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"no model zip at {path}: train one with `sb3-dvla sft --data ... --out {path}`")
    data, params, _ = load_from_zip_file(path, device=policy.device)
    assert data is not None
    saved: dict[str, th.Tensor] = dict(params["policy"])
    own = policy.state_dict()

    def differing(keep: Callable[[str], bool]) -> list[str]:
        a, b = {k for k in saved if keep(k)}, {k for k in own if keep(k)}
        return sorted(a ^ b | {k for k in a & b if saved[k].shape != own[k].shape})

    mismatched = differing(lambda k: not is_value_head(k))
    action_space = data.get("action_space")
    if mismatched or (action_space is not None and action_space != policy.action_space):
        raise ValueError(
            f"{path} does not fit this policy (different tensors: {mismatched[:6]}; action space "
            f"{action_space} vs {policy.action_space}). Its policy_kwargs were {data.get('policy_kwargs')}: "
            "use the same architecture (n_bins, embed_dim, n_layers, n_heads, n_cond_tokens, token_grouping) and "
            "the same env/chunk size"
        )
    if differing(is_value_head):
        warnings.warn(
            f"{path} has another value head ({data.get('policy_kwargs', {}).get('value_net_arch', ())!r}): copied "
            "the actor only, the value head keeps its fresh initialisation",
            stacklevel=2,
        )
        saved = {k: own[k] if is_value_head(k) else saved[k] for k in own}  # actor keys match: checked above
    policy.load_state_dict(saved)
    return data


class InitFromModel(BaseCallback):
    """Start training from the policy weights of a saved model (e.g. ``sb3-dvla sft`` output).

    The weights are copied at the start of ``learn()``; everything else (optimizer, learning rates, ``K``,
    log-prob mode) comes from the model being trained. The path and the checkpoint's ``sft_info`` are kept on the
    model as ``init_from`` / ``init_sft_info`` and so saved with it.

    :param path: the model zip.
    """

    def __init__(self, path: str, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.path = str(path)

    def _on_training_start(self) -> None:
        from sb3_dvla.normalization import ObsStandardizer

        normalize = self.model.get_vec_normalize_env()
        extractor = getattr(self.model.policy, "features_extractor", None)
        if normalize is not None and normalize.norm_obs and isinstance(extractor, ObsStandardizer):
            raise ValueError(
                "the policy standardises observations itself (normalize_observations / ObsStandardizer) and the env "
                "is wrapped in VecNormalize(norm_obs=True): they would be standardised twice. Use norm_obs=False"
            )
        if getattr(self.model, "init_from", None) == self.path:
            return  # a second learn() call continues from where the first stopped
        data = load_policy_weights(self.model.policy, self.path)
        self.model.init_from = self.path  # type: ignore[attr-defined]
        self.model.init_sft_info = data.get("sft_info")  # type: ignore[attr-defined]
        if self.verbose:
            print(f"policy initialised from {self.path}")

    def _on_step(self) -> bool:
        return True
