"""Start RL from a saved model's policy weights: ``load_policy_weights`` and the ``InitFromModel`` callback.

The callback copies an SFT checkpoint's weights into the model being trained before its first rollout, so the
YAML's hyperparameters, optimizer, ``K`` and log-prob mode apply to SFT weights (rl-zoo's ``-i`` would keep the
checkpoint's own policy kwargs).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_dvla.normalization import refuse_double_standardisation
from sb3_dvla.policy import ARCH_KWARGS, REFERENCE_PARTS, is_reference, is_value_head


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
    own = policy.state_dict()
    saved = with_reference(dict(params["policy"]), own)

    def differing(keep: Callable[[str], bool]) -> list[str]:
        a, b = {k for k in saved if keep(k)}, {k for k in own if keep(k)}
        return sorted(a ^ b | {k for k in a & b if saved[k].shape != own[k].shape})

    mismatched = differing(lambda k: not is_value_head(k))
    action_space = data.get("action_space")
    if mismatched or (action_space is not None and action_space != policy.action_space):
        raise ValueError(
            f"{path} does not fit this policy (different tensors: {mismatched[:6]}; action space "
            f"{action_space} vs {policy.action_space}). Its policy_kwargs were {data.get('policy_kwargs')}: "
            f"use the same architecture ({', '.join(ARCH_KWARGS)}) and the same env/chunk size"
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


def with_reference(saved: dict[str, th.Tensor], own: Mapping[str, th.Tensor]) -> dict[str, th.Tensor]:
    """``saved`` with the ``reference.*`` tensors that a policy with state ``own`` expects
    (``DVLAPolicy(entropy_term="reference_kl")``): the zip's own reference when it has one, else its actor
    (``features_extractor.*`` and ``denoiser.*``), so KL is measured to the loaded model; none for a policy
    without a reference."""
    kept = {k: v for k, v in saved.items() if not is_reference(k)}
    if not any(is_reference(k) for k in own):
        return kept
    if any(is_reference(k) for k in saved):
        return saved
    actor = tuple(f"{part}." for part in REFERENCE_PARTS)
    return kept | {f"reference.{k}": v for k, v in kept.items() if k.startswith(actor)}


def load_reference_weights(policy: BasePolicy, path: str | Path) -> None:
    """Copy the actor of the SB3 zip ``path`` (its own ``reference.*`` when it has one) into the frozen reference
    of ``policy`` (``DVLAPolicy(entropy_term="reference_kl")``), e.g. to measure KL to the SFT model while training
    continues from a later one.

    :raises ValueError: if ``policy`` has no reference or the zip's actor does not fit it.
    """
    reference = getattr(policy, "reference", None)
    if reference is None:
        raise ValueError("this policy has no reference to load: build it with entropy_term='reference_kl'")
    if not Path(path).is_file():
        raise FileNotFoundError(f"no model zip at {path}")
    _, params, _ = load_from_zip_file(path, device=policy.device)
    saved = with_reference(dict(params["policy"]), policy.state_dict())  # the zip's reference, or its actor
    state = {k.split(".", 1)[1]: v for k, v in saved.items() if is_reference(k)}
    try:
        reference.load_state_dict(state)
    except RuntimeError as error:
        raise ValueError(f"the actor of {path} does not fit this policy's reference: {error}") from error


class _StartFrom(BaseCallback):
    """Copy weights from ``path`` into the model at the start of its first ``learn()`` (:meth:`_copy`), refusing a
    double observation standardisation; a later ``learn()`` (``model.init_from == path``) continues instead."""

    def __init__(self, path: str, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.path = str(path)

    def _copy(self) -> None:
        raise NotImplementedError

    def _on_training_start(self) -> None:
        refuse_double_standardisation(self.model)
        if getattr(self.model, "init_from", None) == self.path:
            return  # a second learn() call continues from where the first stopped
        self._copy()
        self.model.init_from = self.path  # type: ignore[attr-defined]
        if self.verbose:
            print(f"policy initialised from {self.path}")

    def _on_step(self) -> bool:
        return True


class InitFromModel(_StartFrom):
    """Start training from the policy weights of a saved model (e.g. ``sb3-dvla sft`` output).

    The weights are copied at the start of ``learn()``, after checking that the training env shows what the SFT
    model saw (observation mode, instruction, camera, image size: :func:`~sb3_dvla.data.views.check_same_view`;
    two cameras give the same observation space, so only this check tells them apart; envs in a ``DummyVecEnv``);
    everything else (optimizer, learning rates, ``K``,
    log-prob mode) comes from the model being trained. The path and the checkpoint's ``sft_info`` are kept on the
    model as ``init_from`` / ``init_sft_info`` and so saved with it.

    :param path: the model zip.
    :param reference: for ``DVLAPolicy(entropy_term="reference_kl")``: the zip whose actor becomes the KL
        reference (:func:`load_reference_weights`; default: the reference :func:`load_policy_weights` sets, i.e.
        ``path``'s own reference or its actor).
    """

    def __init__(self, path: str, reference: str | None = None, verbose: int = 0) -> None:
        super().__init__(path, verbose)
        self.reference = None if reference is None else str(reference)

    def _copy(self) -> None:
        data = load_policy_weights(self.model.policy, self.path)
        info = data.get("sft_info") or {}
        if info.get("env_kwargs") is not None and info.get("env_id") and self.training_env is not None:
            from sb3_dvla.data.views import check_same_view, vec_env_view

            seen = vec_env_view(self.training_env)
            if seen is not None:  # envs in other processes go unchecked (vec_env_view)
                check_same_view(info["env_kwargs"], info["env_id"], seen, self.path)
        if self.reference is not None:
            load_reference_weights(self.model.policy, self.reference)
        self.model.init_sft_info = data.get("sft_info")  # type: ignore[attr-defined]


class InitFromBC(_StartFrom):
    """Start a :class:`~sb3_dvla.gaussian.SquashedGaussianPolicy` from a continuous BC anchor (``sb3-dvla bc``).

    At the start of ``learn()`` the anchor's standardiser statistics, hidden layers and output layer are copied
    in (:func:`~sb3_dvla.gaussian.load_bc_weights`), so the deterministic policy is the anchor; the value network,
    ``log_std`` and the optimizer are the model's own. The path is kept on the model as ``init_from``.

    :param path: the anchor's torch file (:func:`sb3_dvla.bc.train_bc`).
    """

    def _copy(self) -> None:
        from sb3_dvla.bc import load_bc
        from sb3_dvla.gaussian import load_bc_weights

        load_bc_weights(self.model.policy, load_bc(self.path))  # type: ignore[arg-type]
