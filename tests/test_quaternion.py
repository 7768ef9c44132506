"""DirectRotation: scipy's quaternion of a rotation matrix, the same bytes, on every branch and on Meta-World's own
matrices along expert episodes; what scipy would orthogonalise or reject still goes to scipy."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sb3_dvla.envs import metaworld
from sb3_dvla.envs.quaternion import DirectRotation, direct_quaternion, install
from sb3_dvla.experts.metaworld import MetaWorldExpert


def scipy_quat(m: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(m).as_quat()


def branch_matrices() -> list[np.ndarray]:
    """Random rotations, and ones whose largest of (M00, M11, M22, trace) is each of the four."""
    rng = np.random.default_rng(0)
    random = list(Rotation.random(2000, random_state=1).as_matrix())
    half_turns = [Rotation.from_rotvec(np.pi * axis).as_matrix() for axis in np.eye(3)]  # trace -1: c = 0, 1, 2
    near = [Rotation.from_rotvec(rng.normal(size=3) * 1e-9).as_matrix(), np.eye(3)]  # trace ~3: c = 3
    return random + half_turns + near


def test_direct_quaternion_is_scipys_to_the_bit():
    choices = set()
    for m in branch_matrices():
        d = (m[0, 0], m[1, 1], m[2, 2], m[0, 0] + m[1, 1] + m[2, 2])
        choices.add(int(np.argmax(d)))
        ours = direct_quaternion(m)
        assert ours is not None
        assert ours.tobytes() == scipy_quat(m).tobytes()
        assert DirectRotation.from_matrix(m).as_quat().tobytes() == ours.tobytes()
    assert choices == {0, 1, 2, 3}


def test_what_scipy_orthogonalises_or_rejects_goes_to_scipy():
    skewed = Rotation.random(random_state=2).as_matrix()
    skewed[0, 1] += 1e-9  # an off-diagonal Gramian entry ~1e-9 > atol 1e-12: scipy orthogonalises by SVD
    assert direct_quaternion(skewed) is None
    assert DirectRotation.from_matrix(skewed).as_quat().tobytes() == scipy_quat(skewed).tobytes()
    reflection = np.diag([1.0, 1.0, -1.0])  # orthogonal, left-handed
    assert direct_quaternion(reflection) is None
    with pytest.raises(ValueError, match="determinant"):
        DirectRotation.from_matrix(reflection)
    assert direct_quaternion(np.full((3, 3), np.nan)) is None and direct_quaternion(np.eye(4)) is None


@pytest.mark.parametrize("task", ["reach-v3", "push-v3", "pick-place-v3", "door-open-v3", "peg-insert-side-v3"])
def test_meta_world_quaternions_along_an_expert_episode(task):
    """Each step's ``_get_quat_objects()`` is the same bytes with DirectRotation bound as with scipy's Rotation
    (the MT10 tasks whose module uses scipy's Rotation)."""
    env = metaworld.MetaWorldTask(task)  # binds DirectRotation (install)
    raw = env._env
    module = sys.modules[type(raw).__module__]
    assert module.Rotation is DirectRotation and type(raw).__module__ in install()
    expert = MetaWorldExpert([task])
    obs, _ = env.reset(seed=5)
    try:
        for _ in range(120):
            fast = raw._get_quat_objects()
            module.Rotation = Rotation
            slow = raw._get_quat_objects()
            module.Rotation = DirectRotation
            assert fast.tobytes() == slow.tobytes()
            obs, *_ = env.step(expert.act(obs))
    finally:
        module.Rotation = DirectRotation
