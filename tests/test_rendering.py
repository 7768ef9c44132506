"""Fast camera frames and task instructions: the first pieces of pixel and language observations."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import sb3_dvla  # noqa: F401
from sb3_dvla.envs.instructions import INSTRUCTIONS, MAX_TOKENS, PAD, UNK, VOCABULARY, instruction, tokenize
from sb3_dvla.envs.metaworld_tasks import TASKS
from sb3_dvla.envs.rendering import PRESETS, FastRenderer, FreeCamera


def test_every_task_has_an_instruction_and_held_out_paraphrases():
    fetch = {"FetchReach", "FetchPush", "FetchPickAndPlace", "FetchSlide"}
    assert set(TASKS) | fetch == set(INSTRUCTIONS)
    training = {text for text, _ in INSTRUCTIONS.values()}
    for task, (text, paraphrases) in INSTRUCTIONS.items():
        assert len(set(paraphrases)) == 3 and text not in paraphrases, task
        assert not set(paraphrases) & training, f"{task}: a paraphrase is some task's training instruction"
    meta_world = [INSTRUCTIONS[t][0] for t in TASKS]
    assert len(set(meta_world)) == len(meta_world)  # the 50 tasks read differently


def test_tokenize_pads_and_knows_every_word():
    ids = tokenize(instruction("reach-v3"))
    assert ids.shape == (MAX_TOKENS,) and ids.dtype == np.int64
    assert list(ids[4:]) == [PAD] * (MAX_TOKENS - 4) and min(ids[:4]) >= 2
    for task in INSTRUCTIONS:
        for k in (None, 0, 1, 2):
            assert UNK not in tokenize(instruction(task, k))
    assert tokenize("reach the zzz")[2] == UNK and len(VOCABULARY) > 100
    with pytest.raises(ValueError, match="exceeds"):
        tokenize("a " * (MAX_TOKENS + 1))
    with pytest.raises(KeyError, match="no instruction"):
        instruction("fly-v3")


def test_fast_frames_show_the_scene_and_follow_the_state():
    env = gym.make("sb3_dvla/MetaWorld-reach-v3")
    env.reset(seed=0)
    sim = env.unwrapped._env
    renderer = FastRenderer(sim.model, width=48, height=32, camera="corner")
    first = renderer.render(sim.data)
    assert first.shape == (32, 48, 3) and first.dtype == np.uint8 and first.std() > 5  # not a blank frame
    assert np.array_equal(renderer.render(sim.data), first)  # the same state, the same frame
    assert not renderer.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW]
    assert sim.model.vis.quality.offsamples == 0
    for _ in range(5):
        env.step(np.ones((8, 4), dtype=np.float32))
    assert not np.array_equal(renderer.render(sim.data), first)  # the arm moved
    with pytest.raises(ValueError, match="its cameras"):
        FastRenderer(sim.model, camera="nowhere")
    renderer.close()
    env.close()


def test_the_table_preset_is_a_free_camera_that_sees_the_puck_better_than_the_corner():
    env = gym.make("sb3_dvla/MetaWorld-push-v3")
    env.reset(seed=0)
    sim = env.unwrapped._env
    model, data = sim.model, sim.data
    named, explicit = FastRenderer(model, camera="table"), FastRenderer(model, camera=PRESETS["table"])
    assert np.array_equal(named.render(data), explicit.render(data))
    closer = FastRenderer(model, camera=FreeCamera(PRESETS["table"].lookat, 0.8, -135.0, -50.0))
    assert not np.array_equal(closer.render(data), named.render(data))  # the settings reach the frame

    def puck_pixels(renderer: FastRenderer) -> int:
        """Pixels that change when the puck alone moves 5 cm."""
        before = renderer.render(data).astype(int)
        qpos, adr = data.qpos.copy(), model.joint("objjoint").qposadr[0]
        data.qpos[adr] += 0.05
        mujoco.mj_forward(model, data)
        after = renderer.render(data).astype(int)
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        return int((np.abs(after - before).sum(-1) > 30).sum())

    corner = FastRenderer(model, camera="corner")
    assert puck_pixels(named) > 2 * puck_pixels(corner) > 0
    with pytest.raises(ValueError, match="presets: \\['table'\\]"):
        FastRenderer(model, camera="tabel")
    with pytest.raises(ValueError, match="out of range"):
        FastRenderer(model, camera=model.ncam)
    for renderer in (named, explicit, closer, corner):
        renderer.close()
    env.close()


@pytest.mark.parametrize("camera", ["table", "corner", "topview", FreeCamera((0.0, 0.7, 0.1), 1.1, -90.0, -35.0)])
def test_project_puts_a_point_where_the_frame_draws_it(camera):
    env = gym.make("sb3_dvla/MetaWorld-push-v3")
    env.reset(seed=0)
    model, data = env.unwrapped._env.model, env.unwrapped._env.data
    puck = next(g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body("obj").id)
    model.geom_rgba[puck], model.geom_matid[puck] = [0, 0, 1, 1], -1  # the only pure blue of the scene
    renderer = FastRenderer(model, width=128, height=96, camera=camera)
    frame = renderer.render(data).astype(int)
    blue = np.argwhere((frame[..., 2] > frame[..., 0] + 60) & (frame[..., 2] > frame[..., 1] + 60))
    assert len(blue) > 5
    drawn = blue.mean(0)[::-1] + 0.5  # (column, row) of the blue pixels' centres
    assert np.abs(renderer.project([data.geom_xpos[puck]], data)[0] - drawn).max() < 0.6
    renderer.close()
    env.close()


@pytest.mark.parametrize("task", ["reach-v3", "push-v3", "drawer-open-v3", "peg-insert-side-v3", "window-open-v3"])
def test_a_shared_renderer_draws_another_envs_variation_as_its_own_would(task):
    from sb3_dvla.envs.rendering import RendererCache

    cache = RendererCache()
    a, b = gym.make(f"sb3_dvla/MetaWorld-{task}"), gym.make(f"sb3_dvla/MetaWorld-{task}")
    a.reset(seed=0)
    b.reset(seed=7)  # another variation: objects and goal elsewhere
    b.step(np.full((8, 4), 0.5, dtype=np.float32))
    sim_a, sim_b = a.unwrapped._env, b.unwrapped._env
    shared = cache.get(task, sim_a.model, 64, 64, "corner")
    assert cache.get(task, sim_b.model, 64, 64, "corner") is shared and cache.made == 1
    own = FastRenderer(sim_b.model, 64, 64, "corner")
    frame = shared.render(sim_b.data)
    assert np.array_equal(frame, own.render(sim_b.data)) and not np.array_equal(frame, shared.render(sim_a.data))
    own.close()
    cache.clear()
    a.close()
    b.close()


def test_one_renderer_per_task_for_a_whole_multi_task_process():
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_dvla.envs.rendering import SHARED

    SHARED.clear()
    made = SHARED.made
    venv = make_vec_env("sb3_dvla/MetaWorld-MT10-v3", n_envs=6, seed=0, env_kwargs=dict(obs_mode="pixels"))
    for seed in range(4):  # 24 episodes' first frames, over most of the 10 tasks
        venv.seed(seed)
        venv.reset()
    tasks = {t for env in venv.envs for t in env.unwrapped._envs}  # the (env, task) scenes built
    assert SHARED.made - made == len({venv.envs[0].unwrapped.tasks[t] for t in tasks}) < 4 * 6
    venv.close()


@pytest.mark.parametrize(
    ("kwargs", "keys"),
    [
        (dict(obs_mode="pixels"), {"image", "task_id"}),
        (dict(obs_mode="pixels+proprio", instruction=True), {"image", "proprio", "instruction"}),
        (dict(obs_mode="pixels+proprio", instruction=True, camera="table"), {"image", "proprio", "instruction"}),
        (dict(instruction=True), {"state", "instruction"}),
    ],
)
def test_observation_modes_pass_both_env_checkers(kwargs, keys):
    from gymnasium.utils.env_checker import check_env as gymnasium_check
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.preprocessing import is_image_space

    env = gym.make("sb3_dvla/MetaWorld-MT10-v3", **kwargs)
    assert set(env.observation_space.spaces) == keys
    if "image" in keys:
        assert is_image_space(env.observation_space["image"])
    check_env(env)
    gymnasium_check(env, skip_render_check=True)  # the wrapped stack: the modes live in a wrapper
    env.close()


def test_one_frame_per_decision_and_the_instruction_replaces_the_task_id():
    from sb3_dvla.envs.observations import ObservationModes

    env = gym.make("sb3_dvla/MetaWorld-MT10-v3", obs_mode="pixels+proprio", instruction=True, fixed_task=3)
    wrapper = next(w for w in _layers(env) if isinstance(w, ObservationModes))
    obs, _ = env.reset(seed=0)
    start = wrapper.frames
    for _ in range(4):
        obs, *_ = env.step(np.zeros((8, 4), dtype=np.float32))  # 8 simulator steps per decision
    assert start >= 1 and wrapper.frames - start == 4
    assert np.array_equal(obs["instruction"], tokenize(instruction("door-open-v3")))  # MT10 task 3
    assert "task_id" not in obs
    np.testing.assert_array_equal(obs["proprio"], env.unwrapped._env(3).sim()._get_obs()[:4].astype(np.float32))
    held_out = gym.make("sb3_dvla/MetaWorld-MT10-v3", instruction=True, paraphrase=1, fixed_task=3)
    assert np.array_equal(held_out.reset(seed=0)[0]["instruction"], tokenize(instruction("door-open-v3", 1)))
    control = gym.make("sb3_dvla/MetaWorld-MT10-v3", instruction=True, instruction_task="reach-v3", fixed_task=3)
    assert np.array_equal(control.reset(seed=0)[0]["instruction"], tokenize(instruction("reach-v3")))  # not door-open
    with pytest.raises(KeyError, match="no instruction"):
        gym.make("sb3_dvla/MetaWorld-MT10-v3", instruction=True, instruction_task="fly-v3")
    with pytest.raises(ValueError, match="needs instruction=True"):
        gym.make("sb3_dvla/MetaWorld-MT10-v3", instruction_task="reach-v3")
    with pytest.raises(ValueError, match="obs_mode must be one of"):
        gym.make("sb3_dvla/MetaWorld-reach-v3", obs_mode="rgb")
    with pytest.raises(ValueError, match="needs instruction=True"):
        gym.make("sb3_dvla/MetaWorld-reach-v3", paraphrase=0)
    with pytest.raises(ValueError, match="state observations only"):
        gym.make("sb3_dvla/MetaWorld-reach-v3", backend="envpool", obs_mode="pixels")
    env.close()


def _layers(env: gym.Env) -> list[gym.Env]:
    layers = [env]
    while isinstance(layers[-1], gym.Wrapper):
        layers.append(layers[-1].env)
    return layers


def test_fetch_pixels_with_an_instruction():
    from gymnasium.utils.env_checker import check_env as gymnasium_check
    from stable_baselines3.common.env_checker import check_env

    from sb3_dvla.envs.observations import ObservationModes

    env = gym.make("sb3_dvla/FetchPush-v4", obs_mode="pixels+proprio", instruction=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"image", "proprio", "instruction", "achieved_goal", "desired_goal"}
    assert obs["image"].std() > 5
    assert np.array_equal(obs["instruction"], tokenize(instruction("FetchPush")))
    gymnasium_check(env, skip_render_check=True)
    env.close()
    # SB3 checks that a goal-conditioned env's reward is its compute_reward of the observation: true of the dense
    # reward without chunks (the sparse 0/1 reward is this package's own, a chunk's reward a sum over 8 steps); it
    # calls compute_reward, which gymnasium's outer wrappers no longer forward, so on the observation layer
    dense = gym.make("sb3_dvla/FetchPush-v4", obs_mode="pixels+proprio", instruction=True, reward="dense",
                     chunk_size=None)  # fmt: skip
    check_env(next(w for w in _layers(dense) if isinstance(w, ObservationModes)))
    dense.close()
