"""benchmarks/inflight.py: an unfinished run's logs travel in a tarball and come back byte for byte; a finished
run (one with a result record) is not packed."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.usefixtures("benchmarks_on_path")


@pytest.fixture()
def inflight():
    import inflight as module

    return module


def test_pack_and_unpack_restore_an_unfinished_run(inflight, tmp_path):
    run = tmp_path / "logs" / "run-s0"
    (run / "checkpoint").mkdir(parents=True)
    (run / "checkpoint" / "checkpoint.pt").write_bytes(bytes(range(256)) * 4)
    (run / "ppo" / "env_1").mkdir(parents=True)
    (run / "ppo" / "env_1" / "0.monitor.csv").write_text("#{}\nr,l,t\n1,2,3\n")
    done = tmp_path / "logs" / "done-s0"
    (done / "checkpoint").mkdir(parents=True)
    (done / "checkpoint" / "checkpoint.pt").write_bytes(b"x")
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "done-s0.json").write_text("{}")
    assert inflight.unfinished(tmp_path) == ["run-s0"]
    assert inflight.pack(tmp_path) == [inflight.pack_path("run-s0", tmp_path)]
    saved = {p.relative_to(run): p.read_bytes() for p in run.rglob("*") if p.is_file()}
    assert not inflight.unpack("run-s0", tmp_path)  # its logs are still there: nothing to do
    shutil.rmtree(tmp_path / "logs")
    assert inflight.saved("run-s0", tmp_path) and not inflight.saved("new-s0", tmp_path)  # the tarball counts
    assert inflight.unpack("run-s0", tmp_path)
    assert {p.relative_to(run): p.read_bytes() for p in run.rglob("*") if p.is_file()} == saved
    inflight.discard("run-s0", tmp_path)
    assert not inflight.pack_path("run-s0", tmp_path).exists() and not inflight.unpack("run-s0", tmp_path)
    assert inflight.saved("run-s0", tmp_path)  # its checkpoint, unpacked


def test_the_benchmarks_name_the_checkpoint_file_as_resumable_writes_it(tmp_path):
    from common import checkpoint_file, checkpoint_folder

    from sb3_dvla.callbacks.resume import Resumable

    assert checkpoint_file(tmp_path) == Resumable(checkpoint_folder(tmp_path)).file


def test_a_run_counts_as_running_only_while_a_process_of_it_lives(inflight, tmp_path, monkeypatch):
    """``rl_results.running``: the PID in ``logs/<run>/running.pid`` must be alive *and* name the run on its command
    line, so a stale file (a killed job, a tarball from another machine, a reused PID) blocks nothing."""
    import subprocess
    import time

    import rl_results
    from experiments import Run

    monkeypatch.setattr(rl_results, "OUT", tmp_path)
    run = Run("hl-x-s0", "hl-x", "sb3_dvla/TargetChunk-v0", 0, 512)
    assert rl_results.running(run) is None  # no file
    rl_results.run_dir(run).mkdir(parents=True)
    job = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "--job", run.name])
    for _ in range(200):  # until the child has exec'd (before, /proc shows the forked parent's command line)
        if run.name.encode() in Path(f"/proc/{job.pid}/cmdline").read_bytes():
            break
        time.sleep(0.05)
    try:
        (rl_results.run_dir(run) / "running.pid").write_text(str(job.pid))
        assert rl_results.running(run) == job.pid
        other = Run("hl-y-s0", "hl-y", run.env_id, 0, 512)
        rl_results.run_dir(other).mkdir(parents=True)
        (rl_results.run_dir(other) / "running.pid").write_text(str(job.pid))  # alive, but another run's process
        assert rl_results.running(other) is None
    finally:
        job.kill()
        job.wait()
    assert rl_results.running(run) is None  # the process is gone
