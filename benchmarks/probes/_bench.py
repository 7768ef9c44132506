"""Put ``benchmarks/`` on ``sys.path`` for a probe run as ``python benchmarks/probes/<probe>.py``: the probes import
the shared scripts (``common``, ``experiments``, ...) as top-level modules, as the scripts beside them do."""

import sys
from pathlib import Path

BENCHMARKS = str(Path(__file__).resolve().parents[1])
if BENCHMARKS not in sys.path:
    sys.path.insert(0, BENCHMARKS)
