"""sb3_dvla.envs.metaworld_fast: each replacement gives Meta-World's own result, to the bit.

- ``touching_object``: the same bool at every step of an expert episode (both answers occur);
- ``DirectRotation``: scipy's quaternion on every branch and on Meta-World's matrices along expert episodes; what
  scipy would orthogonalise or reject still goes to scipy;
- ``combined_observation``: the same 18 numbers along expert episodes of every MT10 task and a two-object task.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sb3_dvla.envs import metaworld
from sb3_dvla.envs.metaworld import BENCHMARKS
from sb3_dvla.envs.metaworld_fast import DirectRotation, direct_quaternion, install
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


@pytest.mark.parametrize("task", ["push-v3", "pick-place-v3"])
def test_vectorised_touching_object_equals_meta_worlds_loop(task):
    """The bound ``touching_object`` gives Meta-World's own answer at every step of an expert episode, and the
    expert does touch the object (so both answers occur)."""
    env = metaworld.MetaWorldTask(task)
    raw = env._env
    original = type(raw).touching_object  # Meta-World's method, with the Python contact loop
    expert = MetaWorldExpert([task])
    obs, _ = env.reset(seed=3)
    seen = []
    for _ in range(150):
        fast, slow = raw.touching_object(raw._get_id_main_object()), original(raw, raw._get_id_main_object())
        assert fast == slow
        seen.append(fast)
        obs, *_ = env.step(expert.act(obs))
    assert set(seen) == {True, False}


@pytest.mark.parametrize("task", [*BENCHMARKS["MT10"], "stick-pull-v3"])
def test_combined_observation_is_meta_worlds(task):
    """The bound ``_get_curr_obs_combined_no_goal`` returns the original's bytes at every step of an expert episode
    (stick-pull-v3: two objects, so two poses)."""
    env = metaworld.MetaWorldTask(task)
    raw = env._env
    original = type(raw)._get_curr_obs_combined_no_goal
    expert = MetaWorldExpert([task])
    obs, _ = env.reset(seed=2)
    for _ in range(100):
        fast, slow = raw._get_curr_obs_combined_no_goal(), original(raw)
        assert fast.dtype == slow.dtype and fast.tobytes() == slow.tobytes()
        obs, *_ = env.step(expert.act(obs))


def test_combined_observation_leaves_unpairable_objects_to_the_original():
    env = metaworld.MetaWorldTask("reach-v3")
    raw = env._env
    env.reset(seed=0)
    raw._get_pos_objects = lambda: np.zeros(4)  # not 3 numbers per object: Meta-World's own assertion
    with pytest.raises(AssertionError):
        raw._get_curr_obs_combined_no_goal()
