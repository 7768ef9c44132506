"""Random-shift image augmentation (DrQ, Kostrikov et al. 2020), an SFT option (``SFTConfig.image_shift``).

Shape legend: ``B`` batch, ``C`` channels, ``H, W`` image size, ``p`` the shift in pixels.

Each image is padded by ``p`` pixels on every side with its border values (replicate) and cropped back to
``H x W`` at an offset drawn uniformly from ``{0, ..., 2p}²``, independently per image: a shift of up to ``p``
pixels in each direction. Images are ``(B, C, H, W)`` (channel-first, as the policy sees them after SB3's
``VecTransposeImage``) or ``(B, H, W, C)`` with ``C`` in (1, 3, 4) last; their dtype is kept.
"""

from __future__ import annotations

import torch as th
import torch.nn.functional as F


def random_shift(images: th.Tensor, pad: int, generator: th.Generator | None = None) -> th.Tensor:
    """Shift each image by up to ``pad`` pixels (module docstring); ``pad = 0`` returns the input.

    :raises ValueError: for a tensor that is not a batch of images.
    """
    if pad == 0:
        return images
    if images.dim() != 4:
        raise ValueError(f"random_shift takes a (B, C, H, W) or (B, H, W, C) batch, got shape {tuple(images.shape)}")
    last = images.shape[-1] in (1, 3, 4) and images.shape[1] not in (1, 3, 4)
    x = images.permute(0, 3, 1, 2) if last else images  # (B, C, H, W)
    b, _, h, w = x.shape
    padded = F.pad(x.float(), (pad, pad, pad, pad), mode="replicate")  # (B, C, H + 2p, W + 2p)
    dy = th.randint(0, 2 * pad + 1, (b,), generator=generator, device=x.device)
    dx = th.randint(0, 2 * pad + 1, (b,), generator=generator, device=x.device)
    rows = (dy[:, None] + th.arange(h, device=x.device))[:, None, :, None].expand(-1, x.shape[1], -1, w + 2 * pad)
    cropped = padded.gather(2, rows)  # (B, C, H, W + 2p)
    cols = (dx[:, None] + th.arange(w, device=x.device))[:, None, None, :].expand(-1, x.shape[1], h, -1)
    out = cropped.gather(3, cols).to(images.dtype)  # (B, C, H, W)
    return out.permute(0, 2, 3, 1) if last else out
