"""``MultimodalTokens``: a ``Dict`` observation (image, instruction, vectors) as conditioning tokens.

Shape legend: ``B`` batch, ``D`` token width, ``c, h, w`` an image's channels and size (channel-first: SB3
transposes channel-last images with ``VecTransposeImage``), ``L`` instruction tokens, ``N`` tokens in all.

- ``image`` (uint8, SB3's image space): a CNN's last feature map, one token per cell: ``(B, h'·w', D)``
  (:class:`SmallCNN` by default, :class:`KeypointCNN` adding spatial-softmax keypoints; any ``nn.Module``
  mapping ``(B, c, h, w)`` floats in [0, 1] to ``(B, D, h', w')`` through ``image_encoder``);
- ``instruction`` (int64 ids of :mod:`sb3_dvla.envs.instructions`): one token per word, ``(B, L, D)``
  (:class:`~sb3_dvla.encoders.words.WordTokens`: learned, or wordllama's frozen embedding);
- every other ``Box`` key (``proprio``, ``state``, ``task_id``, goals): one token each, ``Linear(dim -> D)``.

``token_shape = (N, D)``; ``forward`` returns ``(B, N·D)``, keys in sorted order. The denoiser projects each token
to its width and attends to all of them.
"""

from __future__ import annotations

from collections.abc import Callable

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_dvla.encoders.words import WordTokens


class SmallCNN(nn.Module):
    """Three convolutions in the layout of SB3's ``NatureCNN`` (8x8 stride 4, 4x4 stride 2, 3x3 stride 1),
    ``(B, c, h, w)`` -> ``(B, D, h', w')`` (64² -> 4 x 4 = 16 tokens). It replaced a 5x5 / 3x3 / 3x3 stride-2 stack
    of 36 tokens, whose SFT steps took about 1.7x as long (a quick check: batch 256, one core)."""

    def __init__(self, channels: int, token_dim: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(channels, 32, 8, stride=4), nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2), nn.ReLU(),
            nn.Conv2d(64, token_dim, 3, stride=1),
        )  # fmt: skip

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x)


def spatial_soft_argmax(scores: th.Tensor, temperature: th.Tensor | float = 1.0) -> th.Tensor:
    """``(B, P, h, w)`` score maps -> ``(B, P, 2)``: ``(x_p, y_p) = Σ_ij softmax_ij(a_pij / τ) · (u_j, v_i)``, with
    ``u`` (columns) and ``v`` (rows) evenly spaced in ``[-1, 1]``."""
    b, p, h, w = scores.shape
    weights = th.softmax(scores.flatten(2) / temperature, dim=-1).view(b, p, h, w)
    u = th.linspace(-1.0, 1.0, w, device=scores.device, dtype=scores.dtype)  # (w,)
    v = th.linspace(-1.0, 1.0, h, device=scores.device, dtype=scores.dtype)  # (h,)
    return th.stack([(weights.sum(2) * u).sum(-1), (weights.sum(3) * v).sum(-1)], dim=-1)


class KeypointCNN(nn.Module):
    """:class:`SmallCNN`'s grid tokens plus ``P`` spatial-softmax keypoints (Levine et al. 2016; the image encoder of
    robomimic and Diffusion Policy): ``(B, c, h, w)`` -> ``(B, D, 1, G + P)``, ``G`` grid cells (16 at 64²).

    The keypoint head reads the first convolution's map ``f`` (``(B, 32, h1, w1)``, 15² at 64²): a 3 x 3 convolution
    and a 1 x 1 one give ``P`` score maps ``a_p``, and keypoint ``p`` is their soft arg-max

        ``(x_p, y_p) = Σ_ij softmax_ij(a_pij / τ) · (u_j, v_i)``,  ``u, v`` evenly spaced in ``[-1, 1]``,

    with a learned temperature ``τ``; its token is ``W_p [x_p, y_p] + b_p`` (one ``2 -> D`` map per keypoint). The
    grid tokens say *what* is in each cell; a keypoint says *where*, to a fraction of a cell, which the small
    targets of reach, push and pick-place need (a puck is about 10 pixels of a 64² frame).
    """

    def __init__(self, channels: int, token_dim: int, keypoints: int = 16) -> None:
        super().__init__()
        self.grid = SmallCNN(channels, token_dim)
        self.head = nn.Sequential(nn.ReLU(), nn.Conv2d(32, 32, 3, padding=1), nn.ReLU(), nn.Conv2d(32, keypoints, 1))
        self.log_temperature = nn.Parameter(th.zeros(()))
        self.weight = nn.Parameter(th.randn(keypoints, 2, token_dim) / 2**0.5)  # (P, 2, D)
        self.bias = nn.Parameter(th.zeros(keypoints, token_dim))  # (P, D)

    def keypoints(self, first: th.Tensor) -> th.Tensor:
        """The first convolution's ``(B, 32, h1, w1)`` map -> ``(B, P, 2)`` keypoints ``(x, y)`` in ``[-1, 1]``."""
        return spatial_soft_argmax(self.head(first), self.log_temperature.exp())

    def forward(self, x: th.Tensor) -> th.Tensor:
        first = self.grid.net[0](x)  # (B, 32, h1, w1), shared by both heads
        grid = self.grid.net[1:](first).flatten(2)  # (B, D, G)
        points = th.einsum("bpk,pkd->bdp", self.keypoints(first), self.weight) + self.bias.T  # (B, D, P)
        return th.cat([grid, points], dim=2).unsqueeze(2)  # (B, D, 1, G + P)


def image_encoders(name: str | Callable[[int, int], nn.Module]) -> Callable[[int, int], nn.Module]:
    """The ``(channels, D) -> nn.Module`` of an ``image_encoder`` name (a callable is used as it is).

    :raises ValueError: for another name.
    """
    if callable(name):
        return name
    if name == "cnn":
        return SmallCNN
    if name == "cnn-keypoints":
        return KeypointCNN
    if name in ("efficientnet-lite0", "efficientnet-lite0-finetune"):
        from sb3_dvla.encoders.pretrained import EfficientNetLite0Tokens

        frozen = name == "efficientnet-lite0"
        return lambda channels, dim: EfficientNetLite0Tokens(channels, dim, frozen=frozen)
    raise ValueError(f"image_encoder must be 'cnn', 'cnn-keypoints', 'efficientnet-lite0', "
                     f"'efficientnet-lite0-finetune' or a callable, got {name!r}")  # fmt: skip


class MultimodalTokens(BaseFeaturesExtractor):
    """Conditioning tokens of a ``Dict`` observation (module docstring).

    :param observation_space: the policy's ``Dict`` space.
    :param token_dim: ``D``.
    :param image_encoder: ``"cnn"`` (:class:`SmallCNN`, the default), ``"cnn-keypoints"`` (:class:`KeypointCNN`),
        ``"efficientnet-lite0"`` (pretrained, frozen: :class:`~sb3_dvla.encoders.pretrained.EfficientNetLite0Tokens`),
        ``"efficientnet-lite0-finetune"`` (pretrained, trained), or a function ``(channels, D) -> nn.Module``.
    :param instruction_embedding: ``"learned"`` or ``"wordllama"`` (:class:`~sb3_dvla.encoders.words.WordTokens`).
    :param instruction_phrasings: the embedding also holds the training phrasings' words (SFT's instruction
        augmentation, ``SFTConfig.instruction_phrasings``).
    :raises ValueError: for a non-``Dict`` space or a key this extractor cannot read.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        token_dim: int = 64,
        image_encoder: str | Callable[[int, int], nn.Module] = "cnn",
        instruction_embedding: str = "learned",
        instruction_phrasings: bool = False,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"MultimodalTokens reads Dict observations, got {type(observation_space).__name__}")
        keys = sorted(observation_space.spaces)
        counts: dict[str, int] = {}
        modules: dict[str, nn.Module] = {}
        for key in keys:
            space = observation_space[key]
            if not isinstance(space, spaces.Box):
                raise ValueError(f"MultimodalTokens reads Box keys, got {type(space).__name__} for {key!r}")
            if is_image_space(space, check_channels=False) and len(space.shape) == 3:
                c, h, w = space.shape
                encoder = image_encoders(image_encoder)(c, token_dim)
                with th.no_grad():
                    grid = encoder(th.zeros(1, c, h, w)).shape  # (1, D, h', w')
                if grid[1] != token_dim:
                    raise ValueError(f"the image encoder of {key!r} gives {grid[1]} channels: it must give token_dim="
                                     f"{token_dim}")  # fmt: skip
                modules[key], counts[key] = encoder, grid[2] * grid[3]
            elif key == "instruction":
                modules[key] = WordTokens(token_dim, instruction_embedding, instruction_phrasings)
                counts[key] = int(space.shape[0])
            else:
                modules[key], counts[key] = nn.Linear(int(th.tensor(space.shape).prod()), token_dim), 1
        super().__init__(observation_space, features_dim=sum(counts.values()) * token_dim)
        self.keys, self.counts = keys, counts
        self.token_shape = (sum(counts.values()), token_dim)  #: ``(N, D)``: the denoiser reads N tokens of width D
        self.encoders = nn.ModuleDict(modules)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        tokens = []
        for key in self.keys:
            x, encoder = observations[key], self.encoders[key]
            if isinstance(encoder, WordTokens):
                tokens.append(encoder(x))  # (B, L, D)
            elif isinstance(encoder, nn.Linear):
                tokens.append(encoder(x.flatten(1)).unsqueeze(1))  # (B, 1, D)
            else:  # SB3's preprocessing already scaled the image to [0, 1]
                tokens.append(encoder(x).flatten(2).transpose(1, 2))  # (B, h'·w', D)
        return th.cat(tokens, dim=1).flatten(1)  # (B, N·D)
