"""Export a trained ``DVLAPolicy`` to ONNX or TorchScript, and run an ONNX export with numpy and onnxruntime.

- :func:`export_policy` (``sb3-dvla export MODEL.zip --format onnx|torchscript --out DIR``): one graph per ``K``
  and decode (greedy; sampled with its Gumbel noise as inputs), raw observation in, raw action chunk out, and
  ``dvla_export.json`` (:class:`ExportMetadata`).
- :class:`OnnxPolicy` (``sb3_dvla/export/runner.py``, numpy and onnxruntime only): ``predict`` like SB3's.
- :func:`package_for_hub`: an rl-zoo / Hugging Face Hub model folder, up to the upload.
"""

from __future__ import annotations

from typing import Any

from sb3_dvla.export.exporter import FORMATS, export_policy, load_dvla
from sb3_dvla.export.metadata import METADATA_FILE, ExportMetadata

__all__ = ["FORMATS", "METADATA_FILE", "ExportMetadata", "OnnxPolicy", "export_policy", "load_dvla"]


def __getattr__(name: str) -> Any:
    """``OnnxPolicy`` is imported on first use: onnxruntime is needed only to run an export."""
    if name == "OnnxPolicy":
        from sb3_dvla.export.runner import OnnxPolicy

        return OnnxPolicy
    raise AttributeError(name)
