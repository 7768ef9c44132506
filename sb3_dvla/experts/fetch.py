"""Scripted controllers for FetchReach, FetchPush and FetchPickAndPlace (gymnasium-robotics v4).

Observation layout (``obs["observation"]``): gripper position ``[0:3]``, object position ``[3:6]`` (Push and
PickAndPlace), finger widths ``[9:11]``. Actions are ``(dx, dy, dz, grip)`` in ``[-1, 1]``; one unit moves the
gripper target 5 cm, ``grip > 0`` opens. Each controller is a proportional move towards a phase-dependent target.
"""

from __future__ import annotations

from typing import Any

import numpy as np

GAIN = 10.0  # 1 / (5 cm): a full-scale action for a 5 cm error
OPEN, CLOSE = 1.0, -1.0


def _move(grip: np.ndarray, target: np.ndarray, gripper: float) -> np.ndarray:
    return np.append(np.clip(GAIN * (target - grip), -1.0, 1.0), gripper).astype(np.float32)


class FetchReachExpert:
    """Move the gripper to the goal."""

    name = "fetch-reach-p-controller"

    def reset(self) -> None:
        """Stateless."""

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        return _move(obs["observation"][:3], obs["desired_goal"], 0.0)


class FetchPickAndPlaceExpert:
    """Hover over the block, descend, close the fingers, then carry the block to the goal."""

    name = "fetch-pick-and-place-p-controller"
    HOVER = 0.08  # m above the block before descending

    def __init__(self) -> None:
        self._closing = 0

    def reset(self) -> None:
        self._closing = 0

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        o = obs["observation"]
        grip, block = o[:3], o[3:6]
        offset = block - grip
        if self._closing >= 4:  # grasped: carry
            return _move(grip, obs["desired_goal"], CLOSE)
        if np.linalg.norm(offset[:2]) > 0.01 and self._closing == 0:
            return _move(grip, block + np.array([0.0, 0.0, self.HOVER]), OPEN)
        if abs(offset[2]) > 0.01 and self._closing == 0:
            return _move(grip, block, OPEN)
        self._closing += 1  # fingers need a few steps to close
        return _move(grip, block, CLOSE)


class FetchPushExpert:
    """Go high, drop behind the block (opposite the goal), then push it through to the goal."""

    name = "fetch-push-p-controller"
    BEHIND = 0.05  # m behind the block's centre
    HOVER = 0.10  # m: high enough not to knock the block off the table on the way

    def __init__(self) -> None:
        self._pushing = False

    def reset(self) -> None:
        self._pushing = False

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        o = obs["observation"]
        grip, block, goal = o[:3], o[3:6], obs["desired_goal"]
        direction = goal[:2] - block[:2]
        direction = direction / max(float(np.linalg.norm(direction)), 1e-6)
        behind = np.array([*(block[:2] - self.BEHIND * direction), block[2]])
        if not self._pushing:
            if np.linalg.norm(grip[:2] - behind[:2]) > 0.01:
                return _move(grip, np.array([*behind[:2], block[2] + self.HOVER]), CLOSE)
            if abs(grip[2] - behind[2]) > 0.01:
                return _move(grip, behind, CLOSE)
            self._pushing = True
        # keep the gripper on the line block -> goal, a little behind the block's centre
        lateral = behind[:2] - grip[:2]
        if np.linalg.norm(lateral - np.dot(lateral, direction) * direction) > 0.02:
            self._pushing = False  # drifted off the line: go round again
        if np.linalg.norm(goal[:2] - block[:2]) < 0.015:
            return np.array([0.0, 0.0, 0.0, CLOSE], dtype=np.float32)  # there: stop, do not push it past
        # the gripper stays BEHIND the block's centre, so aiming it there puts the block on the goal
        target = np.array([*(goal[:2] - self.BEHIND * direction), block[2]])
        return _move(grip, target, CLOSE)
