"""Export a ``DVLAPolicy`` zip: one graph per ``K`` and decode, and the JSON a runner reads.

For each ``K`` the policy uses (one, or every ``K`` of a per-task map) it writes the greedy decode
``<K>-greedy.<ext>`` and the sampled decode ``<K>-sampled.<ext>`` (:class:`FixedStepsDecoder`), with a dynamic
batch axis, and ``dvla_export.json`` (:class:`ExportMetadata`). ONNX goes through ``torch.onnx.export``'s
TorchScript-based exporter (``dynamo=False``): the ``torch.export`` path rejected the dynamic batch axis of this
graph with torch 2.13. TorchScript is ``torch.jit.trace``.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_dvla.export.graph import FixedStepsDecoder, observation_keys
from sb3_dvla.export.metadata import NOISE_INPUTS, ExportMetadata, space_record

Format = Literal["onnx", "torchscript"]
FORMATS: tuple[str, ...] = ("onnx", "torchscript")
EXTENSIONS = {"onnx": "onnx", "torchscript": "pt"}
DEFAULT_OPSET = 18
DECODES = {"greedy": True, "sampled": False}  #: decode name -> deterministic
OUTPUTS = ["tokens", "actions"]


def load_dvla(model: Any) -> Any:
    """``model`` itself (an SB3 algorithm), or the zip at that path loaded with ``PPO.load``; it must hold a
    ``DVLAPolicy``.

    :raises FileNotFoundError: for a missing zip.
    :raises ValueError: naming what is supported, for any other policy.
    """
    from stable_baselines3 import PPO

    from sb3_dvla.policy import DVLAPolicy

    if isinstance(model, str | Path):
        if not Path(model).exists():
            raise FileNotFoundError(f"no model zip at {model}")
        model = PPO.load(model, device="cpu")
    policy = getattr(model, "policy", None)
    if not isinstance(policy, DVLAPolicy):
        raise ValueError(f"export supports models whose policy is a DVLAPolicy (PPO('DVLAPolicy', ...) or a zip of "
                         f"one), got {type(policy).__name__}: for SB3's own policies see SB3's export guide "
                         "(https://stable-baselines3.readthedocs.io/en/master/guide/export.html)")  # fmt: skip
    return model


def example_observation(space: spaces.Space, batch: int = 2) -> list[th.Tensor]:
    """Tensors of a batch of the space's samples, one per graph input (the export traces with them)."""
    keys = observation_keys(space)
    subspaces = [space] if keys is None else [space.spaces[k] for k in keys]  # type: ignore[attr-defined]
    out = []
    for sub in subspaces:
        sub.seed(0)
        out.append(th.as_tensor(np.stack([sub.sample() for _ in range(batch)])))
    return out


def input_names(space: spaces.Space) -> list[str]:
    """``["obs"]`` for a Box, ``["obs.<key>", ...]`` for a Dict."""
    keys = observation_keys(space)
    return ["obs"] if keys is None else [f"obs.{k}" for k in keys]


def _write_graph(graph: FixedStepsDecoder, path: Path, fmt: str, obs_names: list[str], opset: int) -> None:
    obs = example_observation(graph.policy.observation_space)
    noise = [] if graph.deterministic else list(graph.draw_noise(obs[0].shape[0]))
    args = tuple(obs + noise)
    if fmt == "torchscript":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # TracerWarnings about Python ints that are constant for a fixed K
            th.jit.trace(graph, args, check_trace=False).save(str(path))
        return
    noise_names = [] if graph.deterministic else list(NOISE_INPUTS)
    axes = {name: {0: "batch"} for name in obs_names + OUTPUTS} | {name: {1: "batch"} for name in noise_names}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript-based exporter's deprecation and tracer warnings
        th.onnx.export(graph, args, str(path), input_names=obs_names + noise_names, output_names=OUTPUTS,
                       dynamic_axes=axes, opset_version=opset, dynamo=False)  # fmt: skip


def export_policy(model: Any, out: str | Path, fmt: Format = "onnx", opset: int = DEFAULT_OPSET) -> ExportMetadata:
    """Write the graphs of ``model`` (an SB3 model or a zip path) and their metadata into the folder ``out``.

    :raises ValueError: for a policy that is not a ``DVLAPolicy``, an unknown format, or an unsupported space.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}: choose one of {list(FORMATS)}")
    source = str(model) if isinstance(model, str | Path) else ""
    policy = load_dvla(model).policy
    policy.set_training_mode(False)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    observation = space_record(policy.observation_space)
    steps = policy.steps
    spec = steps.to_spec()
    step_map = {"default": spec} if isinstance(spec, int) else {str(k): v for k, v in spec.items()}
    obs_names = input_names(policy.observation_space)
    graphs = {}
    for k in sorted(set(step_map.values())):
        for decode, deterministic in DECODES.items():
            name = f"{k}-{decode}.{EXTENSIONS[fmt]}"
            _write_graph(FixedStepsDecoder(policy, k, deterministic).eval(), out / name, fmt, obs_names, opset)
            graphs[f"{k}/{decode}"] = name
    tokenizer = policy.tokenizer
    metadata = ExportMetadata(
        observation_space=observation, action_space=space_record(policy.action_space),
        chunk_size=tokenizer.chunk_size, action_dim=tokenizer.action_dim, n_bins=tokenizer.n_bins,
        bin_low=tokenizer.low.reshape(-1).tolist(), bin_width=tokenizer.bin_width.reshape(-1).tolist(),
        steps=step_map, task_slice=list(steps.task_slice) if steps.task_slice else None, task_key=steps.task_key,
        temperature=policy.temperature, choice_temperature=policy.choice_temperature,
        confidence=str(policy.confidence), graphs=graphs, inputs=obs_names, format=fmt,
        opset=opset if fmt == "onnx" else None, source=source,
    )  # fmt: skip
    metadata.save(out)
    return metadata
