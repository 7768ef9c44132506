"""RL results: SFT -> trajectory-level PPO through `sb3-dvla train` (rl-zoo3), against a Gaussian PPO baseline.

The runs are data, in ``benchmarks/experiments.py`` (:data:`experiments.GROUPS`); this script trains and evaluates
them and writes the reports (``benchmarks/report_rl.py``).

Every run is one `sb3-dvla train` call (the rl-zoo3 trainer with zoo_configs/ppo.yml or ppo_gaussian.yml), then the
shared harness on the final model. Runs execute as separate processes, ``--workers`` at a time, one torch thread
each; a run whose result JSON exists is skipped (re-running resumes).

Protocol:
- DVLA runs: ``zoo_configs/ppo.yml`` recipe (sparse 0/1 success reward, chunk 8, V = 64, 8 envs, 512 decisions per
  update, 1 epoch, AdamW β (0.9, 0.95) ε 1e-8 wd 0.01, actor lr 3e-5, value lr 2e-3, clip 0.2, value clip 0.2,
  grad clip 1.0, 5 critic warm-up updates), started from the committed SFT zips with ``--sft``; ``-n`` decisions.
- One-task runs on ``sb3_dvla/MetaWorld-push-v3`` (``mt1``, ``mt1long``) start from its 10-demo SFT zip with K = 2.
  The ``-critic*`` and ``-replay`` groups add an MLP value head ``(256, 256)`` and 4 epochs of minibatch 128 with
  ``target_kl`` 0.02 (``CRITIC``); ``mt1long`` doubles the budget (160k decisions ≈ 1.27M simulator steps) with
  ``gae_lambda`` 1 and 20 warm-up updates (``-critic-lam1``) or 2048-decision updates with ``target_kl`` 0.01
  (``-critic-kl``); ``-critic-kl-replay`` adds ``ValueReplay`` over 16 rollouts. They are evaluated on 200
  episodes.
- Gaussian baseline: ``zoo_configs/ppo_gaussian.yml`` (``MlpPolicy`` / ``MultiInputPolicy``, unchunked env, from
  scratch) with ``reward`` dense or sparse, for about the simulator steps the DVLA runs used.
- Resumable runs (``--checkpoint``) also save their final policy, without the optimizer state, as
  ``benchmarks/results/rl/models/<run>.zip`` (committed, about 0.4 MB; ``logs/`` is not), the start of any
  continuation of them.
- An unfinished resumable run packed by ``benchmarks/inflight.py pack`` (its ``logs/`` folder as a committed
  tarball) is unpacked before it launches on a checkout without its ``logs/``, so it resumes there. Runs with
  progress to resume (a checkpoint or a tarball) are launched before the others.
- Headline runs (``--only headline``, issue 13; ``experiments.headline_groups``, page ``report_headline.py``): the
  paper-group recipe from the ``sb3-dvla sft`` defaults zips (MT10 10 / 50 demos at K = 1, 2, hybrid; Fetch;
  trajectory vs final-step on push-v3 / pick-place-v3 pinned in MT10) and the Gaussian baselines (from scratch,
  dense and sparse reward; from the BC anchor), resumable; each DVLA run also records its SFT start's rows on the
  same evaluation episodes (``benchmarks/sft_pairs.py``). They launch in ``experiments.headline_rank`` order: the
  DVLA and BC-Gaussian groups at seeds 0 and 1, the from-scratch Gaussians at seed 0, seed 2, then the
  from-scratch Gaussians at seeds 1 and 2.
- Evaluation: ``sb3_dvla.evaluation`` on the evaluation seed pool (held out from training's pool), ``--episodes``
  per task (a run's ``eval_episodes`` where set), 10 parallel envs, seed 0, each model's own K per task; success =
  first success within the 500 (Meta-World) / 50 (Fetch) step episode. Both greedy (deterministic) and sampled
  decoding are evaluated, on the same episodes. SFT rows of MT10 and FetchPickAndPlace come
  from benchmarks/results/sft (same harness and protocol).

    python benchmarks/rl_results.py [--workers 2]
        [--only mt10,mt1,mt1sweep,mt1long,fetch,ablation,gaussian,variant,scale,continue,compare,headline]
        [--seeds 0,1,2] [--names RUN,...]
    python benchmarks/rl_results.py --only scale,continue --chain RUN[,RUN] --out DIR   # and the runs they start from
    python benchmarks/rl_results.py --workers 2 --only scale,continue --chain selected --out benchmarks/results/reruns
    python benchmarks/rl_results.py --report          # tables + curves from what has run
    python benchmarks/rl_results.py --names RUN --reevaluate  # evaluate a trained run again (training is kept)
    python benchmarks/rl_results.py --only headline --ray auto  # each run a Ray task on the running cluster
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from common import RL_RESULTS, ROOT  # benchmarks/common.py
from experiments import (  # benchmarks/experiments.py
    SELECTED,
    Run,
    chain,
    committed_model,
    final_model,
    resumed_episodes,
    run_folders,
    runs,
    start_of,
)
from grid import Job, run_local, run_on_ray  # benchmarks/grid.py
from inflight import discard, saved, unpack  # benchmarks/inflight.py
from report_tables import CURVE_WINDOW, save_run_curves  # benchmarks/report_tables.py
from sft_pairs import sft_rows_for  # benchmarks/sft_pairs.py

from sb3_dvla.evaluation import MODES

OUT = RL_RESULTS


def evaluated(path: Path) -> bool:
    """Whether a result file exists with rows for every evaluation mode."""
    return path.exists() and set(MODES) <= {r["mode"] for r in json.loads(path.read_text())["rows"]}


def run_dir(run: Run) -> Path:
    return OUT / "logs" / run.name


def running(run: Run) -> int | None:
    """The PID of a live ``--job`` process of ``run`` (its ``running.pid`` file, and a process of that PID whose
    command line names the run), else None: two orchestrators on one checkout must not train the same run into the
    same folders. A stale file (a killed job, or one unpacked on another machine) names no such process."""
    try:
        pid = int((run_dir(run) / "running.pid").read_text())
        command = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except (FileNotFoundError, ValueError):  # no file, or no process of that PID (no /proc entry)
        return None
    return pid if run.name.encode() in command else None


def execute(run: Run, episodes: int) -> dict:
    """Train (through `sb3-dvla train`), then evaluate the final model; returns the result record."""
    import torch as th
    from stable_baselines3 import PPO

    from sb3_dvla import DVLAPolicy
    from sb3_dvla.cli import main as cli
    from sb3_dvla.data.views import VIEW_KEYS
    from sb3_dvla.evaluation import TaskUnit, evaluate_model, evaluate_units, task_units

    th.set_num_threads(1)
    log_dir = run_dir(run)
    previous = OUT / "runs" / f"{run.name}.json"
    if previous.exists():  # trained already: evaluate again only (e.g. with more modes)
        train_s = json.loads(previous.read_text())["train_seconds"]
    else:
        start = time.perf_counter()
        cli(["train", *run.train_args(log_dir)])
        train_s = time.perf_counter() - start
    # a resumed run (--checkpoint) continues in new rl-zoo folders ..._2, ...: the model is the last one's
    folders = run_folders(run.name, OUT)
    path = final_model(run.name, OUT)
    folder = path.parent
    model = PPO.load(path, device="cpu")
    start = time.perf_counter()
    eval_kwargs: dict[str, Any] = dict(modes=MODES, n_envs=10, seed=0)
    view = {k: ast.literal_eval(v) for k, v in run.env_kwargs.items() if k in VIEW_KEYS}
    if view:  # a pixel / instruction run: evaluated in the observation mode it trained in
        eval_kwargs["env_kwargs"] = view
    fixed = run.env_kwargs.get("fixed_task")
    units = [TaskUnit(run.env_id, int(fixed))] if fixed is not None else task_units([run.env_id])
    if isinstance(model.policy, DVLAPolicy):  # each task decodes with the model's own K
        rows = evaluate_model(model, units, None, run.eval_episodes or episodes, **eval_kwargs)
    else:  # Gaussian baseline, on the env it trained on (unchunked, or chunked when BC-initialised); K: 0
        chunk = str(run.env_kwargs.get("chunk_size", 8))
        chunk_size = None if chunk == "None" else int(chunk)
        rows = evaluate_units(
            lambda _k: model, units, [0], run.eval_episodes or episodes, chunk_size=chunk_size, **eval_kwargs
        )
    # the SFT start on the same episodes (paired differences): published, stored, or evaluated now
    origin = start_of(asdict(run))
    sft_rows = sft_rows_for(ROOT / origin[1], rows, OUT / "sft_pairs") if origin and run.paired_sft else []
    eval_s = time.perf_counter() - start
    if run.resumable:  # keep the policy (not the optimizer state) in git: a continuation can start from it
        model.policy.optimizer.state.clear()
        model.save(committed_model(run.name, OUT))
    episodes_frame = resumed_episodes(run.name, folders[: folders.index(folder) + 1], OUT)
    return dict(
        run=asdict(run),
        train_seconds=round(train_s, 1),  # this process only; a resumed run's sum is train_wall_seconds
        train_wall_seconds=round(float(episodes_frame["t"].iloc[-1]), 1),
        eval_seconds=round(eval_s, 1),
        decisions=run.timesteps,
        sim_steps=int(episodes_frame["env_steps"].iloc[-1]),
        train_episodes=len(episodes_frame),
        train_success_last100=float(episodes_frame["is_success"].tail(100).mean()),
        rows=[asdict(r) for r in rows],
        **({"sft_rows": [asdict(r) for r in sft_rows]} if sft_rows else {}),
        log_folder=str(folder.relative_to(OUT)),
    )


def chain_ends(spec: str) -> list[str]:
    """The runs ``--chain`` names: comma separated, or ``"selected"`` for :data:`experiments.SELECTED`."""
    return list(SELECTED) if spec == "selected" else spec.split(",")


def chains(spec: str) -> list[str]:
    """The runs of ``--chain``: each named run's :func:`experiments.chain`, in order."""
    return [name for run in chain_ends(spec) for name in chain(run)]


def select(
    table: list[Run], names: list[str] | None, scale: float, resumable: bool = False
) -> tuple[list[Run], list[str]]:
    """The runs of ``table`` named in ``names`` (all of them when None), in that order, with budgets times
    ``scale`` (and all ``resumable`` if asked, for a chain that outlasts a session); and the names not (yet) in
    ``table``: continuations whose start has not finished, which a later call finds once it has (so ``--names``
    can list a whole chain, start first)."""
    by_name = {r.name: r for r in table}
    chosen = [by_name[n] for n in names if n in by_name] if names is not None else table
    for run in chosen:
        run.timesteps = max(512, int(run.timesteps * scale))
        run.resumable = run.resumable or resumable
    return chosen, [n for n in names or [] if n not in by_name]


def main() -> None:
    global OUT
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--only", default="mt10,mt1,mt1long,fetch,ablation,gaussian,variant")
    parser.add_argument("--job", default=None, help=argparse.SUPPRESS)  # internal: run one job in this process
    parser.add_argument("--report", action="store_true", help="only write the tables and curves")
    parser.add_argument("--names", default=None, help="only these runs, in this order (comma separated)")
    parser.add_argument("--chain", default=None, help="continuation runs (comma separated, or 'selected': "
                        "experiments.SELECTED) and every run each starts from, in order")  # fmt: skip
    parser.add_argument(
        "--reevaluate", action="store_true", help="evaluate trained runs again (e.g. to add per-episode outcomes)"
    )
    parser.add_argument("--scale", type=float, default=1.0, help="multiply every budget (a smoke run: 0.02)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "rl"))
    parser.add_argument("--ray", nargs="?", const="local", default=None, help="run the runs as Ray tasks "
                        "(benchmarks/grid.py): 'local' (a Ray started here), 'auto' or a head's host:port; --out and "
                        "this checkout must be at the same path on every node")  # fmt: skip
    args = parser.parse_args()
    OUT = Path(args.out).resolve()
    seeds, only = [int(s) for s in args.seeds.split(",")], set(args.only.split(","))
    names = chains(args.chain) if args.chain else args.names.split(",") if args.names else None
    table, waiting = select(runs(seeds, only, OUT), names, args.scale, resumable=bool(args.chain))
    (OUT / "runs").mkdir(parents=True, exist_ok=True)
    if args.job:
        run = next(r for r in table if r.name == args.job)
        run_dir(run).mkdir(parents=True, exist_ok=True)
        (run_dir(run) / "running.pid").write_text(str(os.getpid()))
        try:
            record = execute(run, args.episodes)
        finally:
            (run_dir(run) / "running.pid").unlink(missing_ok=True)
        (OUT / "runs" / f"{run.name}.json").write_text(json.dumps(record, indent=1))
        discard(run.name, OUT)  # a packed unfinished state of it is obsolete
        save_run_curves(OUT, run.name, CURVE_WINDOW)  # committed (logs/ is not): its figures' curves, after the record
        return
    if not args.report:

        def wanted(run: Run) -> bool:
            return args.reevaluate or not evaluated(OUT / "runs" / f"{run.name}.json")

        todo = [r for r in table if wanted(r)]
        todo.sort(key=lambda r: not saved(r.name, OUT))  # runs with progress to resume first, else in order
        print(f"{len(todo)} runs to do: {[r.name for r in todo]}", flush=True)

        def job(run: Run) -> Job:
            cmd = [sys.executable, __file__, "--job", run.name, "--episodes", str(args.episodes), "--seeds",
                   args.seeds, "--only", args.only, "--scale", str(args.scale), "--out", str(OUT),
                   *(["--chain", args.chain] if args.chain else [])]  # fmt: skip
            record = OUT / "runs" / f"{run.name}.json"  # a run wanted with a record: evaluated again (None)
            return Job(run.name, cmd, None if record.exists() else record, run_dir(run) / "job.log", ROOT,
                       {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})  # fmt: skip

        def before(job: Job) -> bool:
            run = next(r for r in table if r.name == job.name)
            if not wanted(run):
                print(f"{run.name}: done meanwhile (another orchestrator), skipped", flush=True)
                return False
            if pid := running(run):
                print(f"{run.name}: being trained by process {pid} (another orchestrator), skipped", flush=True)
                return False
            if unpack(run.name, OUT):  # a run packed by benchmarks/inflight.py on another checkout
                print(f"{run.name}: restored logs/ from its in-flight tarball", flush=True)
            run_dir(run).mkdir(parents=True, exist_ok=True)
            return True

        def launch_all(chosen: list[Run]) -> None:
            jobs = [job(r) for r in chosen]
            if args.ray is None:
                run_local(jobs, args.workers, before)
                return
            # the checks (and unpacking in-flight tarballs onto the shared --out) here, once
            run_on_ray([j for j in jobs if before(j)], None if args.ray == "local" else args.ray)

        launch_all(todo)
        while waiting:  # a chain: the continuations whose start has just finished, until none is left
            table, still = select(runs(seeds, only, OUT), waiting, args.scale, resumable=bool(args.chain))
            if len(still) == len(waiting):
                raise SystemExit(f"no start finished for {still}: not in the --only sets, or a start failed")
            waiting = still
            print(f"{len(table)} continuations now startable: {[r.name for r in table]}", flush=True)
            launch_all([r for r in table if wanted(r)])
    if args.chain:  # each finished chain's last model once on the test pool (test_pool.py), not this root's tables
        from test_pool import evaluate_runs  # benchmarks/test_pool.py

        evaluate_runs([run for run in chain_ends(args.chain) if (OUT / "runs" / f"{run}.json").exists()], OUT)
        return
    from report_headline import write_headline_report  # benchmarks/report_headline.py
    from report_rl import write_report  # benchmarks/report_rl.py
    from report_scale import write_scale_report  # benchmarks/report_scale.py

    only = set(args.only.split(","))
    if only == {"headline"}:
        write_headline_report(OUT)
    elif only == {"bctune"}:
        from report_bc_tune import write_bc_tune_report  # benchmarks/report_bc_tune.py

        write_bc_tune_report(OUT)
    else:
        write_scale_report(OUT) if only <= {"scale", "continue", "compare"} else write_report(OUT)


if __name__ == "__main__":
    main()
