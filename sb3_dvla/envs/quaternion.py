"""Meta-World's object quaternion without scipy's per-call overhead, the same array to the bit.

Every Meta-World v3 task that reports an object orientation computes it once per step as
``Rotation.from_matrix(xmat.reshape(3, 3)).as_quat()`` (``scipy.spatial.transform``). scipy's general path (array
API dispatch, a determinant, a Gramian check, arrays of one) costs about 0.35 ms per call, some 15 % of an MT10
rollout's time. :class:`DirectRotation` stands in for ``Rotation`` in those modules (:func:`install`):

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

``tests/test_suite_envs.py`` checks the identity against scipy on matrices of every branch and on expert
episodes of the MT10 tasks; ``benchmarks/env_step.py`` times it.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

_EYE = np.eye(3)
_TOLERANCE = 1e-12 + 1e-5 * _EYE  # np.isclose(x, I, rtol=1e-5, atol=1e-12): |x - I| <= atol + rtol |I|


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


def install() -> list[str]:
    """Bind :class:`DirectRotation` as ``Rotation`` in every loaded ``metaworld`` module that imported scipy's
    (idempotent); returns their names."""
    names = []
    for name, module in list(sys.modules.items()):
        if name.startswith("metaworld") and getattr(module, "Rotation", None) in (Rotation, DirectRotation):
            module.Rotation = DirectRotation  # type: ignore[attr-defined]
            names.append(name)
    return names
