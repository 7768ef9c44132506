"""The Gaussian PPO baseline that can start from the continuous BC anchor (:mod:`sb3_dvla.bc`).

A tanh-squashed diagonal Gaussian ``ActorCriticPolicy`` whose mean network has the anchor's shape, so the anchor's
weights (and its observation statistics) can be copied in. Shape legend: ``B`` batch, ``H`` chunk length, ``D``
action dims (a chunked env's ``Box(H, D)``; a plain ``Box(D)`` is ``H = 1``).

    μ_θ(s) = Linear ∘ (Linear, ReLU)^n ∘ standardise(s)                (B, H·D)   the anchor's net
    u ~ N(μ_θ(s), diag σ²),   a = tanh(u) ∈ (−1, 1)^{H·D}              (B, H·D)
    env action = low + (high − low) · (a + 1) / 2                       (B, H, D)  SB3's ``unscale_action``
    log π(a | s) = Σ_j [ log N(u_j; μ_j, σ_j²) − log(1 − tanh² u_j) ]  SB3's ``SquashedDiagGaussianDistribution``

``predict(deterministic=True)`` returns ``low + (high − low)(tanh(μ_θ(s)) + 1)/2``, which is the anchor's own
action once :func:`load_bc_weights` has copied it in. Entropy has no closed form under the squash; SB3's PPO then
uses ``−mean log π`` for its entropy term. Use it as ``PPO("SquashedGaussianPolicy", env)`` and start from an
anchor with the :class:`~sb3_dvla.callbacks.init_from.InitFromBC` callback.
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import get_action_dim
from torch import nn

from sb3_dvla.bc import BCAgent
from sb3_dvla.normalization import ObsStandardizer
from sb3_dvla.policy import add_policy_alias


class SquashedGaussianPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` with a tanh-squashed diagonal Gaussian (see the module docstring).

    Defaults mirror the BC anchor: observations standardised by :class:`~sb3_dvla.ObsStandardizer` (identity
    statistics until an anchor's are copied in), ReLU MLPs ``pi = vf = [256, 256]``. Other arguments are SB3's.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.pop("squash_output", None)  # always squashed; SB3 saves the flag and passes it back on load
        kwargs.setdefault("net_arch", dict(pi=[256, 256], vf=[256, 256]))
        kwargs.setdefault("activation_fn", nn.ReLU)
        kwargs.setdefault("features_extractor_class", ObsStandardizer)
        if kwargs.get("use_sde"):
            raise ValueError("SquashedGaussianPolicy squashes a plain Gaussian: drop use_sde")
        super().__init__(*args, **kwargs)  # SB3 allows squash_output only with gSDE: set after the build
        self._squash_output = True

    def _build(self, lr_schedule: Any) -> None:
        self.action_dist = SquashedDiagGaussianDistribution(get_action_dim(self.action_space))
        super()._build(lr_schedule)


def _linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def load_bc_weights(policy: SquashedGaussianPolicy, agent: BCAgent) -> None:
    """Copy the anchor into ``policy``: its standardiser's statistics into the features extractor, its hidden
    layers into ``mlp_extractor.policy_net`` and its output layer into ``action_net`` (the mean, before the tanh).
    The value network and ``log_std`` keep their values.

    :raises ValueError: when the policy cannot hold the anchor (another class, spaces, layer shapes, activation),
        naming what to change.
    """
    if not isinstance(policy, SquashedGaussianPolicy):
        raise ValueError(f"a BC anchor initialises a SquashedGaussianPolicy, not {type(policy).__name__}")
    if policy.action_space.shape not in ((agent.chunk_size, agent.action_dim), (agent.action_dim,)):
        raise ValueError(
            f"the anchor predicts chunks of {agent.chunk_size} x {agent.action_dim} actions, the policy's action "
            f"space is {policy.action_space.shape}: make the env with chunk_size={agent.chunk_size}"
        )
    extractor = policy.features_extractor
    if not isinstance(extractor, ObsStandardizer) or policy.observation_space != agent.observation_space:
        raise ValueError("the policy needs features_extractor_class=ObsStandardizer on the anchor's observation space")
    *hidden, output = _linears(agent.net)
    policy_net = _linears(policy.mlp_extractor.policy_net)
    shapes = [tuple(layer.weight.shape) for layer in policy_net]
    if shapes != [tuple(layer.weight.shape) for layer in hidden] or not all(
        isinstance(m, nn.ReLU) for m in policy.mlp_extractor.policy_net if not isinstance(m, nn.Linear)
    ):
        widths = [layer.out_features for layer in hidden]
        raise ValueError(f"the anchor's hidden layers are ReLU {widths}: use net_arch=dict(pi={widths}, ...) and "
                         "activation_fn=nn.ReLU")  # fmt: skip
    action_net = policy.action_net
    assert isinstance(action_net, nn.Linear)  # SB3's DiagGaussian head: Linear(latent_pi, H·D)
    with th.no_grad():
        extractor.load_state_dict(agent.normalizer.state_dict())
        for target, source in zip([*policy_net, action_net], [*hidden, output], strict=True):
            target.weight.copy_(source.weight)
            target.bias.copy_(source.bias)


def register_gaussian_alias() -> None:
    """Make ``PPO("SquashedGaussianPolicy", env)`` resolve to :class:`SquashedGaussianPolicy`."""
    from stable_baselines3 import PPO

    add_policy_alias("SquashedGaussianPolicy", SquashedGaussianPolicy, (PPO,))
