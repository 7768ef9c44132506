"""``ScaledLRAdamW``: AdamW whose parameter groups keep a fixed learning-rate *ratio*.

SB3's PPO sets the same ``lr`` on every group before each update (``_update_learning_rate``); here group ``g``
steps with ``lr · lr_scale_g``, so an actor lr of 3e-5 and a value-head lr of 2e-3 stay 3e-5 / 2e-3 (and decay
together under a schedule). ``DVLAPolicy(value_learning_rate=...)`` builds the groups.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch as th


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
