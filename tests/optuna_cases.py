"""rl-zoo's Optuna search with the DVLA sampler, shared by worker processes, on a journal file and on a PostgreSQL
server started here: run by ``tests/test_ray.py``'s sibling ``tests/test_tuning.py`` inside a private network
namespace (not collected by a plain ``pytest`` run)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from sb3_dvla.loopback import inside
from sb3_dvla.tuning import CLIP_RANGES, DENOISING_STEPS, LEARNING_RATE, TEMPERATURE

ROOT = Path(__file__).resolve().parents[1]
PORT = 54329


def worker(storage: str, trials: int, seed: int, tmp: Path, steps: int = 512) -> list[str]:
    """One search worker: ``sb3-dvla train -optimize`` on TargetChunk (random sampler, no pruning)."""
    return [sys.executable, "-m", "sb3_dvla.cli", "train", "--env", "sb3_dvla/TargetChunk-v0", "-optimize",
            "--n-trials", str(trials), "-n", str(steps), "--storage", storage, "--study-name", "dvla",
            "--eval-episodes", "2", "--n-evaluations", "1", "--sampler", "random", "--pruner", "none",
            "--seed", str(seed), "-f", str(tmp / f"logs{seed}")]  # fmt: skip


def load(storage: str) -> optuna.Study:
    backend = (optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage))
               if storage.endswith(".log") else storage)  # fmt: skip
    return optuna.load_study(study_name="dvla", storage=backend)


def two_workers_share(storage: str, tmp: Path) -> None:
    """Two processes, 2 trials each, one study: 4 finished trials, numbers 0-3, each with its own worker."""
    procs = [subprocess.Popen(worker(storage, 2, seed, tmp), cwd=tmp, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True) for seed in (1, 2)]  # fmt: skip
    outputs = [p.communicate(timeout=400)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), "\n".join(o[-3000:] for o in outputs)
    assert all("sb3_dvla.tuning: rl-zoo's --optimize samples DVLA settings" in o for o in outputs)
    trials = load(storage).get_trials(deepcopy=False)
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]
    assert all(t.state == TrialState.COMPLETE for t in trials)
    assert len({t.user_attrs["worker"] for t in trials}) == 2  # both workers ran trials
    for t in trials:  # the DVLA sampler's space
        assert LEARNING_RATE[0] <= t.params["learning_rate"] <= LEARNING_RATE[1]
        assert t.params["clip_range"] in CLIP_RANGES and t.params["denoising_steps"] in DENOISING_STEPS
        assert TEMPERATURE[0] <= t.params["temperature"] <= TEMPERATURE[1]


def killed_worker_fails_its_trial(storage: str, tmp: Path) -> None:
    """A worker killed mid-trial leaves a running trial; the next worker's trial fails it, and the study goes on."""
    slow = subprocess.Popen(worker(storage, 1, 3, tmp, steps=100_000), cwd=tmp, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            if load(storage).get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
                break
        except KeyError:  # the study does not exist yet
            pass
        time.sleep(0.5)
    os.killpg(slow.pid, signal.SIGKILL)
    slow.wait()
    done = subprocess.run(worker(storage, 1, 4, tmp), cwd=tmp, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:]
    assert "worker has exited: failed" in done.stdout
    states = [t.state for t in sorted(load(storage).get_trials(deepcopy=False), key=lambda t: t.number)]
    assert states == [TrialState.FAIL, TrialState.COMPLETE]


@pytest.fixture(scope="module", autouse=True)
def isolated() -> None:
    assert inside(), "run through tests/test_tuning.py (a private network namespace)"


def test_two_workers_share_a_journal_study(tmp_path):
    two_workers_share(str(tmp_path / "study.log"), tmp_path)


def test_killed_worker_on_a_journal_study(tmp_path):
    killed_worker_fails_its_trial(str(tmp_path / "study.log"), tmp_path)


@pytest.fixture
def postgres() -> Iterator[str]:
    """A PostgreSQL server of its own (initdb in a temporary folder, 127.0.0.1:54329, run as the ``postgres``
    user), stopped after the test; skipped, saying why, where it cannot start."""
    missing = [tool for tool in ("initdb", "pg_ctl", "createdb", "runuser") if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"PostgreSQL cannot start here: {', '.join(missing)} not found (apt-get install postgresql)")
    pytest.importorskip("psycopg", reason="Optuna's PostgreSQL storage needs psycopg (pip install -e '.[tune]')")
    data = Path(tempfile.mkdtemp(prefix="sb3_dvla_pg_"))  # under /tmp: pytest's folders are root's only
    shutil.chown(data, "postgres")
    as_postgres = ["runuser", "-u", "postgres", "--"]
    steps = [
        [*as_postgres, "initdb", "-D", str(data), "-A", "trust", "-U", "postgres"],
        [*as_postgres, "pg_ctl", "-D", str(data), "-w", "-l", str(data / "server.log"), "-o",
         f"-c listen_addresses=127.0.0.1 -p {PORT} -k {data}", "start"],
        [*as_postgres, "createdb", "-h", "127.0.0.1", "-p", str(PORT), "-U", "postgres", "dvla"],
    ]  # fmt: skip
    for step in steps:
        done = subprocess.run(step, capture_output=True, text=True, timeout=120)
        if done.returncode:
            subprocess.run([*as_postgres, "pg_ctl", "-D", str(data), "stop", "-m", "immediate"], capture_output=True)
            shutil.rmtree(data, ignore_errors=True)
            pytest.skip(f"PostgreSQL cannot start here: `{' '.join(step[4:6])}` failed: {done.stderr.strip()[-500:]}")
    yield f"postgresql://postgres@127.0.0.1:{PORT}/dvla"
    subprocess.run([*as_postgres, "pg_ctl", "-D", str(data), "stop", "-m", "fast"], capture_output=True, timeout=60)
    shutil.rmtree(data, ignore_errors=True)


def test_two_workers_share_a_postgres_study(postgres, tmp_path):
    two_workers_share(postgres, tmp_path)


def test_killed_worker_on_a_postgres_study(postgres, tmp_path):
    killed_worker_fails_its_trial(postgres, tmp_path)
