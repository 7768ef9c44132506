"""Run a grid of jobs: local threads, or Ray tasks on a cluster (``rl_results.py --ray``).

A :class:`Job` is a command that trains and evaluates one run and writes its record file (``record``) when it is
done; it resumes from its own checkpoint when it runs again (``sb3-dvla train --checkpoint``). So the runner only
has to run each job whose record is missing, once at a time:

- :func:`run_local`: ``workers`` at a time in this machine's processes (each job a child process);
- :func:`run_on_ray`: each job a Ray task reserving ``num_cpus`` (1 by default), on the cluster at ``address``
  (``"auto"``, ``"host:port"``, or ``None``: a local Ray started here). A task whose worker process or node dies
  is retried by Ray (``max_retries``) on a live node, where the command resumes from its last checkpoint. The
  command's process dies with the task's (``PR_SET_PDEATHSIG``), so a retry never trains beside an orphan.

Records and checkpoints live under the runner's output folder, which every node must see at the same path (NFS,
or a cluster's shared disk), as must the checkout the commands run in. Running a grid again skips every job whose
record exists.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class Job:
    """One run of a grid: ``command`` writes ``record`` when it has finished (``None``: run it even so)."""

    name: str
    command: list[str]
    record: Path | None
    log: Path  #: the command's stdout and stderr (appended)
    cwd: Path
    env: dict[str, str] = field(default_factory=dict)  #: added to the environment
    num_cpus: float = 1.0

    def done(self) -> bool:
        return self.record is not None and self.record.exists()


def _die_with_parent() -> None:
    """In the child, before exec: SIGKILL when the parent (the runner's thread, or the Ray task) dies."""
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def execute(job: Job) -> int:
    """Run ``job``'s command (unless its record exists: 0), its output appended to its log; the return code."""
    if job.done():
        return 0
    job.log.parent.mkdir(parents=True, exist_ok=True)
    with open(job.log, "a") as log:
        return subprocess.call(job.command, stdout=log, stderr=subprocess.STDOUT, cwd=job.cwd,
                               env={**os.environ, **job.env}, preexec_fn=_die_with_parent)  # fmt: skip


def run_local(jobs: Sequence[Job], workers: int, before: Callable[[Job], bool] | None = None) -> dict[str, int]:
    """Each job not done, ``workers`` at a time; ``before(job)`` may veto a launch (False). Return codes by name
    (vetoed and done jobs: absent)."""
    codes: dict[str, int] = {}

    def launch(job: Job) -> None:
        if job.done() or (before is not None and not before(job)):
            return
        codes[job.name] = rc = execute(job)
        print(f"{job.name}: rc {rc}", flush=True)

    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(launch, jobs))
    return codes


def _task(job: Job) -> tuple[str, int, str]:
    """A Ray task's body: the job's command on this node; its name, return code and node id."""
    import ray

    node = str(ray.get_runtime_context().get_node_id())
    marker = job.log.with_suffix(".node")
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(node)  # where the job runs now (a retry overwrites it)
    return job.name, execute(job), node


def run_on_ray(jobs: Sequence[Job], address: str | None = None, max_retries: int = 3) -> dict[str, int]:
    """Each job not done as a Ray task (module docstring); return codes by name, once all have ended.

    :param address: the cluster (``"auto"``, ``"host:port"``) or ``None`` for a local Ray (started and shut down
        here when none runs).
    :param max_retries: retries of a task whose worker or node died.
    """
    import sys

    import ray
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not find benchmarks/
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, logging_level=logging.WARNING)
    try:
        todo = [job for job in jobs if not job.done()]
        remote: Any = ray.remote(_task)
        refs = [remote.options(num_cpus=job.num_cpus, max_retries=max_retries, name=job.name).remote(job)
                for job in todo]  # fmt: skip
        print(f"{len(refs)} jobs submitted to Ray ({len(jobs) - len(todo)} done already)", flush=True)
        codes: dict[str, int] = {}
        pending = list(refs)
        start = time.perf_counter()
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            name, rc, node = ray.get(ready[0])
            codes[name] = rc
            print(f"{name}: rc {rc} on node {node[:8]} ({time.perf_counter() - start:.0f} s)", flush=True)
        return codes
    finally:
        if started:
            ray.shutdown()
