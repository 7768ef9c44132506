"""gymnasium-robotics' robot observation without its per-joint Python, the same arrays to the bit (:func:`install`).

Every Fetch step's observation calls ``mujoco_utils.robot_get_obs(model, data, joint_names)``, which stacks
``qpos[a_j : a_j + w_j]`` and ``qvel[b_j : b_j + v_j]`` over the joints ``j`` whose name starts with ``"robot"``
(15 on Fetch), looking each joint's id, type and address up again on every call (``mj_name2id`` and fresh
views of ``jnt_type`` / ``jnt_qposadr`` / ``jnt_dofadr`` per joint). That took about a quarter of a Fetch step
(FetchPickAndPlace-v4: 1.29 → 0.99 ms per step without it, idle cores, ``benchmarks/fetch_step.py``).
:func:`robot_get_obs` looks the joints up once per ``(model, joint_names)`` and then gathers the same numbers with
one fancy index per array:

``robot_qpos = squeeze(qpos[I].reshape(n, w))``, ``I = concat_j [a_j, a_j + w_j)``, and likewise for ``qvel``,

with the original's widths (qpos: free 7, ball 4, hinge / slide 1; qvel: free 6, ball 4, hinge / slide 1 — the
ball's 4 is the original's, kept so the arrays stay the same). Gathering copies the same float64 values the
original's slices copy, and ``np.array`` of ``n`` equal-width slices is that ``(n, w)`` array, so the result is
the same shape, dtype and bytes (``tests/test_fetch_fast.py``). Joint lists the original would reject (an unknown
name: its assertion; unequal widths: ``np.array`` of a ragged list) or that select no joint go to the original,
with its result or its error.
"""

from __future__ import annotations

import sys
import weakref
from collections.abc import Sequence
from typing import Any, NamedTuple

import mujoco
import numpy as np
from gymnasium_robotics.utils import mujoco_utils

_ORIGINAL = getattr(mujoco_utils.robot_get_obs, "__wrapped__", mujoco_utils.robot_get_obs)
_NAME, _JOINT = "robot_get_obs", mujoco.mjtObj.mjOBJ_JOINT
_QPOS_WIDTH = {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4}  # hinge / slide: 1
_QVEL_WIDTH = {int(mujoco.mjtJoint.mjJNT_FREE): 6, int(mujoco.mjtJoint.mjJNT_BALL): 4}


class Gather(NamedTuple):
    """Where one array's numbers lie: ``addresses`` (``n · width`` of them, joint-major) and the shape ``(n,
    width)`` that ``np.array`` of the original's slices has."""

    addresses: np.ndarray
    shape: tuple[int, int]


def gather(addresses: Sequence[int], widths: Sequence[int]) -> Gather | None:
    """:class:`Gather` for slices ``[a, a + w)``; ``None`` when the widths differ (``np.array`` of the original's
    slices would be ragged) or there are none."""
    if not addresses or len(set(widths)) != 1:
        return None
    joined = np.concatenate([np.arange(a, a + w) for a, w in zip(addresses, widths, strict=True)])
    return Gather(joined, (len(addresses), widths[0]))


def layout(model: Any, joint_names: Sequence[str]) -> tuple[Gather, Gather] | None:
    """The qpos and qvel :class:`Gather` of the ``"robot"`` joints among ``joint_names`` in ``model``, or
    ``None`` where :func:`robot_get_obs` hands the call to the original."""
    ids = [mujoco.mj_name2id(model, _JOINT, n) for n in joint_names if n.startswith("robot")]
    if -1 in ids:
        return None
    types = [int(model.jnt_type[i]) for i in ids]
    qpos = gather([int(model.jnt_qposadr[i]) for i in ids], [_QPOS_WIDTH.get(t, 1) for t in types])
    qvel = gather([int(model.jnt_dofadr[i]) for i in ids], [_QVEL_WIDTH.get(t, 1) for t in types])
    return None if qpos is None or qvel is None else (qpos, qvel)


#: model -> {joint names: layout}; weak, so a closed env's model is not kept alive
_LAYOUTS: weakref.WeakKeyDictionary[Any, dict[tuple[str, ...], tuple[Gather, Gather] | None]]
_LAYOUTS = weakref.WeakKeyDictionary()


def robot_get_obs(model: Any, data: Any, joint_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """``mujoco_utils.robot_get_obs``: ``(robot qpos, robot qvel)``, from a layout looked up once per
    ``(model, joint_names)`` (module docstring); what the layout cannot serve goes to the original."""
    if data.qpos is None or not joint_names:
        return _ORIGINAL(model, data, joint_names)
    key = tuple(joint_names)
    per_model = _LAYOUTS.setdefault(model, {})
    if key not in per_model:
        per_model[key] = layout(model, key)
    found = per_model[key]
    if found is None:
        return _ORIGINAL(model, data, joint_names)
    qpos, qvel = found  # (n · w,) gathered -> (n, w) -> squeezed, as np.squeeze(np.array(slices))
    return (
        np.squeeze(data.qpos[qpos.addresses].reshape(qpos.shape)),
        np.squeeze(data.qvel[qvel.addresses].reshape(qvel.shape)),
    )


robot_get_obs.__wrapped__ = _ORIGINAL  # type: ignore[attr-defined]


def install() -> list[str]:
    """Bind :func:`robot_get_obs` in every loaded ``gymnasium_robotics`` module that holds the original
    (``mujoco_utils`` itself, which every robot env calls through ``self._utils``; modules that imported it by
    name); idempotent; returns the names of the modules changed."""
    names = []
    for name, module in list(sys.modules.items()):
        if name.startswith("gymnasium_robotics") and getattr(module, _NAME, None) is _ORIGINAL:
            setattr(module, _NAME, robot_get_obs)
            names.append(name)
    return sorted(names)
