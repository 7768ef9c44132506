"""Fast camera frames and task instructions: the first pieces of pixel and language observations."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import sb3_dvla  # noqa: F401
from sb3_dvla.envs.instructions import INSTRUCTIONS, MAX_TOKENS, PAD, UNK, VOCABULARY, instruction, tokenize
from sb3_dvla.envs.metaworld_tasks import TASKS
from sb3_dvla.envs.rendering import FastRenderer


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
