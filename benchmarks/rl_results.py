"""RL results: SFT -> trajectory-level PPO through `sb3-dvla train` (rl-zoo3), against a Gaussian PPO baseline.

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
- Position choice: the default ``confidence="max"``; the ``*-sampledconf`` groups (``--only sampledconf``) are the
  runs made before 2026-12-13 with the biased ``confidence="sampled"`` (see sb3_dvla/diffusion/sampler.py).
- Evaluation: ``sb3_dvla.evaluation`` on the evaluation seed pool (held out from training's pool), ``--episodes``
  per task (a run's ``eval_episodes`` where set), 10 parallel envs, seed 0, each model's own K per task; success =
  first success within the 500 (Meta-World) / 50 (Fetch) step episode. Both greedy (deterministic) and sampled
  decoding are evaluated, on the same episodes. SFT rows of MT10 and FetchPickAndPlace come
  from benchmarks/results/sft (same harness and protocol).

    python benchmarks/rl_results.py [--workers 2]
        [--only mt10,mt1,mt1sweep,mt1long,fetch,ablation,gaussian,variant,sampledconf,scale,continue]
        [--seeds 0,1,2] [--names RUN,...]
    python benchmarks/rl_results.py --report          # tables + curves from what has run
    python benchmarks/rl_results.py --names RUN --reevaluate  # evaluate a trained run again (training is kept)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from sb3_dvla.zoo import recipe_params

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "rl"
SFT = ROOT / "benchmarks" / "results" / "sft"
MT10 = "sb3_dvla/MetaWorld-MT10-v3"
PUSH, PICK = "sb3_dvla/FetchPush-v4", "sb3_dvla/FetchPickAndPlace-v4"
MT10_SFT = SFT / "MetaWorld-MT10-v3-50demos.zip"
PUSH_MT1, PUSH_MT1_SFT = "sb3_dvla/MetaWorld-push-v3", SFT / "MetaWorld-push-v3-10demos.zip"
FETCH_SFT = {PUSH: SFT / "FetchPush-v4-50demos.zip", PICK: SFT / "FetchPickAndPlace-v4-50demos.zip"}
MT10_DECISIONS, FETCH_DECISIONS, ABLATION_DECISIONS, MT1_DECISIONS = 40_000, 20_000, 20_000, 80_000
MT1_EPISODES = 200  # one task: 4x the episodes, so that a 0.1 difference is ~2 standard errors
MT10_SIM_STEPS, FETCH_SIM_STEPS = 300_000, 140_000  # Gaussian budgets: about what the DVLA runs simulated
MODES = ("deterministic", "stochastic")  # greedy decoding; sampling, which is what PPO optimises


def warmup(n: int, *extra: dict[str, dict[str, int]]) -> str:
    """The YAML's callback list with ``n`` critic warm-up updates and the ``extra`` callbacks (an rl-zoo
    ``-params callback:...`` value)."""
    return repr([{"sb3_dvla.CriticWarmup": {"n_updates": n}}, *extra, {"sb3_dvla.DVLAMetrics": {"window": 100}}])


K1_DETACH = "dict(denoising_steps=1, detach_value_input=True)"
BIG = dict(n_steps="256", batch_size="512", n_epochs="4", target_kl="0.02", callback=warmup(2))  # 2048 decisions
CRITIC = dict(n_epochs="4", batch_size="128", target_kl="0.02", callback=warmup(10))  # 16 steps per 512 decisions
# the value head refitted before each update on the last 16 rollouts (of 2048 decisions: ≈ 500 episodes)
REPLAY = {"sb3_dvla.ValueReplay": {"n_rollouts": 16, "n_epochs": 10, "batch_size": 256}}
MLP_CRITIC_K2 = "dict(denoising_steps=2, value_net_arch=(256, 256))"  # the one-task runs' MLP value head
# 4x more decisions per update (2048 ≈ 30 episodes) and a tighter KL cap: fewer, less noisy actor steps
CRITIC_KL = {**CRITIC, "n_steps": "256", "batch_size": "512", "target_kl": "0.01", "callback": warmup(5)}
MT1_LONG: tuple[tuple[str, dict[str, str]], ...] = (  # label, -params
    # Monte-Carlo advantages (λ = 1: no bias from a poor critic) and a 2x longer critic warm-up
    ("-critic-lam1", {**CRITIC, "gae_lambda": "1.0", "callback": warmup(20)}),
    ("-critic-kl", CRITIC_KL),
    # the same, with the value head refitted on the last 16 rollouts before each update (ValueReplay)
    ("-critic-kl-replay", {**CRITIC_KL, "callback": warmup(5, REPLAY)}),
)
# Paper-scale updates (App. C/D), the recipes of zoo_configs/ppo.yml: 16 envs x 1024 decisions = 16,384 decisions
# per update (≥ 256 complete episodes on reach and push), 512-decision minibatches, 1 epoch (32 gradient steps per
# update), with a critic (paper) or the same-variation group baseline (paper-group); 48 updates per run.
REACH_MT1, REACH_MT1_SFT = "sb3_dvla/MetaWorld-reach-v3", SFT / "MetaWorld-reach-v3-50demos.zip"
SCALE_DECISIONS = 48 * 16 * 1024
PAPER, GROUP = (recipe_params(ROOT / "zoo_configs" / "ppo.yml", name) for name in ("paper", "paper-group"))
SCALE_GROUPS: tuple[tuple[str, dict[str, str]], ...] = (("-paper", PAPER), ("-paper-group", GROUP))
# Continuations of a finished paper-group run (its final model as the start), 16 more updates at rollout
# temperature T: does sharpening the sampled policy (T < 1) carry RL's gain over to greedy decoding?
# (start group, T); a start may itself be a continuation (``...-then-T0.5``: 32 updates at T = 0.5 in all)
CONTINUE_DECISIONS = 16 * 16 * 1024
CONTINUATIONS: tuple[tuple[str, float], ...] = (
    ("mt1-reach-sft50-k2-paper-group", 1.0),
    ("mt1-reach-sft50-k2-paper-group", 0.5),
    ("mt1-push-sft10-k2-paper-group", 0.5),
    ("mt1-reach-sft50-k2-paper-group-then-T0.5", 0.5),
)
MT1_SWEEP: tuple[tuple[str, dict[str, str], str | None], ...] = (  # label, -params, policy_kwargs
    ("big", BIG, None),
    ("big-detach", BIG, K1_DETACH),
    (
        "huge-lr1e-4",
        {**BIG, "n_steps": "512", "batch_size": "1024", "learning_rate": "1e-4", "callback": warmup(1)},
        None,
    ),
    ("detach", {}, K1_DETACH),
)


@dataclass
class Run:
    """One training run and its evaluation."""

    name: str
    group: str  # runs of one group differ only by seed (one curve, one table row)
    env_id: str
    seed: int
    timesteps: int
    config: str = "zoo_configs/ppo.yml"
    sft: str | None = None
    policy_kwargs: str | None = None
    env_kwargs: dict[str, str] = field(default_factory=dict)
    hyperparams: dict[str, str] = field(default_factory=dict)  # rl-zoo -params overrides of the YAML entry
    eval_episodes: int | None = None  # per task; None: the script's --episodes
    resumable: bool = False  # sb3-dvla train --checkpoint (runs started before it existed have no checkpoint)

    def train_args(self, log_dir: Path) -> list[str]:
        args = ["--config", self.config, "--env", self.env_id]
        if self.sft:
            args += ["--sft", self.sft]
        if self.policy_kwargs:
            args += ["--policy-kwargs", self.policy_kwargs]
        args += ["-n", str(self.timesteps), "--seed", str(self.seed), "-f", str(log_dir), "--eval-freq", "-1"]
        args += ["--num-threads", "1", "--log-interval", "10", "--tensorboard-log", str(log_dir / "tb")]
        if self.resumable:  # checkpoint after every update; launching the run again resumes it
            args += ["--checkpoint", str(log_dir / "checkpoint")]
        if self.env_kwargs:
            args += ["--env-kwargs", *(f"{k}:{v}" for k, v in self.env_kwargs.items())]
        if self.hyperparams:
            args += ["-params", *(f"{k}:{v}" for k, v in self.hyperparams.items())]
        return args


def mt10_run(group: str, seed: int, decisions: int, **kwargs: Any) -> Run:
    """A run of the MT10 env (all tasks, or one with ``env_kwargs={"fixed_task": ...}``) from the MT10 SFT zip."""
    return Run(f"{group}-s{seed}", group, MT10, seed, decisions, sft=str(MT10_SFT.relative_to(ROOT)), **kwargs)


SAMPLED = "-sampledconf"  # group suffix of the runs made with the old, biased position choice
# the groups run before the fix that decode some task with K > 1 (K = 1 and Gaussian runs do not depend on it)
SAMPLED_GROUPS = (
    "mt10-hybrid",
    "mt10-k2",
    "mt10-hybrid-b2048",
    "mt10-hybrid-detach",
    "mt10-hybrid-lr1e-5",
    "mt10-hybrid-warmup20",
    "abl-push-k4-trajectory-lr1e-5",
    "fetchpush-k2",
    "fetchpickandplace-k2",
    *(
        f"abl-{task}-k{k}-{mode}"
        for task in ("push", "pick-place")
        for k in (2, 4)
        for mode in ("trajectory", "final_step")
    ),
)


def with_sampled_confidence(run: Run) -> Run:
    """The same run with ``confidence='sampled'`` (positions ranked by the drawn token's probability).

    That was the sampler's only behaviour before 2026-12-13; these runs reproduce the results made with it.
    """
    group = run.group + SAMPLED
    kwargs = run.policy_kwargs or "dict()"
    policy_kwargs = kwargs.replace("dict(", "dict(confidence='sampled', ", 1).replace(", )", ")")
    return replace(run, name=f"{group}-s{run.seed}", group=group, policy_kwargs=policy_kwargs)


def push_run(label: str, seed: int, decisions: int = MT1_DECISIONS, **kwargs: Any) -> Run:
    """A run of MetaWorld-push-v3 (group ``mt1-push-sft10-k2<label>``) from its 10-demo SFT zip, K = 2."""
    group = f"mt1-push-sft10-k2{label}"
    kwargs.setdefault("policy_kwargs", "dict(denoising_steps=2)")
    sft = str(PUSH_MT1_SFT.relative_to(ROOT))
    return Run(f"{group}-s{seed}", group, PUSH_MT1, seed, decisions, sft=sft, **kwargs)


def reach_run(group: str, seed: int, decisions: int, hyperparams: dict[str, str], resumable: bool = True) -> Run:
    """A run of MetaWorld-reach-v3 from its 50-demo SFT zip, K = 2, 200 evaluation episodes."""
    sft = str(REACH_MT1_SFT.relative_to(ROOT))
    return Run(f"{group}-s{seed}", group, REACH_MT1, seed, decisions, sft=sft, policy_kwargs="dict(denoising_steps=2)",
               hyperparams=hyperparams, eval_episodes=MT1_EPISODES, resumable=resumable)  # fmt: skip


def continuation(start_group: str, temperature: float, seed: int) -> Run | None:
    """16 more paper-group updates (group ``<start_group>-then-T<temperature>``) from the final model of the
    finished run ``<start_group>-s<seed>``, on its task, at rollout temperature T; None while it has not finished."""
    start = f"{start_group}-s{seed}"
    record = OUT / "runs" / f"{start}.json"
    if not record.exists():
        return None
    group, env_id = f"{start_group}-then-T{temperature}", json.loads(record.read_text())["run"]["env_id"]
    sft = str(final_model(start).relative_to(ROOT))
    return Run(f"{group}-s{seed}", group, env_id, seed, CONTINUE_DECISIONS, sft=sft,
               policy_kwargs=f"dict(denoising_steps=2, temperature={temperature})", hyperparams=GROUP,
               eval_episodes=MT1_EPISODES, resumable=True)  # fmt: skip


def runs(seeds: list[int], only: set[str]) -> list[Run]:
    """All runs, most important first (seed 0 of every group before the other seeds).

    ``only`` picks the sets: mt10, mt1, mt1sweep, mt1long, fetch, ablation, gaussian, variant, and sampledconf (every
    multi-step run of mt10, variant, fetch and ablation that existed before the fix, with ``confidence='sampled'``).
    """
    table: list[Run] = []
    if "sampledconf" in only:
        base = runs(seeds, {"mt10", "variant", "fetch", "ablation"})
        table += [with_sampled_confidence(r) for r in base if r.group in SAMPLED_GROUPS]
    for seed in seeds:
        if "mt10" in only:
            for label, kwargs in (
                ("hybrid", None),
                ("k1", "dict(denoising_steps=1)"),
                ("k2", "dict(denoising_steps=2)"),
            ):
                table.append(mt10_run(f"mt10-{label}", seed, MT10_DECISIONS, policy_kwargs=kwargs))
        if "variant" in only and seed == 0:
            # larger, multi-epoch updates: 2048 decisions, full batch, 4 epochs
            big = dict(n_steps="256", batch_size="2048", n_epochs="4", target_kl="0.05", callback=warmup(2))
            table.append(mt10_run("mt10-hybrid-b2048", seed, MT10_DECISIONS, hyperparams=big))
            # the value loss kept out of the denoiser (value head on h0.detach())
            detach = "dict(detach_value_input=True)"
            table.append(mt10_run("mt10-hybrid-detach", seed, MT10_DECISIONS, policy_kwargs=detach))
            # the ablation's collapsing case with a 3x smaller actor step
            k4 = "dict(denoising_steps=4, log_prob_mode='trajectory', value_learning_rate=2e-3)"
            table.append(
                mt10_run(
                    "abl-push-k4-trajectory-lr1e-5",
                    seed,
                    ABLATION_DECISIONS,
                    policy_kwargs=k4,
                    env_kwargs={"fixed_task": "1"},
                    hyperparams=dict(learning_rate="1e-5"),
                )
            )
        if "variant" in only and seed < 2:  # MT10 with the one-task critic settings (mt1-push-sft10-k2-critic)
            table.append(
                mt10_run(
                    "mt10-hybrid-critic",
                    seed,
                    MT10_DECISIONS,
                    policy_kwargs="dict(value_net_arch=(256, 256))",
                    hyperparams=CRITIC,
                )
            )
        if "variant" in only and seed < 2:  # the recipe with a 3x smaller actor step; with a 4x longer warm-up
            table.append(mt10_run("mt10-hybrid-lr1e-5", seed, MT10_DECISIONS, hyperparams=dict(learning_rate="1e-5")))
            table.append(mt10_run("mt10-hybrid-warmup20", seed, MT10_DECISIONS, hyperparams=dict(callback=warmup(20))))
        if "mt1" in only:  # one Meta-World task: MT10 pinned to reach-v3
            table.append(
                mt10_run(
                    "mt1-reach-k1",
                    seed,
                    MT10_DECISIONS,
                    policy_kwargs="dict(denoising_steps=1)",
                    env_kwargs={"fixed_task": "0"},
                )
            )
        if "mt1" in only:  # push-v3 (MT10 pinned), K=2, a longer budget; the YAML recipe and larger KL-capped updates
            for label, hp in (("", {}), ("-big", BIG)):
                table.append(
                    mt10_run(
                        f"mt1-push-k2{label}",
                        seed,
                        MT1_DECISIONS,
                        policy_kwargs="dict(denoising_steps=2)",
                        env_kwargs={"fixed_task": "1"},
                        hyperparams=hp,
                    )
                )
        if "mt1" in only:  # a real MT1 env (39-d obs) from its own 10-demo SFT zip, K=2: the YAML recipe, larger
            # KL-capped updates, and the critic fed (an MLP value head, 4 epochs of 4 minibatches, 10 warm-up updates)
            table.append(push_run("", seed))
            table.append(push_run("-big", seed, hyperparams=BIG))
            table.append(
                push_run("-critic", seed, policy_kwargs=MLP_CRITIC_K2, hyperparams=CRITIC, eval_episodes=MT1_EPISODES)
            )
        if "mt1long" in only:  # twice the budget, the MLP critic, and less noisy actor steps
            for label, hp in MT1_LONG:
                table.append(
                    push_run(
                        label,
                        seed,
                        2 * MT1_DECISIONS,
                        policy_kwargs=MLP_CRITIC_K2,
                        hyperparams=hp,
                        eval_episodes=MT1_EPISODES,
                    )
                )
        if "scale" in only:  # paper-scale updates, with and without the group baseline: reach-v3 (50-demo SFT), push-v3
            for label, hp in SCALE_GROUPS:  # seed 0 ran before --checkpoint existed
                table.append(reach_run(f"mt1-reach-sft50-k2{label}", seed, SCALE_DECISIONS, hp, resumable=seed > 0))
            for label, hp in SCALE_GROUPS:  # push-v3 from its 10-demo SFT, the same settings
                table.append(
                    push_run(label, seed, SCALE_DECISIONS, hyperparams=hp, eval_episodes=MT1_EPISODES, resumable=True)
                )
        if "continue" in only:  # 16 more paper-group updates from each finished start, at its temperature
            table += [run for start, t in CONTINUATIONS if (run := continuation(start, t, seed))]
        if "mt1" in only and seed == 0:  # diagnostic: the same start with the suite's dense reward (normalised)
            dense = dict(normalize="dict(norm_obs=False, norm_reward=True)")
            table.append(push_run("-dense", seed, env_kwargs={"reward": "'dense'"}, hyperparams=dense))
        if "mt1sweep" in only and seed < 2:  # one-task recipe search on reach-v3 (K=1: the path log-prob is exact)
            for label, hp, pk in MT1_SWEEP:
                table.append(
                    mt10_run(
                        f"mt1-reach-k1-{label}",
                        seed,
                        MT10_DECISIONS,
                        policy_kwargs=pk or "dict(denoising_steps=1)",
                        env_kwargs={"fixed_task": "0"},
                        hyperparams=hp,
                    )
                )
        if "fetch" in only:
            for env_id, sft in FETCH_SFT.items():
                group = env_id.split("/")[1].removesuffix("-v4").lower() + "-k2"
                table.append(
                    Run(f"{group}-s{seed}", group, env_id, seed, FETCH_DECISIONS, sft=str(sft.relative_to(ROOT)))
                )
        if "ablation" in only and seed == 0:
            for task, task_name in ((1, "push"), (2, "pick-place")):
                for k in (2, 4):
                    for mode in ("trajectory", "final_step"):
                        table.append(
                            mt10_run(
                                f"abl-{task_name}-k{k}-{mode}",
                                seed,
                                ABLATION_DECISIONS,
                                policy_kwargs=f"dict(denoising_steps={k}, log_prob_mode='{mode}')",
                                env_kwargs={"fixed_task": str(task)},
                            )
                        )
        if "gaussian" in only and seed == 0:
            for reward in ("dense", "sparse"):
                for env_id, budget in ((MT10, MT10_SIM_STEPS), (PUSH, FETCH_SIM_STEPS), (PICK, FETCH_SIM_STEPS)):
                    short = "mt10" if env_id == MT10 else env_id.split("/")[1].removesuffix("-v4").lower()
                    group = f"gauss-{short}-{reward}"
                    table.append(
                        Run(
                            f"{group}-s{seed}",
                            group,
                            env_id,
                            seed,
                            budget,
                            config="zoo_configs/ppo_gaussian.yml",
                            env_kwargs={"chunk_size": "None", "reward": f"'{reward}'"},
                        )
                    )
    return table


def evaluated(path: Path) -> bool:
    """Whether a result file exists with rows for every evaluation mode."""
    return path.exists() and set(MODES) <= {r["mode"] for r in json.loads(path.read_text())["rows"]}


def run_dir(run: Run) -> Path:
    return OUT / "logs" / run.name


def run_folders(name: str) -> list[Path]:
    """A run's rl-zoo folders ``<env>_1, <env>_2, ...`` in order (a resumed run continues in a new one)."""
    return sorted((OUT / "logs" / name / "ppo").glob("*_[0-9]*"), key=lambda f: int(f.name.rpartition("_")[2]))


def final_model(name: str) -> Path:
    """The model zip a finished run saved (in its last folder that has one)."""
    folder = next(f for f in reversed(run_folders(name)) if any(f.glob("*.zip")))
    return next(folder.glob("*.zip"))


def execute(run: Run, episodes: int) -> dict:
    """Train (through `sb3-dvla train`), then evaluate the final model; returns the result record."""
    import torch as th
    from stable_baselines3 import PPO

    from sb3_dvla import DVLAPolicy
    from sb3_dvla.cli import main as cli
    from sb3_dvla.curves import load_resumed_episodes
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
    folders = run_folders(run.name)
    path = final_model(run.name)
    folder = path.parent
    model = PPO.load(path, device="cpu")
    start = time.perf_counter()
    eval_kwargs = dict(modes=MODES, n_envs=10, seed=0)
    fixed = run.env_kwargs.get("fixed_task")
    units = [TaskUnit(run.env_id, int(fixed))] if fixed is not None else task_units([run.env_id])
    if isinstance(model.policy, DVLAPolicy):  # each task decodes with the model's own K
        rows = evaluate_model(model, units, None, run.eval_episodes or episodes, **eval_kwargs)
    else:  # Gaussian baseline on the unchunked env; K does not apply (recorded as 0)
        rows = evaluate_units(lambda _k: model, units, [0], episodes, chunk_size=None, **eval_kwargs)
    eval_s = time.perf_counter() - start
    episodes_frame = load_resumed_episodes(folders[: folders.index(folder) + 1])
    return dict(
        run=asdict(run),
        train_seconds=round(train_s, 1),
        eval_seconds=round(eval_s, 1),
        decisions=run.timesteps,
        sim_steps=int(episodes_frame["env_steps"].iloc[-1]),
        train_episodes=len(episodes_frame),
        train_success_last100=float(episodes_frame["is_success"].tail(100).mean()),
        rows=[asdict(r) for r in rows],
        log_folder=str(folder.relative_to(OUT)),
    )


def main() -> None:
    global OUT
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--only", default="mt10,mt1,mt1long,fetch,ablation,gaussian,variant,sampledconf")
    parser.add_argument("--job", default=None, help=argparse.SUPPRESS)  # internal: run one job in this process
    parser.add_argument("--report", action="store_true", help="only write the tables and curves")
    parser.add_argument("--names", default=None, help="only these runs, in this order (comma separated)")
    parser.add_argument(
        "--reevaluate", action="store_true", help="evaluate trained runs again (e.g. to add per-episode outcomes)"
    )
    parser.add_argument("--scale", type=float, default=1.0, help="multiply every budget (a smoke run: 0.02)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "rl"))
    args = parser.parse_args()
    OUT = Path(args.out).resolve()
    table = runs([int(s) for s in args.seeds.split(",")], set(args.only.split(",")))
    if args.names:
        by_name = {r.name: r for r in table}
        table = [by_name[n] for n in args.names.split(",")]
    for run in table:
        run.timesteps = max(512, int(run.timesteps * args.scale))
    (OUT / "runs").mkdir(parents=True, exist_ok=True)
    if args.job:
        run = next(r for r in table if r.name == args.job)
        record = execute(run, args.episodes)
        (OUT / "runs" / f"{run.name}.json").write_text(json.dumps(record, indent=1))
        return
    if not args.report:
        todo = [r for r in table if args.reevaluate or not evaluated(OUT / "runs" / f"{r.name}.json")]
        print(f"{len(todo)} runs to do: {[r.name for r in todo]}", flush=True)
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

        def launch(run: Run) -> None:
            run_dir(run).mkdir(parents=True, exist_ok=True)
            cmd = [
                sys.executable,
                __file__,
                "--job",
                run.name,
                "--episodes",
                str(args.episodes),
                "--seeds",
                args.seeds,
                "--only",
                args.only,
                "--scale",
                str(args.scale),
                "--out",
                str(OUT),
            ]
            with open(run_dir(run) / "job.log", "a") as log:  # a re-evaluation keeps the training log
                rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
            print(f"{run.name}: rc {rc}", flush=True)

        with ThreadPoolExecutor(args.workers) as pool:
            list(pool.map(launch, todo))
    from report_rl import write_report, write_scale_report  # benchmarks/report_rl.py

    write_scale_report(OUT) if set(args.only.split(",")) <= {"scale", "continue"} else write_report(OUT)


if __name__ == "__main__":
    main()
