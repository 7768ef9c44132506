"""Instruction augmentation, an SFT option (``SFTConfig.instruction_phrasings``): each training sample's
instruction is replaced by one of its task's training texts, drawn uniformly.

Shape legend: ``B`` batch, ``L`` instruction tokens (:data:`sb3_dvla.envs.instructions.MAX_TOKENS`), ``T`` the
training texts of one instruction.

For a sample whose instruction ids are those of task ``t``'s training instruction, the ids become those of
``training_texts(t)[j]`` with ``j ~ Uniform{0, ..., T - 1}`` (``T = 4``: the instruction and its three
:data:`~sb3_dvla.envs.instructions.PHRASINGS`), tokenised with the phrasings' own words. The held-out paraphrases
are never among them, so the language test stays held out. Tasks that share an instruction (reach-v3 and
FetchReach) share their texts.
"""

from __future__ import annotations

import numpy as np
import torch as th

from sb3_dvla.envs.instructions import INSTRUCTIONS, tokenize, training_texts


class Rephrase:
    """``(B, L)`` instruction ids -> ``(B, L)`` ids of a random training text of the same instruction.

    :raises ValueError: (on construction) if two tasks share an instruction but not their phrasings.
    """

    def __init__(self) -> None:
        self.texts: dict[bytes, np.ndarray] = {}  #: instruction ids' bytes -> (T, L) ids of its training texts
        self.tasks: dict[bytes, str] = {}
        for task in INSTRUCTIONS:
            key = tokenize(training_texts(task)[0]).tobytes()
            texts = np.stack([tokenize(t, phrasings=True) for t in training_texts(task)])  # (T, L)
            if key in self.texts and not np.array_equal(self.texts[key], texts):
                raise ValueError(f"{task} and {self.tasks[key]} share an instruction but not their phrasings")
            self.texts[key], self.tasks[key] = texts, task

    def __call__(self, ids: th.Tensor, rng: np.random.Generator) -> th.Tensor:
        """A random training text per row of ``ids``, on ``ids``' device and dtype.

        :raises ValueError: for a row that is no task's training instruction (a paraphrase, or another
            vocabulary), naming it: SFT data must hold the training instructions.
        """
        rows = ids.detach().cpu().numpy().astype(np.int64)  # (B, L)
        out = np.empty_like(rows)
        for i, row in enumerate(rows):
            texts = self.texts.get(row.tobytes())
            if texts is None:
                raise ValueError(f"instruction ids {row.tolist()} are no task's training instruction: instruction "
                                 "phrasings augment demos recorded with the training instructions")  # fmt: skip
            out[i] = texts[rng.integers(len(texts))]
        return th.as_tensor(out, dtype=ids.dtype, device=ids.device)
