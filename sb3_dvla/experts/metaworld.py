"""Meta-World's own scripted policies (``metaworld.policies.Sawyer<Task>V3Policy``) for all 50 v3 tasks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from metaworld import policies

from sb3_dvla.envs.metaworld import STATE_DIM

_IRREGULAR = {"peg-insert-side-v3": "SawyerPegInsertionSideV3Policy"}


def policy_class_name(task: str) -> str:
    """``"pick-place-v3"`` -> ``"SawyerPickPlaceV3Policy"`` (plus Meta-World's one irregular name)."""
    camel = "".join(part.capitalize() for part in task.removesuffix("-v3").split("-"))
    return _IRREGULAR.get(task, f"Sawyer{camel}V3Policy")


class MetaWorldExpert:
    """Meta-World's scripted policy of the current task.

    :param tasks: one task name, or the task list of a multi-task env whose observation ends with the one-hot
        task id (MT10 / MT50): the expert then reads the id from the observation.
    """

    def __init__(self, tasks: Sequence[str]) -> None:
        self.tasks = tuple(tasks)
        self.name = f"metaworld.policies ({self.tasks[0]}{', ...' if len(self.tasks) > 1 else ''})"
        self._policies = [getattr(policies, policy_class_name(task))() for task in self.tasks]

    stateless = True  #: Meta-World's policies read everything from the observation

    def reset(self) -> None:
        """Nothing to forget."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        task = int(np.argmax(obs[STATE_DIM:])) if len(self.tasks) > 1 else 0
        action = self._policies[task].get_action(obs[:STATE_DIM])
        return np.clip(action, -1.0, 1.0).astype(np.float32)
