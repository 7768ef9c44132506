"""The JSON written next to exported graphs: what a runner needs to use them without the model zip.

Everything here is plain data (numbers, strings, lists), so a runner in any language can read it: the
observation and action spaces, the chunk layout ``(H, D)``, the token bins (``low``, ``width``, ``V``), the
denoising steps (one ``K``, or a task -> ``K`` map and where the task id sits in the observation), the graph file
of each ``(K, decode)`` and the graph's input and output names.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

METADATA_FILE = "dvla_export.json"
FORMAT_VERSION = 1
NOISE_INPUTS = ("token_noise", "choice_noise")  #: the sampled graphs' inputs after the observation's


def space_record(space: spaces.Space) -> dict[str, Any]:
    """A Box (shape, dtype, bounds) or a Dict of Boxes as plain data.

    :raises ValueError: for a space the export does not handle (it names the supported ones).
    """
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {key: space_record(sub) for key, sub in space.spaces.items()}}
    if isinstance(space, spaces.Box):
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "low": np.asarray(space.low).tolist(), "high": np.asarray(space.high).tolist()}  # fmt: skip
    raise ValueError(f"export handles Box and Dict-of-Box observation spaces, got {space!r}")


@dataclass
class ExportMetadata:
    """What :func:`sb3_dvla.export.export_policy` wrote (``dvla_export.json``)."""

    observation_space: dict[str, Any]
    action_space: dict[str, Any]
    chunk_size: int  #: H
    action_dim: int  #: D
    n_bins: int  #: V
    bin_low: list[float]  #: (L,) lower bound of bin 0 per token, float64
    bin_width: list[float]  #: (L,) bin width per token, float64
    steps: dict[str, int]  #: task id (a string) or "default" -> K
    task_slice: list[int] | None  #: (start, stop) of the one-hot task block of a Box observation
    task_key: str  #: the Dict key of the task id
    temperature: float
    choice_temperature: float
    confidence: str
    graphs: dict[str, str]  #: "<K>/greedy", "<K>/sampled" -> file name
    inputs: list[str]  #: the observation inputs' names, in order (the sampled graphs add the noise inputs)
    format: str  #: "onnx" or "torchscript"
    opset: int | None  #: the ONNX opset (None for TorchScript)
    source: str = ""  #: the zip it was exported from
    version: int = FORMAT_VERSION
    noise_inputs: list[str] = field(default_factory=lambda: list(NOISE_INPUTS))

    @property
    def n_tokens(self) -> int:
        return self.chunk_size * self.action_dim

    def ks(self) -> list[int]:
        """The distinct ``K`` in use, ascending."""
        return sorted(set(self.steps.values()))

    def save(self, folder: str | Path) -> Path:
        path = Path(folder) / METADATA_FILE
        path.write_text(json.dumps(asdict(self), indent=1))
        return path

    @classmethod
    def load(cls, folder: str | Path) -> ExportMetadata:
        """:raises FileNotFoundError: naming the file, if the folder has no export."""
        path = Path(folder) / METADATA_FILE
        if not path.exists():
            raise FileNotFoundError(f"no {METADATA_FILE} in {folder}: export a model with sb3-dvla export first")
        data = json.loads(path.read_text())
        if data.get("version") != FORMAT_VERSION:
            raise ValueError(f"{path} has export format {data.get('version')}, this runner reads {FORMAT_VERSION}")
        return cls(**data)
