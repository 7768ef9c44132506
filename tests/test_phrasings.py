"""Training phrasings of the instructions and SFT's instruction augmentation (``SFTConfig.instruction_phrasings``):
the held-out paraphrases stay out of training, old ids and saved models keep their meaning."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_dvla.envs.instructions import (
    INSTRUCTIONS,
    N_WORDS,
    N_WORDS_PHRASINGS,
    PHRASING_WORDS,
    PHRASINGS,
    UNK,
    VOCABULARY,
    instruction,
    tokenize,
    training_texts,
    words,
)

MT10 = ("reach-v3", "push-v3", "pick-place-v3", "door-open-v3", "drawer-open-v3", "drawer-close-v3",
        "button-press-topdown-v3", "peg-insert-side-v3", "window-open-v3", "window-close-v3")  # fmt: skip


def word_distance(a: str, b: str) -> int:
    """Levenshtein distance over words."""
    x, y = words(a), words(b)
    row = list(range(len(y) + 1))
    for i, u in enumerate(x, 1):
        prev, row[0] = row[:], i
        for j, v in enumerate(y, 1):
            row[j] = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + (u != v))
    return row[-1]


def test_every_task_has_three_training_phrasings_away_from_its_held_out_paraphrases():
    assert set(PHRASINGS) == set(INSTRUCTIONS)
    held_out = {p for _, paraphrases in INSTRUCTIONS.values() for p in paraphrases}
    for task, phrasings in PHRASINGS.items():
        text, paraphrases = INSTRUCTIONS[task]
        assert len(set(phrasings)) == 3 and text not in phrasings, task
        assert not set(phrasings) & held_out, f"{task}: a training phrasing is a held-out paraphrase"
        for p in phrasings:
            assert UNK not in tokenize(p, phrasings=True), p
            assert min(word_distance(p, h) for h in paraphrases) >= 2, f"{task}: {p!r} is one word from a paraphrase"
    assert word_distance("push the puck", "shove the puck") == 1 and word_distance("a b", "b a") == 2


def test_the_phrasings_words_come_after_the_vocabulary_and_observations_never_hold_them():
    assert not set(PHRASING_WORDS) & set(VOCABULARY) and PHRASING_WORDS
    assert sorted(PHRASING_WORDS.values()) == list(range(N_WORDS, N_WORDS_PHRASINGS))
    assert max(VOCABULARY.values()) == N_WORDS - 1  # VOCABULARY's ids (and every saved embedding) are unchanged
    word = next(iter(PHRASING_WORDS))
    assert tokenize(word)[0] == UNK and tokenize(word, phrasings=True)[0] == PHRASING_WORDS[word]
    for task in INSTRUCTIONS:  # what an env shows: the instruction or a paraphrase, all in VOCABULARY
        for k in (None, 0, 1, 2):
            assert tokenize(instruction(task, k)).max() < N_WORDS


def test_rephrase_draws_each_training_text_of_the_same_task_and_no_paraphrase():
    from sb3_dvla.encoders.rephrase import Rephrase

    rephrase, rng = Rephrase(), np.random.default_rng(0)
    ids = th.as_tensor(np.stack([tokenize(instruction(t)) for t in MT10]))  # (10, L)
    seen: dict[str, set[bytes]] = {t: set() for t in MT10}
    for _ in range(100):
        out = rephrase(ids, rng)
        assert out.shape == ids.shape and out.dtype == ids.dtype
        for task, row in zip(MT10, out.numpy(), strict=True):
            seen[task].add(row.tobytes())
    for task in MT10:
        assert seen[task] == {tokenize(t, phrasings=True).tobytes() for t in training_texts(task)}, task
    held_out = {tokenize(p, phrasings=True).tobytes() for _, paraphrases in INSTRUCTIONS.values() for p in paraphrases}
    assert not set().union(*seen.values()) & held_out
    with pytest.raises(ValueError, match="no task's training instruction"):
        rephrase(th.as_tensor(tokenize(instruction("push-v3", 0)))[None], rng)


def test_reach_and_fetch_reach_share_an_instruction_and_its_phrasings():
    assert instruction("reach-v3") == instruction("FetchReach") and PHRASINGS["reach-v3"] == PHRASINGS["FetchReach"]


def test_instruction_sft_shows_the_phrasings_on_training_minibatches_only(tmp_path, monkeypatch):
    """A joint SFT on state + instruction with the augmentation: the training minibatches hold all four training
    texts of the task, validation minibatches the instruction only; the zip's embedding holds the phrasings'
    words; continuing it or asking for phrasings without instructions says what to change."""
    from stable_baselines3 import PPO

    import sb3_dvla.encoders.rephrase as rephrase_module
    from sb3_dvla.data import collect_demos
    from sb3_dvla.sft import SFTConfig, train_sft
    from sb3_dvla.sft_loop import SFTEpochs

    task = 1  # MT10's push-v3
    result = collect_demos("sb3_dvla/MetaWorld-MT10-v3", 2, seeds=[3, 5], root=tmp_path, progress_bar=False,
                           dataset_id="test/mt10-push/expert-v0", env_kwargs=dict(fixed_task=task))  # fmt: skip
    shown: dict[bool, set[bytes]] = {True: set(), False: set()}
    original_loss, original_call = SFTEpochs.batch_loss, rephrase_module.Rephrase.__call__

    def spy_loss(self, batch, train):  # the instruction rows each minibatch is scored on
        shown_rows = []

        def spy_call(rephrase, ids, rng):
            out = original_call(rephrase, ids, rng)
            shown_rows.extend(row.tobytes() for row in out.numpy())
            return out

        monkeypatch.setattr(rephrase_module.Rephrase, "__call__", spy_call)
        loss = original_loss(self, batch, train)
        rows = shown_rows or [row.tobytes() for row in self.samples.observations["instruction"][batch]]
        shown[train].update(rows)
        return loss

    monkeypatch.setattr(SFTEpochs, "batch_loss", spy_loss)
    small = dict(embed_dim=32, n_layers=1, features_extractor_kwargs=dict(token_dim=16))
    config = SFTConfig(epochs=2, min_updates=0, batch_size=8, obs_mode="state", instruction=True,
                       instruction_phrasings=True, policy_kwargs=small, progress_bar=False, report_every=0,
                       val_fraction=0.5)  # fmt: skip
    out = tmp_path / "phrasings.zip"
    train_sft([result.dataset_id], out, config=config, root=tmp_path)
    texts = {tokenize(t, phrasings=True).tobytes() for t in training_texts("push-v3")}
    assert shown[True] == texts  # every training text, over the epochs' minibatches
    assert shown[False] == {tokenize(instruction("push-v3")).tobytes()}  # validation: the instruction as shown
    words_module = PPO.load(out).policy.features_extractor.encoders["instruction"]
    assert words_module.phrasings and words_module.table.num_embeddings == N_WORDS_PHRASINGS

    plain = SFTConfig(**{**config.__dict__, "instruction_phrasings": False, "epochs": 1})
    train_sft([result.dataset_id], tmp_path / "plain.zip", config=plain, root=tmp_path)
    assert PPO.load(tmp_path / "plain.zip").policy.features_extractor.encoders["instruction"].table.num_embeddings == (
        N_WORDS
    )  # without the option the embedding is the one every earlier zip has
    with pytest.raises(ValueError, match="holds the phrasings' words"):
        train_sft([result.dataset_id], tmp_path / "more.zip", config=config, root=tmp_path,
                  init=tmp_path / "plain.zip")  # fmt: skip
    with pytest.raises(ValueError, match="needs instruction=True"):
        train_sft([result.dataset_id], tmp_path / "bad.zip", root=tmp_path,
                  config=SFTConfig(**{**config.__dict__, "instruction": False}))  # fmt: skip
