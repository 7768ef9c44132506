"""Commands whose network traffic stays on loopback: each runs in a network namespace of its own.

Ray (and any server a test or benchmark starts: PostgreSQL) binds to the machine's interface address on these
machines, so tests and benchmarks that start one run it inside ``unshare -n`` with only ``lo`` up (DESIGN.md §7):
there ``ray.init()`` and a multi-node ``ray.cluster_utils.Cluster`` bind to 127.0.0.1, and nothing leaves the
machine. It needs root (or ``CAP_SYS_ADMIN``); :func:`unavailable` says why it cannot run where it cannot.

    run_isolated([sys.executable, "-m", "pytest", "tests/isolated/ray_cases.py"])
    reexec_isolated()  # first line of a benchmark's main(): the script runs again inside a namespace
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from collections.abc import Sequence
from typing import Any

#: set inside the namespace, so that a re-executed script does not re-execute itself again
INSIDE = "SB3_DVLA_LOOPBACK_ONLY"


def isolated(argv: Sequence[str]) -> list[str]:
    """``argv`` wrapped to run in a new network namespace with the loopback interface up."""
    return ["unshare", "--net", "bash", "-c", 'ip link set lo up && exec "$@"', "loopback", *argv]


@functools.cache
def unavailable() -> str | None:
    """Why a private network namespace cannot be made here (``None``: it can)."""
    try:
        done = subprocess.run(isolated(["true"]), capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as err:
        return f"`unshare --net` cannot run ({err}); it needs util-linux and iproute2"
    if done.returncode:
        return f"`unshare --net` failed ({done.stderr.strip() or done.returncode}): it needs root or CAP_SYS_ADMIN"
    return None


def inside() -> bool:
    """Whether this process runs in a namespace that :func:`run_isolated` / :func:`reexec_isolated` made."""
    return os.environ.get(INSIDE) == "1"


def run_isolated(argv: Sequence[str], **kwargs: Any) -> subprocess.CompletedProcess:
    """``subprocess.run(argv)`` inside a private network namespace (``kwargs`` as ``subprocess.run``'s).

    :raises RuntimeError: with :func:`unavailable`'s reason where no namespace can be made.
    """
    if (why := unavailable()) is not None:
        raise RuntimeError(why)
    env = {**os.environ, **kwargs.pop("env", {}), INSIDE: "1"}
    return subprocess.run(isolated(argv), env=env, **kwargs)


def reexec_isolated() -> None:
    """Run this Python script again inside a private network namespace (and never return), unless it runs in one.

    :raises RuntimeError: with :func:`unavailable`'s reason where no namespace can be made.
    """
    if inside():
        return
    if (why := unavailable()) is not None:
        raise RuntimeError(why)
    os.environ[INSIDE] = "1"
    command = isolated([sys.executable, *sys.argv])
    os.execvp(command[0], command)
