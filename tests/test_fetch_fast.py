"""sb3_dvla.envs.fetch_fast: the robot observation is gymnasium-robotics' own, to the bit.

- along random-action episodes of the four Fetch tasks, each step's ``robot_get_obs`` and the whole observation
  are the same bytes as with the original;
- on small models with every joint type: equal widths are served (same shape, dtype, bytes), and what the
  original rejects (an unknown joint, a ragged stack) or selects nothing from goes to it, with its error.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium_robotics.utils import mujoco_utils

from sb3_dvla.envs import fetch_fast
from sb3_dvla.envs.fetch import TASKS, make_fetch

mujoco = pytest.importorskip("mujoco")

ORIGINAL = fetch_fast.robot_get_obs.__wrapped__  # type: ignore[attr-defined]


def same(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    pairs = zip(a, b, strict=True)
    return all(x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes() for x, y in pairs)


def raw(env):
    return env.unwrapped


@pytest.mark.parametrize("task", TASKS)
def test_fetch_observations_are_the_originals_along_an_episode(task):
    fast_env, slow_env = make_fetch(task, chunk_size=None), make_fetch(task, chunk_size=None)
    assert mujoco_utils.robot_get_obs is fetch_fast.robot_get_obs  # installed by make_fetch
    rng = np.random.default_rng(3)
    obs_fast, _ = fast_env.reset(seed=7)
    mujoco_utils.robot_get_obs = ORIGINAL
    try:
        obs_slow, _ = slow_env.reset(seed=7)
        for step in range(60):
            action = rng.uniform(-1, 1, size=4).astype(np.float32)
            mujoco_utils.robot_get_obs = fetch_fast.robot_get_obs
            obs_fast, *_ = fast_env.step(action)
            env = raw(fast_env)
            ours = fetch_fast.robot_get_obs(env.model, env.data, env._model_names.joint_names)
            theirs = ORIGINAL(env.model, env.data, env._model_names.joint_names)
            assert same(ours, theirs), step
            mujoco_utils.robot_get_obs = ORIGINAL
            obs_slow, *_ = slow_env.step(action)
            assert obs_fast.keys() == obs_slow.keys()
            assert all(obs_fast[k].tobytes() == obs_slow[k].tobytes() for k in obs_fast), step
    finally:
        mujoco_utils.robot_get_obs = fetch_fast.robot_get_obs
    assert ours[0].shape == (15,) and ours[1].shape == (15,)  # Fetch: 15 robot joints, all hinge / slide


JOINTS = {"free": '<freejoint name="{n}"/>', "ball": '<joint name="{n}" type="ball"/>'}
JOINTS |= {t: f'<joint name="{{n}}" type="{t}" axis="0 0 1"/>' for t in ("hinge", "slide")}


def model_with(joints: list[tuple[str, str]]):
    """One body per joint (name, type), each with a geom, under the world body."""
    bodies = "".join(
        f'<body pos="{i} 0 1">{JOINTS[t].format(n=n)}<geom size="0.1" mass="1"/></body>'
        for i, (n, t) in enumerate(joints)
    )
    model = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{bodies}</worldbody></mujoco>")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(len(joints))
    data.qpos[:] = rng.normal(size=model.nq)
    data.qvel[:] = rng.normal(size=model.nv)
    return model, data


@pytest.mark.parametrize(
    "types",
    [["hinge"], ["hinge", "slide", "hinge"], ["ball", "ball"], ["free"], ["free", "free"], ["ball"]],
)
def test_equal_widths_are_served_with_the_originals_arrays(types):
    joints = [(f"robot0:j{i}", t) for i, t in enumerate(types)] + [("object0:joint", "free")]
    model, data = model_with(joints)
    names = tuple(n for n, _ in joints)
    assert fetch_fast.layout(model, names) is not None
    ours, theirs = fetch_fast.robot_get_obs(model, data, names), ORIGINAL(model, data, names)
    assert same(ours, theirs)
    data.qpos[:] += 1.0  # the cached layout reads the current state
    assert same(fetch_fast.robot_get_obs(model, data, names), ORIGINAL(model, data, names))


def test_what_the_original_rejects_or_skips_goes_to_it():
    model, data = model_with([("robot0:a", "hinge"), ("robot0:b", "ball"), ("other", "slide")])
    ragged = ("robot0:a", "robot0:b")  # widths 1 and 4: np.array of the slices is ragged
    assert fetch_fast.layout(model, ragged) is None
    with pytest.raises(ValueError):
        ORIGINAL(model, data, ragged)
    with pytest.raises(ValueError):
        fetch_fast.robot_get_obs(model, data, ragged)
    unknown = ("robot0:a", "robot0:missing")
    assert fetch_fast.layout(model, unknown) is None
    with pytest.raises(AssertionError, match="robot0:missing"):
        fetch_fast.robot_get_obs(model, data, unknown)
    for names in [("other",), ()]:  # no robot joint; no joint names at all
        assert same(fetch_fast.robot_get_obs(model, data, names), ORIGINAL(model, data, names))


def test_install_binds_it_once():
    make_fetch("FetchReach", chunk_size=None)
    assert mujoco_utils.robot_get_obs is fetch_fast.robot_get_obs
    assert fetch_fast.install() == []  # already bound everywhere: nothing changes
    mujoco_utils.robot_get_obs = ORIGINAL
    try:
        assert "gymnasium_robotics.utils.mujoco_utils" in fetch_fast.install()
        assert mujoco_utils.robot_get_obs is fetch_fast.robot_get_obs
    finally:
        mujoco_utils.robot_get_obs = fetch_fast.robot_get_obs
