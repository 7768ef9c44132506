"""The Gaussian PPO baseline that can start from the continuous BC anchor (:mod:`sb3_dvla.bc`).

A tanh-squashed diagonal Gaussian ``ActorCriticPolicy`` whose mean network has the anchor's shape, so the anchor's
weights (and its observation statistics) can be copied in. Shape legend: ``B`` batch, ``H`` chunk length, ``D``
action dims (a chunked env's ``Box(H, D)``; a plain ``Box(D)`` is ``H = 1``).

    m_θ(s) = Linear ∘ (Linear, ReLU)^n ∘ standardise(s)                (B, H·D)   the anchor's net
    μ_θ(s) = clip(m_θ(s), −c, c)                                        (B, H·D)   c = clip_mean (5)
    u ~ N(μ_θ(s), diag σ²),   a = tanh(u) ∈ (−1, 1)^{H·D}              (B, H·D)
    env action = low + (high − low) · (a + 1) / 2                       (B, H, D)  SB3's ``unscale_action``
    log π(a | s) = Σ_j [ log N(u_j; μ_j, σ_j²) − log(1 − tanh² u_j) ]  SB3's ``SquashedDiagGaussianDistribution``

``predict(deterministic=True)`` returns ``low + (high − low)(tanh(μ_θ(s)) + 1)/2``, which is the anchor's own
action once :func:`load_bc_weights` has copied it in (exactly where ``|m_θ| ≤ c``; beyond, within
``1 − tanh(5) ≈ 1e-4`` of the half-range).

Why the mean is clipped (as SB3's SAC does with ``clip_mean`` under gSDE): PPO replays an action from the stored
``a``, as ``u = atanh(a)``, and float32 ``tanh`` reaches 1 near ``|u| ≈ 9`` (SB3 clamps ``a`` to ``1 − ε``, so the
replayed ``|u|`` is at most about 8.3). A mean far past that (PPO drove the push-v3 policy's to 27 within 522
updates at lr 1e-5) replays every such entry at the clamp, where ``log N(u; μ, σ²)`` moves by
``(u − μ)/σ²`` per unit of ``μ``: over 100 per unit at σ = 0.37. Those samples then carry nearly all of PPO's
approx KL (1.8 per sample against 8e-4 for samples without a saturated entry, after one Adam step at lr 1e-5;
0.0012 over all with the clip on the same weights: ``benchmarks/probes/bc_saturation.py``), so
``target_kl`` cuts the updates short and the policy drifts. With ``|μ| ≤ 5`` a sample stays below ``|u| ≈ 6.5``,
where ``atanh`` recovers ``u`` closely.

Entropy has no closed form under the squash; SB3's PPO then uses ``−mean log π`` for its entropy term. Use it as
``PPO("SquashedGaussianPolicy", env)`` and start from an anchor with the
:class:`~sb3_dvla.callbacks.init_from.InitFromBC` callback.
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
    statistics until an anchor's are copied in), ReLU MLPs ``pi = vf = [256, 256]``. ``clip_mean``: the bound on
    the mean before the tanh (``None``: unbounded, as SB3's ``MlpPolicy`` with ``squash_output``). Other arguments
    are SB3's.
    """

    def __init__(self, *args: Any, clip_mean: float | None = 5.0, **kwargs: Any) -> None:
        if clip_mean is not None and clip_mean <= 0:
            raise ValueError(f"clip_mean bounds the mean before the tanh: give a number > 0 or None, not {clip_mean}")
        self.clip_mean = clip_mean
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
        if self.clip_mean is not None:  # the mean's layer, then the clip: Linear(latent_pi, H·D), Hardtanh
            self.action_net = nn.Sequential(self.action_net, nn.Hardtanh(-self.clip_mean, self.clip_mean))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "clip_mean": self.clip_mean}

    def mean_layer(self) -> nn.Linear:
        """The linear layer that outputs the mean before the clip (the anchor's output layer)."""
        layer = self.action_net[0] if isinstance(self.action_net, nn.Sequential) else self.action_net
        assert isinstance(layer, nn.Linear)  # SB3's DiagGaussian head: Linear(latent_pi, H·D)
        return layer


def _linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def load_bc_weights(policy: SquashedGaussianPolicy, agent: BCAgent) -> None:
    """Copy the anchor into ``policy``: its standardiser's statistics into the features extractor, its hidden
    layers into ``mlp_extractor.policy_net`` and its output layer into the mean's layer (``mean_layer``).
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
    action_net = policy.mean_layer()
    with th.no_grad():
        extractor.load_state_dict(agent.normalizer.state_dict())
        for target, source in zip([*policy_net, action_net], [*hidden, output], strict=True):
            target.weight.copy_(source.weight)
            target.bias.copy_(source.bias)


def register_gaussian_alias() -> None:
    """Make ``PPO("SquashedGaussianPolicy", env)`` resolve to :class:`SquashedGaussianPolicy`."""
    from stable_baselines3 import PPO

    add_policy_alias("SquashedGaussianPolicy", SquashedGaussianPolicy, (PPO,))
