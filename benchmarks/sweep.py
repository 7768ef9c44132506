"""Issue 46's real sweep: rl-zoo's optimizer with the DVLA sampler (``sb3_dvla/tuning.py``) on push-v3 from its
10-demo SFT, then its best trial against the paper-group recipe on the test pool.

**Search** (this script): ``--trials`` trials of ``--decisions`` decisions each, ``sb3-dvla train -optimize`` on
``sb3_dvla/MetaWorld-push-v3`` from ``sft/defaults/MetaWorld-push-v3-10demos.zip`` with the paper-group recipe as
the entry the sampler overrides (learning rate, clip range, K, rollout temperature, group size, critic warm-up),
EnvPool's simulator (``--vec-env envpool``, 16 envs), a TPE sampler seeded 0 (its first ``--startup`` trials
random), rl-zoo's median pruner; each trial is scored by rl-zoo's ``TrialEvalCallback`` on ``--eval-episodes``
greedy episodes of the **validation** pool at each of ``--n-evaluations`` evaluations (the last one is the trial's
value: its success rate). rl-zoo runs trials unseeded. The study is a journal file committed with the results
(``results/sweep/push-sft10/study.log``); run the script again to resume it: finished trials stay, a trial cut
off is failed (``sb3_dvla.tuning.fail_dead_workers``), and the search goes on until ``--trials`` trials have
finished (complete or pruned).

**Compare**: ``rl_results.py --only sweep`` trains ``sweep-push-best`` (the best trial's settings, read from
``results/sweep.json``) and ``sweep-push-recipe`` (the paper-group recipe) at the same budget on EnvPool, seeds
0-2; ``test_pool.py --names sweep-push-best-s0,...`` evaluates each once on the test pool (10 envs, seed 0: every
model meets the same episodes), and ``--report`` pairs them seed by seed (``paired_difference``).

    MUJOCO_GL=egl python benchmarks/sweep.py [--trials 16] [--decisions 131072]
    python benchmarks/sweep.py --report          # the record and page from the study and the test-pool records

Writes ``benchmarks/results/sweep.{json,md}``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from typing import Any

from common import RESULTS, ROOT, cli_command, machine, publish  # benchmarks/common.py

ENV = "sb3_dvla/MetaWorld-push-v3"
SFT = RESULTS / "sft" / "defaults" / "MetaWorld-push-v3-10demos.zip"
STUDY_DIR = RESULTS / "sweep" / "push-sft10"
STUDY, STUDY_NAME = STUDY_DIR / "study.log", "push-sft10"
RECORD = RESULTS / "sweep.json"
TEST_RUNS = RESULTS / "test_pool" / "runs"
GROUPS = ("sweep-push-best", "sweep-push-recipe")
SEEDS = (0, 1, 2)
SETTINGS = ("trials", "decisions", "eval_episodes", "n_evaluations", "startup")  #: the search's, in settings.json
PARAMS = ("learning_rate", "clip_range", "denoising_steps", "temperature", "group_size", "critic_warmup")


def load_study() -> Any:
    import optuna
    from optuna.storages.journal import JournalFileBackend

    storage = optuna.storages.JournalStorage(JournalFileBackend(str(STUDY)))
    return optuna.load_study(study_name=STUDY_NAME, storage=storage)


def finished(study: Any) -> int:
    """Trials that count towards ``--trials``: complete or pruned."""
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)))


def settings_of(args: argparse.Namespace) -> dict[str, int]:
    return {k: int(getattr(args, k)) for k in SETTINGS}


def search(args: argparse.Namespace) -> None:
    """Run (or resume) the study until ``args.trials`` trials have finished, in one rl-zoo worker.

    :raises SystemExit: when the study on disk was started with other settings (its trials would not compare).
    """
    from sb3_dvla.tuning import fail_dead_workers

    STUDY_DIR.mkdir(parents=True, exist_ok=True)
    settings, wanted = STUDY_DIR / "settings.json", settings_of(args)
    if settings.exists():
        old = json.loads(settings.read_text())
        if {k: old[k] for k in SETTINGS if k != "trials"} != {k: wanted[k] for k in SETTINGS if k != "trials"}:
            raise SystemExit(f"sweep: {STUDY} was started with {old}, not {wanted}: pass those settings (only "
                             "--trials may change), or move the study away to start another")  # fmt: skip
    settings.write_text(json.dumps(wanted, indent=1) + "\n")
    done = 0
    if STUDY.exists():
        study = load_study()
        for number in fail_dead_workers(study):
            print(f"sweep: trial {number} was cut off (its worker has exited): failed", flush=True)
        done = finished(study)
    remaining = args.trials - done
    print(f"sweep: {done} of {args.trials} trials finished; {max(remaining, 0)} to run", flush=True)
    if remaining <= 0:
        return
    command = cli_command(
        "train", "--env", ENV, "--sft", str(SFT), "--recipe", "paper-group", "--vec-env", "envpool", "-optimize",
        "--n-trials", str(remaining), "-n", str(args.decisions), "--storage", str(STUDY), "--study-name", STUDY_NAME,
        "--eval-episodes", str(args.eval_episodes), "--n-evaluations", str(args.n_evaluations), "--sampler", "tpe",
        "--n-startup-trials", str(args.startup), "--pruner", "median", "--seed", "0",
        "-f", str(ROOT / "logs" / "sweep"), "--no-optim-plots",
    )  # fmt: skip
    subprocess.run(command, check=True, cwd=ROOT)


def trial_rows(study: Any) -> list[dict[str, Any]]:
    rows = []
    for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
        seconds = (t.datetime_complete - t.datetime_start).total_seconds() if t.datetime_complete else None
        rows.append(dict(number=t.number, state=t.state.name, value=t.value, params=dict(t.params),
                         seconds=None if seconds is None else round(seconds, 1)))  # fmt: skip
    return rows


def best_trial(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The complete trial of the highest value (ties: the earliest)."""
    complete = [r for r in rows if r["state"] == "COMPLETE" and r["value"] is not None]
    return max(complete, key=lambda r: (r["value"], -r["number"])) if complete else None


def comparison() -> list[dict[str, Any]]:
    """Per seed with both test-pool records: best - recipe, greedy and sampled, paired on the same episodes; then,
    once every seed has both, the seeds pooled (``seed="all"``: the seeds' episodes joined, one paired difference)."""
    from report_headline import joined  # benchmarks/report_headline.py

    from sb3_dvla.evaluation import EvalRow

    rows: list[dict[str, Any]] = []
    parts: dict[str, tuple[list[Any], list[Any]]] = {}  #: mode -> (best's rows, recipe's rows), seed by seed
    for seed in SEEDS:
        paths = [TEST_RUNS / f"{group}-s{seed}.json" for group in GROUPS]
        if not all(p.exists() for p in paths):
            continue
        best, recipe = (json.loads(p.read_text())["rows"] for p in paths)
        for mode in ("deterministic", "stochastic"):
            a = EvalRow(**next(r for r in best if r["mode"] == mode))
            b = EvalRow(**next(r for r in recipe if r["mode"] == mode))
            rows.append(pair_row(seed, mode, a, b))
            mine = parts.setdefault(mode, ([], []))
            mine[0].append(a)
            mine[1].append(b)
    if len(rows) == 2 * len(SEEDS):
        rows += [pair_row("all", mode, joined(a), joined(b)) for mode, (a, b) in parts.items()]
    return rows


def pair_row(seed: Any, mode: str, a: Any, b: Any) -> dict[str, Any]:
    """``a`` (best) - ``b`` (recipe) on the same episodes."""
    from sb3_dvla.evaluation import paired_difference

    diff, se = paired_difference(b, a)
    return dict(seed=seed, mode=mode, best=round(a.success_rate, 4), recipe=round(b.success_rate, 4),
                diff=round(diff, 4), se=round(se, 4), episodes=len(a.outcomes))  # fmt: skip


def report() -> None:
    """The record and page of the study on disk, with the settings it was started with."""
    s = json.loads((STUDY_DIR / "settings.json").read_text())
    rows = trial_rows(load_study())
    record = dict(env=ENV, sft=str(SFT.relative_to(ROOT)), decisions=s["decisions"], trials=rows,
                  best=best_trial(rows), comparison=comparison(), machine=machine(),
                  protocol=f"sb3-dvla train -optimize (rl-zoo's optimizer, sb3_dvla.tuning's sampler) from the "
                  f"paper-group recipe, --vec-env envpool (16 envs), {s['decisions']:,} decisions per trial, TPE "
                  f"sampler seed 0 ({s['startup']} random start trials), median pruner, {s['n_evaluations']} "
                  f"evaluations of {s['eval_episodes']} greedy validation-pool episodes per trial (the last is its "
                  f"value); trials unseeded (rl-zoo); {s['trials']} trials asked for")  # fmt: skip
    publish("sweep", record, markdown)


def markdown(record: dict[str, Any]) -> str:
    def cell(v: Any) -> str:
        return "" if v is None else f"{v:.3g}" if isinstance(v, float) else str(v)

    lines = [
        "# A real sweep: rl-zoo's optimizer on push-v3 from its 10-demo SFT (issue 46)",
        "",
        f"Generated by `benchmarks/sweep.py` ({record['protocol']}). Start: `{record['sft']}`.",
        "",
        "| trial | state | value | " + " | ".join(PARAMS) + " | s |",
        "|---" * (len(PARAMS) + 4) + "|",
    ]
    for r in record["trials"]:
        params = [cell(r["params"].get(p)) for p in PARAMS]
        lines.append(f"| {r['number']} | {r['state']} | {cell(r['value'])} | " + " | ".join(params)
                     + f" | {cell(r['seconds'])} |")  # fmt: skip
    best = record["best"]
    lines += ["", "Best trial: none complete yet." if best is None else
              f"Best trial: {best['number']}, validation success {best['value']:.3f}, settings "
              + ", ".join(f"{p}={cell(best['params'].get(p))}" for p in PARAMS) + "."]  # fmt: skip
    comparison = record["comparison"]
    lines += ["", "## Best trial against the paper-group recipe (test pool, paired)", ""]
    if not comparison:
        lines.append("Not run yet: `rl_results.py --only sweep`, then `test_pool.py --names "
                     + ",".join(f"{g}-s{s}" for g in GROUPS for s in SEEDS) + "`.")  # fmt: skip
    else:
        lines += ["| seed | mode | best | recipe | best - recipe | episodes |", "|---|---|---|---|---|---|"]
        lines += [f"| {r['seed']} | {r['mode']} | {r['best']:.3f} | {r['recipe']:.3f} | {r['diff']:+.3f} ± "
                  f"{r['se']:.3f} | {r['episodes']} |" for r in comparison]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=16)
    parser.add_argument("--decisions", type=int, default=131_072, help="per trial (8 paper-group updates)")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--n-evaluations", type=int, default=2)
    parser.add_argument("--startup", type=int, default=5, help="TPE's random start trials")
    parser.add_argument("--report", action="store_true", help="only write the record and page")
    args = parser.parse_args()
    if not args.report:
        search(args)
    report()


if __name__ == "__main__":
    main()
