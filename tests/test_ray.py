"""Ray: ``RayVecEnv`` on a local Ray and on a two-node cluster, in a private network namespace.

Ray binds to the machine's interface address here, and no test may put traffic on the network (DESIGN.md §7),
so each case file runs as its own ``pytest`` inside ``unshare --net`` with only loopback up
(:mod:`sb3_dvla.loopback`); the cases are in ``tests/ray_cases.py`` and ``tests/ray_cluster_cases.py``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sb3_dvla.loopback import run_isolated, unavailable

HERE = Path(__file__).resolve().parent


def run_cases(name: str, timeout: int = 600, needs: tuple[str, ...] = ("ray",)) -> None:
    """``pytest tests/<name>`` in a private network namespace; fails with its output if a case fails."""
    for module in needs:
        pytest.importorskip(module, reason=f"{module} is not installed (pip install -e '.[dev]')")
    if (why := unavailable()) is not None:
        pytest.skip(f"no private network namespace for Ray here: {why}")
    try:
        done = run_isolated([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", str(HERE / name)],
                            capture_output=True, text=True, timeout=timeout, cwd=HERE.parent)  # fmt: skip
    except subprocess.TimeoutExpired as err:
        pytest.fail(f"{name} ran past {timeout} s:\n{err.stdout}")
    assert done.returncode == 0, f"{name} failed:\n{done.stdout[-6000:]}\n{done.stderr[-3000:]}"


def test_ray_vec_env_on_a_local_ray():
    run_cases("ray_cases.py")


def test_two_node_cluster_env_workers_and_grid():
    run_cases("ray_cluster_cases.py")
