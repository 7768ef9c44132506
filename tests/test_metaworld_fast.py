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


def tolerance_cases() -> list[tuple]:
    """Arguments as Meta-World's tasks pass them: floats and numpy float64 for ``x``, int / float / float64 bounds
    and margins, in, below and above the bounds, zero margin, both sigmoids, nan."""
    rng = np.random.default_rng(0)
    cases = []
    for _ in range(3000):
        lower = float(rng.uniform(-0.1, 0.1))
        bounds = (lower, lower + float(rng.uniform(0, 0.1)))
        margin = np.float64(rng.uniform(0.01, 1.0)) if rng.random() < 0.5 else float(rng.uniform(0.01, 1.0))
        x = rng.uniform(-1.5, 1.5)
        sigmoid = "long_tail" if rng.random() < 0.8 else "gaussian"
        cases.append((x if rng.random() < 0.5 else float(x), bounds, margin, sigmoid, 0.1))
    cases += [(0.3, (0, 0.05), 0.0, "long_tail", 0.1), (-0.3, (0, 0.05), 0, "gaussian", 0.1)]  # zero margin
    cases += [
        (np.float64(0.2), (0, 0.05), np.float64(0.4), "long_tail", 0.25),
        (0.02, (0, 0.05), 0.4, "long_tail", 0.1),
    ]
    cases += [(float("nan"), (0, 0.05), 0.4, "long_tail", 0.1), (np.float64(0.07), (0, 0.05), 1, "gaussian", 0.5)]
    return cases


def test_tolerance_is_meta_worlds_to_the_bit():
    from sb3_dvla.envs.metaworld_fast import meta_world_tolerance, tolerance

    outside = 0
    for args in tolerance_cases():
        ours, theirs = tolerance(*args), meta_world_tolerance(*args)
        assert type(ours) is type(theirs) is float
        assert np.float64(ours).tobytes() == np.float64(theirs).tobytes(), args
        outside += 0.0 < theirs < 1.0
    assert outside > 1000  # the sigmoid branch, not only the bounds, was compared


def test_tolerance_leaves_the_rest_to_meta_world():
    """Arrays, other sigmoids and invalid arguments get the original's answer or its error."""
    from sb3_dvla.envs.metaworld_fast import meta_world_tolerance, tolerance

    xs = np.linspace(-1, 1, 7)
    assert (tolerance(xs, (0, 0.1), 0.5, "long_tail") == meta_world_tolerance(xs, (0, 0.1), 0.5, "long_tail")).all()
    assert tolerance(0.3, (0, 0.1), 0.5, "reciprocal") == meta_world_tolerance(0.3, (0, 0.1), 0.5, "reciprocal")
    for bad in [dict(bounds=(0.2, 0.1)), dict(margin=-1.0), dict(margin=0.5, value_at_margin=1.0)]:
        with pytest.raises(ValueError):
            tolerance(0.3, **{"bounds": (0, 0.1), "sigmoid": "long_tail", **bad})


def test_install_binds_tolerance_where_meta_world_calls_it():
    from metaworld.envs import sawyer_assembly_peg_v3
    from metaworld.utils import reward_utils

    from sb3_dvla.envs.metaworld_fast import tolerance

    metaworld.MetaWorldTask("push-v3")  # binds (install)
    assert reward_utils.tolerance is tolerance and sawyer_assembly_peg_v3.tolerance is tolerance
    assert "metaworld.utils.reward_utils" in install()


@pytest.mark.parametrize("task", BENCHMARKS["MT10"])
def test_rewards_along_an_expert_episode_are_meta_worlds(task):
    """Every step's reward and info (the dense shaping calls tolerance) is the same with Meta-World's own."""
    from metaworld.utils import reward_utils

    from sb3_dvla.envs.metaworld_fast import meta_world_tolerance, tolerance

    env = metaworld.MetaWorldTask(task)
    raw = env._env
    expert = MetaWorldExpert([task])
    obs, _ = env.reset(seed=4)
    try:
        for _ in range(100):
            action = expert.act(obs)
            state = raw._get_obs()
            fast = raw.evaluate_state(state, action)
            reward_utils.tolerance = meta_world_tolerance
            slow = raw.evaluate_state(state, action)
            reward_utils.tolerance = tolerance
            assert repr(fast) == repr(slow)
            obs, *_ = env.step(action)
    finally:
        reward_utils.tolerance = tolerance
