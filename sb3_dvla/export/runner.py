"""Run an exported ``DVLAPolicy`` with numpy and onnxruntime only (no torch, no SB3, no sb3_dvla needed).

This file imports nothing but the standard library, numpy and onnxruntime, so it can be copied next to an export
folder (``sb3-dvla export MODEL.zip --out DIR``) onto a robot's computer. Shape legend: ``B`` batch, ``L = H·D``
tokens, ``V`` bins, ``K`` denoising steps.

    policy = OnnxPolicy("DIR")
    obs, _ = env.reset(seed=0)
    while True:
        chunk, _ = policy.predict(obs, deterministic=True)       # (H, D) raw action chunk
        obs, reward, terminated, truncated, info = env.step(chunk)
        if terminated or truncated:
            break

A per-task ``K`` (hybrid decoding) is resolved from the observation as the policy does: the one-hot task block
``obs[..., start:stop]`` of a Box observation (``argmax``), or ``obs[task_key]`` of a Dict one. The sampled
decode draws its Gumbel noise with numpy (``seed``), ``-log(-log u)`` with ``u`` uniform.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

METADATA_FILE = "dvla_export.json"  # the name sb3_dvla.export.metadata writes


def gumbel(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard Gumbel samples, float32, with ``u`` clamped as the torch sampler clamps it."""
    u = np.clip(rng.random(shape, dtype=np.float32), np.finfo(np.float32).tiny, 1.0 - 1e-7)
    return (-np.log(-np.log(u))).astype(np.float32)


class OnnxPolicy:
    """An exported policy: :meth:`predict` maps raw observations to raw action chunks like ``model.predict``.

    :param folder: the export folder (``dvla_export.json`` and the ``.onnx`` graphs).
    :param seed: the numpy seed of the sampled decode's noise.
    :param providers: onnxruntime execution providers (default: the CPU one).
    :param threads: onnxruntime intra-op threads (0: onnxruntime's default).
    """

    def __init__(self, folder: str | Path, seed: int | None = None, providers: list[str] | None = None,
                 threads: int = 0) -> None:  # fmt: skip
        self.folder = Path(folder)
        path = self.folder / METADATA_FILE
        if not path.exists():
            raise FileNotFoundError(f"no {METADATA_FILE} in {folder}: export a model with sb3-dvla export first")
        self.metadata: dict[str, Any] = json.loads(path.read_text())
        if self.metadata["format"] != "onnx":
            raise ValueError(f"{folder} holds a {self.metadata['format']} export; OnnxPolicy runs ONNX exports")
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        providers = providers or ["CPUExecutionProvider"]
        self.sessions = {key: ort.InferenceSession(str(self.folder / name), options, providers=providers)
                         for key, name in self.metadata["graphs"].items()}  # fmt: skip
        self.rng = np.random.default_rng(seed)
        self.action_shape = tuple(self.metadata["action_space"]["shape"])
        self.n_tokens = self.metadata["chunk_size"] * self.metadata["action_dim"]  # L = H·D
        steps = self.metadata["steps"]
        self.default_k: int | None = steps.get("default")
        self.k_of_task = {int(t): k for t, k in steps.items() if t != "default"}

    def feed(self, observation: Any) -> tuple[dict[str, np.ndarray], bool]:
        """The graph's observation inputs for a batch, and whether ``observation`` was a single one."""
        space = self.metadata["observation_space"]
        names = self.metadata["inputs"]
        if space["type"] == "Dict":
            keys = [name.removeprefix("obs.") for name in names]
            arrays = [np.asarray(observation[k], dtype=space["spaces"][k]["dtype"]) for k in keys]
            single = arrays[0].shape == tuple(space["spaces"][keys[0]]["shape"])
        else:
            arrays = [np.asarray(observation, dtype=space["dtype"])]
            single = arrays[0].shape == tuple(space["shape"])
        if single:
            arrays = [a[None] for a in arrays]
        return dict(zip(names, arrays, strict=True)), single

    def steps_of(self, inputs: dict[str, np.ndarray]) -> np.ndarray:
        """``(B,)`` ``K`` of each row: the default, or its task's."""
        batch = next(iter(inputs.values())).shape[0]
        if not self.k_of_task:
            return np.full(batch, self.default_k)
        task_slice = self.metadata["task_slice"]
        if task_slice is not None:
            raw = inputs["obs"].reshape(batch, -1)[:, task_slice[0] : task_slice[1]]
        else:
            raw = inputs[f"obs.{self.metadata['task_key']}"].reshape(batch, -1)
        tasks = raw.argmax(axis=-1) if raw.shape[-1] > 1 else np.rint(raw[:, 0]).astype(np.int64)
        ks = [self.k_of_task.get(int(t), self.default_k) for t in tasks]
        missing = sorted({int(t) for t, k in zip(tasks, ks, strict=True) if k is None})
        if missing:
            raise ValueError(f"task ids {missing} have no K in {self.metadata['steps']} and there is no default")
        return np.asarray(ks)

    def run(self, inputs: dict[str, np.ndarray], k: int, deterministic: bool) -> tuple[np.ndarray, np.ndarray]:
        """One graph on a batch of one ``K``: ``(B, L)`` tokens and ``(B, H, D)`` actions."""
        session = self.sessions[f"{k}/{'greedy' if deterministic else 'sampled'}"]
        feed = dict(inputs)
        if not deterministic:  # Gumbel noise (K, B, L, V) for the token draw, (K, B, L) for the position choice
            batch, n_tokens = next(iter(inputs.values())).shape[0], self.n_tokens
            token, choice = self.metadata["noise_inputs"]
            feed[token] = gumbel(self.rng, (k, batch, n_tokens, self.metadata["n_bins"]))
            feed[choice] = gumbel(self.rng, (k, batch, n_tokens))
        tokens, actions = session.run(["tokens", "actions"], feed)
        return tokens, actions

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:  # fmt: skip
        """Action chunks for one observation (``(H, D)``, or the action space's shape) or a batch (``(B, ...)``),
        and ``None`` for the state, as SB3's ``predict`` returns them."""
        inputs, single = self.feed(observation)
        ks = self.steps_of(inputs)
        batch = ks.shape[0]
        actions = np.empty((batch, self.metadata["chunk_size"], self.metadata["action_dim"]), dtype=np.float32)
        for k in np.unique(ks):
            rows = np.flatnonzero(ks == k)
            part = inputs if rows.size == batch else {name: a[rows] for name, a in inputs.items()}
            actions[rows] = self.run(part, int(k), deterministic)[1]
        actions = actions.reshape(batch, *self.action_shape)
        return (actions[0] if single else actions), None
