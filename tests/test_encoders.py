"""Conditioning tokens from images, instructions and vectors (sb3_dvla.encoders): exact replay, once per decision,
save / load."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from test_exactness import collect, max_replay_error

import sb3_dvla  # noqa: F401
from sb3_dvla.encoders import MultimodalTokens

KWARGS = dict(features_extractor_class=MultimodalTokens, features_extractor_kwargs=dict(token_dim=32),
              denoising_steps=2, embed_dim=32, n_layers=1)  # fmt: skip


def pixel_env(n_envs: int = 2):
    return make_vec_env("sb3_dvla/MetaWorld-MT10-v3", n_envs=n_envs, seed=0,
                        env_kwargs=dict(obs_mode="pixels+proprio", instruction=True, episode_steps=40))  # fmt: skip


@pytest.fixture(scope="module")
def model() -> PPO:
    model = PPO("DVLAPolicy", pixel_env(), n_steps=8, batch_size=16, n_epochs=1, seed=0, policy_kwargs=KWARGS)
    with th.no_grad():  # sharp distributions: an error in the replay could not hide in uniform numbers
        for p in model.policy.denoiser.parameters():
            p.mul_(3.0)
    return model


def test_tokens_of_an_image_an_instruction_and_proprioception(model):
    extractor = model.policy.features_extractor
    assert isinstance(extractor, MultimodalTokens)
    assert extractor.counts == {"image": 16, "instruction": 16, "proprio": 1}  # 64² -> 4 x 4 cells
    assert extractor.token_shape == (33, 32) and model.policy.denoiser.n_cond_tokens == 34
    assert model.observation_space["image"].shape == (3, 64, 64)  # SB3 transposed it to channel-first


def test_replay_is_exact_and_the_first_minibatch_has_ratio_one(model):
    collect(model)
    log_probs = model.rollout_buffer.log_probs
    assert log_probs.mean() < -2.0
    # float32 round-off only: the CNN's convolutions sum in a batch-size dependent order (2 rows acting, 16 in
    # replay), so the bound is relative to the paths' log-prob size (|log π| up to ~100 nats here)
    assert max_replay_error(model) < 1e-6 * np.abs(log_probs).max() + 1e-5
    model.train()
    assert model.logger.name_to_value["train/clip_fraction"] == 0.0
    assert abs(model.logger.name_to_value["train/approx_kl"]) < 1e-9


def test_encoders_run_once_per_decision_not_per_denoising_step(model):
    policy, calls = model.policy, Counter()
    for name in ("image", "instruction", "proprio"):
        policy.features_extractor.encoders[name].register_forward_hook(lambda *_a, n=name: calls.update([n]))
    policy.denoiser.register_forward_hook(lambda *_a: calls.update(["denoiser"]))
    obs, _ = policy.obs_to_tensor(model.env.reset())
    with th.no_grad():
        policy(obs)
    assert calls == {"image": 1, "instruction": 1, "proprio": 1, "denoiser": 2}


def test_save_load_keeps_greedy_actions(model, tmp_path):
    obs = model.env.reset()
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "pixels.zip")
    loaded = PPO.load(tmp_path / "pixels.zip", device="cpu")
    after, _ = loaded.predict(obs, deterministic=True)
    assert np.array_equal(before, after)


def test_bad_settings_say_what_to_change():
    with pytest.raises(ValueError, match="drop n_cond_tokens"):
        PPO("DVLAPolicy", pixel_env(1), n_steps=8, batch_size=8, policy_kwargs={**KWARGS, "n_cond_tokens": 4})
    with pytest.raises(ValueError, match="reads Dict observations"):
        PPO("DVLAPolicy", "sb3_dvla/TargetChunk-v0", policy_kwargs=dict(features_extractor_class=MultimodalTokens))


@pytest.mark.parametrize("name", ["efficientnet-lite0", "efficientnet-lite0-finetune"])
def test_pretrained_efficientnet_tokens(name):
    pytest.importorskip("efficientnet_lite_pytorch", reason="pip install -e '.[pixels]'")
    env = pixel_env(1)
    kwargs = {**KWARGS, "features_extractor_kwargs": dict(token_dim=32, image_encoder=name)}
    model = PPO("DVLAPolicy", env, n_steps=8, batch_size=8, n_epochs=1, seed=0, policy_kwargs=kwargs)
    encoder = model.policy.features_extractor.encoders["image"]
    assert model.policy.features_extractor.counts["image"] == 16  # 64² at stride 16
    trainable = {n.split(".")[0] for n, p in encoder.named_parameters() if p.requires_grad}
    assert trainable == ({"proj"} if name == "efficientnet-lite0" else {"backbone", "proj"})
    model.policy.set_training_mode(True)
    assert encoder.backbone.training == (name != "efficientnet-lite0")  # frozen: fixed batch-norm statistics
    stem = encoder.backbone["stem"].weight.detach().clone()
    model.learn(8)
    assert th.equal(stem, encoder.backbone["stem"].weight) == (name == "efficientnet-lite0")


def test_wordllama_words_are_frozen_and_paraphrase_words_have_vectors():
    pytest.importorskip("wordllama", reason="pip install -e '.[language]'")
    from sb3_dvla.encoders.words import WordTokens, wordllama_table
    from sb3_dvla.envs.instructions import VOCABULARY

    table = wordllama_table()
    assert table.shape == (len(VOCABULARY) + 2, 256) and not table[:2].any()
    assert (np.abs(table[2:]).sum(axis=1) > 0).all()  # every word, paraphrase-only ones too, has a vector
    v = {w: table[i] / np.linalg.norm(table[i]) for w, i in VOCABULARY.items()}
    assert v["shut"] @ v["close"] > v["shut"] @ v["basket"]  # the pretrained geometry: synonyms are nearer
    words = WordTokens(32, "wordllama")
    assert not words.table.weight.requires_grad and words(th.tensor([[2, 3, 0]])).shape == (1, 3, 32)
    with pytest.raises(ValueError, match="'learned' or 'wordllama'"):
        WordTokens(32, "glove")


def test_random_shift_crops_a_shifted_padded_copy_per_image():
    import torch.nn.functional as F
    from gymnasium import spaces

    from sb3_dvla.encoders.augment import random_shift
    from sb3_dvla.sft_loop import shift_images

    x = th.arange(4 * 3 * 8 * 8, dtype=th.float32).view(4, 3, 8, 8)
    shifted = random_shift(x, 2, th.Generator().manual_seed(0))
    padded = F.pad(x, (2, 2, 2, 2), mode="replicate")
    offsets = [[(a, b) for a in range(5) for b in range(5) if th.equal(padded[i, :, a : a + 8, b : b + 8], s)]
               for i, s in enumerate(shifted)]  # fmt: skip
    assert all(len(o) == 1 for o in offsets) and len({o[0] for o in offsets}) > 1  # one offset each, not shared
    last = x.permute(0, 2, 3, 1).to(th.uint8)  # channel-last uint8 keeps its layout and dtype
    assert random_shift(last, 2).shape == last.shape and random_shift(last, 2).dtype == th.uint8
    assert random_shift(x, 0) is x
    space = spaces.Dict(dict(image=spaces.Box(0, 255, (3, 8, 8), np.uint8), proprio=spaces.Box(-1, 1, (4,))))
    obs = {"image": x.to(th.uint8), "proprio": th.zeros(4, 4)}
    out = shift_images(obs, space, 2)
    assert out["proprio"] is obs["proprio"] and not th.equal(out["image"], obs["image"])


def test_spatial_soft_argmax_finds_a_peak_and_keypoint_tokens_replay_exactly():
    from sb3_dvla.encoders.multimodal import KeypointCNN, spatial_soft_argmax

    scores = th.zeros(2, 3, 15, 15)  # (B, P, h, w)
    scores[0, 0, 0, 14] = scores[0, 1, 14, 0] = scores[1, 2, 7, 7] = 50.0  # rows are y, columns x
    points = spatial_soft_argmax(scores)
    assert th.allclose(points[0, 0], th.tensor([1.0, -1.0]), atol=1e-6)
    assert th.allclose(points[0, 1], th.tensor([-1.0, 1.0]), atol=1e-6)
    assert th.allclose(points[1, 2], th.tensor([0.0, 0.0]), atol=1e-6)
    assert th.allclose(points[1, 0], th.tensor([0.0, 0.0]), atol=1e-6)  # flat scores: the centre
    encoder = KeypointCNN(3, 32, keypoints=8)
    assert encoder(th.rand(2, 3, 64, 64)).shape == (2, 32, 1, 16 + 8)
    kwargs = {**KWARGS, "features_extractor_kwargs": dict(token_dim=32, image_encoder="cnn-keypoints")}
    model = PPO("DVLAPolicy", pixel_env(), n_steps=8, batch_size=16, n_epochs=1, seed=0, policy_kwargs=kwargs)
    assert model.policy.features_extractor.counts["image"] == 16 + 16
    collect(model)
    log_probs = model.rollout_buffer.log_probs
    assert max_replay_error(model) < 1e-6 * np.abs(log_probs).max() + 1e-5


def test_a_frozen_backbone_computes_each_frame_once_inside_the_memo_and_gives_the_same_tokens():
    pytest.importorskip("efficientnet_lite_pytorch", reason="pip install -e '.[pixels]'")
    from sb3_dvla.encoders.pretrained import EfficientNetLite0Tokens, frozen_feature_memo

    encoder, store = EfficientNetLite0Tokens(3, 16, frozen=True), {}
    calls = []
    encoder.backbone["stem"].register_forward_hook(lambda _m, inputs, _o: calls.append(len(inputs[0])))
    frames = th.randint(0, 256, (6, 3, 64, 64)).float() / 255.0  # as SB3 scales uint8 images
    plain = encoder(frames)
    with frozen_feature_memo(encoder, store):
        first = encoder(frames[:4])
        again = encoder(frames[[5, 0, 2, 4]])  # two seen, two new
    assert calls == [6, 4, 2]  # the memo computed only the unseen frames
    assert th.allclose(first, plain[:4], atol=1e-5) and th.allclose(again, plain[[5, 0, 2, 4]], atol=1e-5)
    assert encoder.memo is None and len(store[0]) == 6  # outside: nothing kept on the module; the store keeps all
    encoder(frames[:1])
    assert calls[-1] == 1  # outside the memo the backbone runs
    tuned = EfficientNetLite0Tokens(3, 16, frozen=False)
    with frozen_feature_memo(tuned, {}):
        assert tuned.memo is None  # a fine-tuned backbone is never memoised
