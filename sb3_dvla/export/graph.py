"""A ``DVLAPolicy``'s decode at one fixed ``K`` as a pure tensor function, the graph that export writes.

Shape legend: ``B`` batch, ``L = H·D`` tokens, ``V`` bins, ``K`` denoising steps, ``E`` embedding width.

For a fixed ``K`` every row reveals the same ``n_k`` positions at step ``k`` (the policy's schedule,
:func:`sb3_dvla.diffusion.schedule.reveal_counts`), so the loop unrolls into ``K`` passes of the denoiser with
constant top-``n_k`` choices: the same :func:`sb3_dvla.diffusion.sampler.denoise_step` that ``predict`` runs.
The graph maps the raw observation (what ``model.predict`` takes) to

    tokens   x_0                                    (B, L)     int64
    actions  a = low + (x_0 + 1/2) · w              (B, H, D)  float32 (computed in float64, as the tokenizer)

including SB3's observation preprocessing and the policy's features extractor (observation standardisation),
and the tokenizer's bin centres (the action un-scaling). The sampled decode takes its randomness as inputs,
``token_noise`` ``(K, B, L, V)`` and ``choice_noise`` ``(K, B, L)`` (standard Gumbel samples), so the graph is
deterministic given its inputs; drawn with torch's RNG in the order ``predict`` draws them (step by step, token
noise first) they give ``predict``'s own sample.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_dvla.diffusion.sampler import denoise_step, gumbel_like
from sb3_dvla.diffusion.schedule import reveal_counts

if TYPE_CHECKING:
    from sb3_dvla.policy import DVLAPolicy


def observation_keys(space: spaces.Space) -> list[str] | None:
    """The Dict keys of an observation space in the order the graph takes them as inputs (None for a Box)."""
    return list(space.spaces) if isinstance(space, spaces.Dict) else None


class FixedStepsDecoder(nn.Module):
    """The greedy or the sampled decode of ``policy`` at ``K = n_steps``.

    ``forward(*observation, [token_noise, choice_noise])``: the observation tensor, or one tensor per Dict key in
    :func:`observation_keys` order, then for the sampled decode the two noise tensors.
    """

    def __init__(self, policy: DVLAPolicy, n_steps: int, deterministic: bool = True) -> None:
        super().__init__()
        self.policy = policy
        self.deterministic = deterministic
        self.counts = reveal_counts(policy.tokenizer.n_tokens, n_steps, policy.schedule)
        self.keys = observation_keys(policy.observation_space)
        tokenizer = policy.tokenizer
        self.action_shape = (tokenizer.chunk_size, tokenizer.action_dim)
        self.low: th.Tensor
        self.width: th.Tensor
        self.register_buffer("low", th.as_tensor(tokenizer.low.reshape(-1), dtype=th.float64))  # (L,)
        self.register_buffer("width", th.as_tensor(tokenizer.bin_width.reshape(-1), dtype=th.float64))  # (L,)

    @property
    def n_steps(self) -> int:
        return len(self.counts)

    def noise_shapes(self, batch: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """``((K, B, L, V), (K, B, L))``: the shapes of the sampled decode's two noise inputs."""
        n_tokens, n_bins = self.policy.tokenizer.n_tokens, self.policy.tokenizer.n_bins
        return (self.n_steps, batch, n_tokens, n_bins), (self.n_steps, batch, n_tokens)

    def draw_noise(self, batch: int) -> tuple[th.Tensor, th.Tensor]:
        """Gumbel noise from torch's RNG in ``predict``'s order (step by step, the token draw's first): with the
        same seed, ``forward(obs, *draw_noise(B))`` is ``predict(obs, deterministic=False)``'s sample."""
        token_shape, choice_shape = self.noise_shapes(batch)
        token, choice = [], []
        for _ in range(self.n_steps):
            token.append(gumbel_like(th.empty(token_shape[1:])))
            choice.append(gumbel_like(th.empty(choice_shape[1:])))
        return th.stack(token), th.stack(choice)

    def forward(self, *inputs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        n_obs = 1 if self.keys is None else len(self.keys)
        obs_inputs, noise = inputs[:n_obs], inputs[n_obs:]
        obs = obs_inputs[0] if self.keys is None else dict(zip(self.keys, obs_inputs, strict=True))
        policy, denoiser = self.policy, self.policy.denoiser
        cond = policy._condition(obs)  # (B, C, E): preprocessing, features extractor, conditioning map
        batch = cond.shape[0]
        tokens = th.full((batch, denoiser.n_tokens), denoiser.mask_id, dtype=th.long, device=cond.device)
        for k, n in enumerate(self.counts):
            step_noise = None if self.deterministic else (noise[0][k], noise[1][k])
            n_rows = th.full((batch,), n, dtype=th.long, device=cond.device)
            tokens = denoise_step(
                denoiser, cond, tokens, n_rows, temperature=policy.temperature,
                choice_temperature=policy.choice_temperature, deterministic=self.deterministic,
                confidence=policy.confidence, noise=step_noise,
            ).tokens  # fmt: skip
        actions = (self.low + (tokens.to(th.float64) + 0.5) * self.width).to(th.float32)
        return tokens, actions.reshape(batch, *self.action_shape)
