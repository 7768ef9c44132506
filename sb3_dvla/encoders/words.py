"""Instruction words as conditioning tokens: a learned embedding, or wordllama's frozen pretrained one.

Shape legend: ``B`` batch, ``L`` instruction tokens, ``V`` words of :data:`sb3_dvla.envs.instructions.VOCABULARY`
(plus ``PAD`` and ``UNK``), ``D`` token width.

``wordllama`` (MIT, ``pip install -e ".[language]"``) ships static 256-d token embeddings distilled from large
language models (``weights/l2_supercat_256.safetensors``, LLaMA-2's 32,000-token vocabulary) and the tokenizer, in
the wheel; they are read from the installed files (its ``load()`` may try to download). Each vocabulary word's
vector is the mean of its sub-word tokens' vectors, so the held-out paraphrases' words, which training never
shows, still have meaningful embeddings.
"""

from __future__ import annotations

import importlib.util
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from torch import nn

from sb3_dvla.envs.instructions import N_WORDS, N_WORDS_PHRASINGS, PHRASING_VOCABULARY, VOCABULARY

WORDLLAMA_DIM = 256


@cache
def wordllama_table(phrasings: bool = False) -> np.ndarray:
    """``(V + 2, 256)`` float32: each vocabulary word's wordllama vector (rows ``PAD``, ``UNK``: zero); with
    ``phrasings``, the rows of :data:`~sb3_dvla.envs.instructions.PHRASING_WORDS` follow.

    :raises ImportError: without wordllama, saying how to install it.
    """
    spec = importlib.util.find_spec("wordllama")
    if spec is None or spec.origin is None:
        raise ImportError("the wordllama instruction embedding needs pip install -e '.[language]' (wordllama)")
    from safetensors.numpy import load_file
    from tokenizers import Tokenizer

    root = Path(spec.origin).parent
    tokenizer = Tokenizer.from_file(str(root / "tokenizers" / "l2_supercat_tokenizer_config.json"))
    encoder: Any = tokenizer.compile() if hasattr(tokenizer, "compile") else tokenizer  # tokenizers >= 1.0 compiles
    weights = load_file(str(root / "weights" / "l2_supercat_256.safetensors"))["embedding.weight"].astype(np.float32)
    table = np.zeros((N_WORDS_PHRASINGS if phrasings else N_WORDS, WORDLLAMA_DIM), dtype=np.float32)
    for word, index in (PHRASING_VOCABULARY if phrasings else VOCABULARY).items():
        ids = encoder.encode(word, add_special_tokens=False).ids
        table[index] = weights[ids].mean(axis=0)
    return table


class WordTokens(nn.Module):
    """``(B, L)`` word ids -> ``(B, L, D)`` tokens: ``"learned"`` (an embedding trained with the policy) or
    ``"wordllama"`` (:func:`wordllama_table`, frozen, then a learned ``Linear(256 -> D)``). With ``phrasings``
    the table also holds the training phrasings' own words (``SFTConfig.instruction_phrasings``).

    :raises ValueError: for another embedding name.
    """

    def __init__(self, token_dim: int, embedding: str = "learned", phrasings: bool = False) -> None:
        super().__init__()
        if embedding == "learned":
            self.table = nn.Embedding(N_WORDS_PHRASINGS if phrasings else N_WORDS, token_dim)
            self.proj: nn.Module = nn.Identity()
        elif embedding == "wordllama":
            self.table = nn.Embedding.from_pretrained(th.from_numpy(wordllama_table(phrasings)), freeze=True)
            self.proj = nn.Linear(WORDLLAMA_DIM, token_dim)
        else:
            raise ValueError(f"instruction_embedding must be 'learned' or 'wordllama', got {embedding!r}")
        self.embedding, self.phrasings = embedding, bool(phrasings)

    def forward(self, ids: th.Tensor) -> th.Tensor:
        return self.proj(self.table(ids.long()))
