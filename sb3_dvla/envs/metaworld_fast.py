"""Meta-World's per-step Python without its overhead, the same results to the bit (:func:`bind`, on every raw env).

A Meta-World v3 step spends much of its time outside MuJoCo, in Python and in numpy calls on arrays of three or
four numbers. Four of those are replaced, each by code that computes the same value with the same floating-point
operations in the same order (or, where that is not certain, hands the input back to the original):

- :func:`touching_object`: the gripper-object contact test, vectorised over MuJoCo's contact arrays;
- :class:`DirectRotation` (:func:`install`): the object quaternion of ``Rotation.from_matrix(M).as_quat()``;
- :func:`combined_observation`: ``_get_curr_obs_combined_no_goal`` (hand, gripper opening, objects' poses),
  without ``np.split`` / ``np.hstack`` on arrays of one object;
- :func:`tolerance` (:func:`install`): the reward shaping's ``reward_utils.tolerance`` on one number, without
  ``np.where`` / ``np.logical_and`` on 0-d arrays (Meta-World calls it two to six times per step).

``tests/test_metaworld_fast.py`` checks each against the original (on every branch, and along expert episodes of
the MT10 tasks); ``benchmarks/env_step.py`` times them.

**The quaternion.** Every Meta-World v3 task that reports an object orientation computes it once per step as
``Rotation.from_matrix(xmat.reshape(3, 3)).as_quat()`` (``scipy.spatial.transform``), whose general path (array
API dispatch, a determinant, a Gramian check, arrays of one) costs far more than the arithmetic.
:class:`DirectRotation` stands in for ``Rotation`` in those modules:

- for a 3 × 3 matrix ``M`` that scipy would not orthogonalise (its own test: ``isclose(M Mᵀ, I, atol=1e-12)``
  with ``M Mᵀ`` computed as scipy does) and that is right-handed, it returns scipy's quaternion computed with
  scipy's own arithmetic in the same order (F. L. Markley, "Unit quaternion from rotation matrix", 2008): with
  ``d = (M₀₀, M₁₁, M₂₂, M₀₀ + M₁₁ + M₂₂)`` and ``c = argmax d`` (the first maximum),

  - ``c < 3``, ``(i, j, k) = (c, c+1, c+2) mod 3``: ``q_i = 1 − d₃ + 2 M_ii``, ``q_j = M_ji + M_ij``,
    ``q_k = M_ki + M_ik``, ``q_w = M_kj − M_jk``;
  - ``c = 3``: ``q = (M₂₁ − M₁₂, M₀₂ − M₂₀, M₁₀ − M₀₁, 1 + d₃)``;

  then ``q / sqrt(((q_x² + q_y²) + q_z²) + q_w²)``, as ``(x, y, z, w)``;
- anything else (a matrix scipy orthogonalises by SVD, a left-handed or degenerate one, another shape) goes to
  scipy itself, with its result or its error.
"""

from __future__ import annotations

import inspect
import math
import sys
import types
from typing import Any

import numpy as np
from metaworld.utils import reward_utils
from scipy.spatial.transform import Rotation

_EYE = np.eye(3)
_TOLERANCE = 1e-12 + 1e-5 * _EYE  # np.isclose(x, I, rtol=1e-5, atol=1e-12): |x - I| <= atol + rtol |I|


def touching_object(env: Any, object_geom_id: int) -> bool:
    """Meta-World's ``SawyerXYZEnv.touching_object``, with its contact scan vectorised (bound by :func:`bind`).

    With ``F_p = Σ_{c : p ∈ geoms(c), o ∈ geoms(c)} efc_force[efc_address_c]`` over the active contacts ``c``, for
    each gripper pad ``p`` and the object geom ``o``: touching ``= F_left > 0 and F_right > 0``. The original
    builds a Python ``MjContact`` for every contact, twice per step, which cost a third of a push-v3 step; here
    the pairs are selected on the contact arrays, and the forces are summed in the same order from the same
    start, so the result is the same bool bit for bit (``tests/test_metaworld_fast.py``).
    """
    pads = env.__dict__.get("_sb3_dvla_pad_ids")
    if pads is None:
        pads = env._sb3_dvla_pad_ids = (env.data.geom("leftpad_geom").id, env.data.geom("rightpad_geom").id)
    contact = env.data.contact
    g1, g2 = contact.geom1, contact.geom2  # (n_contacts,)
    with_object = (g1 == object_geom_id) | (g2 == object_geom_id)
    left, right = (
        sum(env.data.efc_force[a] for a in contact.efc_address[((g1 == pad) | (g2 == pad)) & with_object])
        for pad in pads
    )
    return bool(left > 0 and right > 0)


def direct_quaternion(matrix: Any) -> np.ndarray | None:
    """scipy's ``Rotation.from_matrix(matrix).as_quat()`` for a right-handed 3 × 3 matrix that scipy would not
    orthogonalise (module docstring), else None (left to scipy)."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (3, 3):
        return None
    stacked = m[np.newaxis]  # (1, 3, 3): the Gramian exactly as scipy computes it
    gramian = (stacked @ np.transpose(stacked, (0, 2, 1)))[0]
    if not (np.abs(gramian - _EYE) <= _TOLERANCE).all():  # also False for nan
        return None
    rows = m.tolist()
    (a, b, c), (d, e, f), (g, h, i) = rows
    if a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) <= 0:  # orthogonal: det = ±1
        return None
    decision = (a, e, i, a + e + i)
    choice = 0
    for n in (1, 2, 3):
        if decision[n] > decision[choice]:
            choice = n
    if choice != 3:
        q = [0.0] * 4
        j, k = (choice + 1) % 3, (choice + 2) % 3
        q[choice] = 1 - decision[3] + 2 * rows[choice][choice]
        q[j] = rows[j][choice] + rows[choice][j]
        q[k] = rows[k][choice] + rows[choice][k]
        q[3] = rows[k][j] - rows[j][k]
    else:
        q = [h - f, c - g, d - b, 1 + decision[3]]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return np.array([q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm])


class _Quaternion:
    """What ``DirectRotation.from_matrix`` returns on its direct path: only ``as_quat()``, as Meta-World uses it."""

    __slots__ = ("_quat",)

    def __init__(self, quat: np.ndarray) -> None:
        self._quat = quat

    def as_quat(self) -> np.ndarray:
        return self._quat.copy()


class DirectRotation:
    """``scipy.spatial.transform.Rotation`` as Meta-World's task modules use it: ``from_matrix(M).as_quat()``."""

    @staticmethod
    def from_matrix(matrix: Any) -> Any:
        quat = direct_quaternion(matrix)
        return Rotation.from_matrix(matrix) if quat is None else _Quaternion(quat)


#: Meta-World's ``reward_utils.tolerance`` (unwrapped: :func:`tolerance` names it as ``__wrapped__``, so that a
#: reload of this module after :func:`install` still finds the original).
meta_world_tolerance = inspect.unwrap(reward_utils.tolerance)
_SIGMOID_SCALES: dict[tuple[str, float], Any] = {}
_NUMBER = (int, float, np.float64)


def tolerance(
    x: Any,
    bounds: tuple[float, float] = (0.0, 0.0),
    margin: Any = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = 0.1,
) -> Any:
    """Meta-World's (dm_control's) ``reward_utils.tolerance`` for one float ``x`` and the two sigmoids its tasks
    use, with the original's operations on the same float64 values; anything else goes to the original.

    ``1`` if ``lower ≤ x ≤ upper``; else ``0`` if ``margin = 0``; else ``s(d)`` with ``d = (lower − x) / margin``
    below the bounds and ``(x − upper) / margin`` above them, where ``s(d) = 1 / ((d·c)² + 1)``,
    ``c = √(1/v − 1)`` (``long_tail``) or ``s(d) = exp(−½ (d·c)²)``, ``c = √(−2 ln v)`` (``gaussian``), ``v`` =
    ``value_at_margin`` (so ``s(1) = v``). ``c`` is computed once per ``(sigmoid, v)`` by the original's numpy
    expression, and ``d·c`` is a numpy float64, so the square, the exponential and the division are numpy's, as in
    the original (``tests/test_metaworld_fast.py`` compares the bits). Invalid bounds, margins or ``v`` go to the
    original, which raises its error.
    """
    lower, upper = bounds
    if (
        type(x) not in (float, np.float64)
        or type(margin) not in _NUMBER
        or type(lower) not in _NUMBER
        or type(upper) not in _NUMBER
        or sigmoid not in ("long_tail", "gaussian")
        or lower > upper
        or margin < 0
        or not 0 < value_at_margin < 1
    ):
        return meta_world_tolerance(x, bounds, margin, sigmoid, value_at_margin)  # type: ignore[arg-type]
    if lower <= x <= upper:
        return 1.0
    if margin == 0:
        return 0.0
    scale = _SIGMOID_SCALES.get((sigmoid, value_at_margin))
    if scale is None:
        v = value_at_margin
        scale = np.sqrt(1 / v - 1) if sigmoid == "long_tail" else np.sqrt(-2 * np.log(v))
        _SIGMOID_SCALES[sigmoid, value_at_margin] = scale
    scaled = (lower - x if x < lower else x - upper) / margin * scale  # (d · c): a numpy float64
    return float(1 / (scaled**2 + 1) if sigmoid == "long_tail" else np.exp(-0.5 * scaled**2))


tolerance.__wrapped__ = meta_world_tolerance  # type: ignore[attr-defined]

#: attribute name in Meta-World's modules → (the original objects it may hold, the replacement)
_REPLACEMENTS: dict[str, tuple[tuple[Any, ...], Any]] = {
    "Rotation": ((Rotation, DirectRotation), DirectRotation),
    "tolerance": ((meta_world_tolerance, tolerance), tolerance),
}


def install() -> list[str]:
    """Bind :class:`DirectRotation` as ``Rotation`` and :func:`tolerance` as ``tolerance`` in every loaded
    ``metaworld`` module that holds scipy's / Meta-World's (``reward_utils`` itself, so every
    ``reward_utils.tolerance(...)`` call; idempotent); returns the names of the modules changed."""
    names = []
    for name, module in list(sys.modules.items()):
        if not name.startswith("metaworld"):
            continue
        for attribute, (originals, replacement) in _REPLACEMENTS.items():
            if any(getattr(module, attribute, None) is original for original in originals):
                setattr(module, attribute, replacement)
                names.append(name)
    return sorted(set(names))


def combined_observation(env: Any) -> np.ndarray:
    """Meta-World's ``SawyerXYZEnv._get_curr_obs_combined_no_goal`` (bound by :func:`bind`): the 18 numbers
    ``[hand xyz (3), clip(|right claw − left claw| / 0.1, 0, 1) (1), objects' (xyz, quat) zero-padded (14)]``.

    The hand position, the claw distance (the same ``np.linalg.norm`` and ``np.clip``) and the objects' poses are
    the original's values; they are copied into one array instead of split per object and stacked twice. Object
    lists that the original could not pair (not 3 and 4 numbers per object) go to the original, with its error.
    """
    obj_pos, obj_quat = env._get_pos_objects(), env._get_quat_objects()
    n = len(obj_pos) // 3
    if len(obj_pos) != 3 * n or len(obj_quat) != 4 * n or 7 * n > env._obs_obj_max_len:
        return type(env)._get_curr_obs_combined_no_goal(env)
    right, left = env.data.body("rightclaw"), env.data.body("leftclaw")
    out = np.zeros(4 + env._obs_obj_max_len)
    out[:3] = env.get_endeff_pos()
    out[3] = np.clip(np.linalg.norm(right.xpos - left.xpos) / 0.1, 0.0, 1.0)
    for o in range(n):  # [4 + 7o, 7 + 7o): position; [7 + 7o, 11 + 7o): quaternion
        out[4 + 7 * o : 7 + 7 * o] = obj_pos[3 * o : 3 * o + 3]
        out[7 + 7 * o : 11 + 7 * o] = obj_quat[4 * o : 4 * o + 4]
    return out


#: the env methods :func:`bind` replaces, and their replacements
BOUND: dict[str, Any] = {"touching_object": touching_object, "_get_curr_obs_combined_no_goal": combined_observation}


def bind(env: Any) -> None:
    """Bind :func:`touching_object` and :func:`combined_observation` to a raw Meta-World env (:data:`BOUND`) and
    :func:`install` :class:`DirectRotation` and :func:`tolerance`.

    The bound methods reference ``env`` from its own ``__dict__``: a cycle, which only Python's cyclic collector
    would free (with the MuJoCo scene, about 21 MB). :func:`unbind` breaks it when the env closes."""
    for name, function in BOUND.items():
        setattr(env, name, types.MethodType(function, env))
    install()


def unbind(env: Any) -> None:
    """Undo :func:`bind`'s methods on ``env`` (a closed env is then freed as soon as it is dropped)."""
    for name in BOUND:
        env.__dict__.pop(name, None)
