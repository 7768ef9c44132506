"""The expert interface."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class Expert(Protocol):
    """A scripted controller for one inner step at a time."""

    name: str

    def reset(self) -> None:
        """Forget episode state (call at every env reset)."""

    def act(self, obs: Any) -> np.ndarray:
        """One inner action in the env's action bounds."""
        ...
