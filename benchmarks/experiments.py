"""The RL experiments of ``benchmarks/rl_results.py`` as data: every group (env, SFT start, policy kwargs, rl-zoo
params, budget, seeds, evaluation episodes) in one table, :data:`GROUPS`, plus the continuations of finished runs.

A run's settings are its group's; its name is ``<group>-s<seed>``. ``runs(seeds, only)`` lists what
``rl_results.py --only ... --seeds ...`` trains, in launch order.
"""

from __future__ import annotations

import ast
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from common import RL_RESULTS, ROOT, SFT_RESULTS, checkpoint_folder  # benchmarks/common.py

from sb3_dvla.zoo import recipe_params

if TYPE_CHECKING:
    import pandas as pd

SFT = SFT_RESULTS
MT10, MT50 = "sb3_dvla/MetaWorld-MT10-v3", "sb3_dvla/MetaWorld-MT50-v3"
PUSH, PICK = "sb3_dvla/FetchPush-v4", "sb3_dvla/FetchPickAndPlace-v4"
MT10_SFT = SFT / "MetaWorld-MT10-v3-50demos.zip"
PUSH_MT1, PUSH_MT1_SFT = "sb3_dvla/MetaWorld-push-v3", SFT / "MetaWorld-push-v3-10demos.zip"
#: push-v3's 10-demo SFT with the ordinal output head (sft_sweep.py setting soft2-min4000-ordinal, seed 0, copied
#: from its uncommitted models/): 0.88 greedy on the sweep's 50 episodes, the defaults zip 0.36, the BC anchor 0.56
PUSH_MT1_ORDINAL_SFT = SFT / "probes" / "MetaWorld-push-v3-10demos-ordinal.zip"
FETCH_SFT = {PUSH: SFT / "FetchPush-v4-50demos.zip", PICK: SFT / "FetchPickAndPlace-v4-50demos.zip"}
MT10_DECISIONS, FETCH_DECISIONS, ABLATION_DECISIONS, MT1_DECISIONS = 40_000, 20_000, 20_000, 80_000
MT1_EPISODES = 200  # one task: 4x the episodes, so that a 0.1 difference is ~2 standard errors
MT10_SIM_STEPS, FETCH_SIM_STEPS = 300_000, 140_000  # Gaussian budgets: about what the DVLA runs simulated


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
# variants of a continuation (group suffix ``-<variant>``): run settings on top of the paper-group recipe, and the
# label report_scale.py shows for it.
# dense: Meta-World's shaped reward (a signal in the variations the sparse reward never rewards: push-v3 plateaus
# at 0.55 with 6 of 20 evaluation variations never solved), group advantages divided by the group's return std
# (returns of hundreds), and the value loss kept out of the denoiser (its advantages are unused; fallback zero)
DENSE_CALLBACK = "[{'sb3_dvla.GroupAdvantage': {'scale': 'std'}}, {'sb3_dvla.DVLAMetrics': {'window': 100}}]"
VARIANTS: dict[str, dict[str, Any]] = {
    # a 3x smaller actor step: push-v3's updates move the policy far more than reach-v3's (post-update clip
    # fraction 0.45-0.55 against 0.21) and its second T = 0.5 round gained +0.005
    "lr1e-5": dict(label="lr 1e-5", hyperparams={"learning_rate": "1e-5"}),
    # an entropy bonus on the exact per-step entropy (replay's Σ_k Σ_{i ∈ M_k} H(p_k^i), about 44 nats over the
    # 32 tokens of a reach-v3 path at T = 1 in the T = 1.0 continuation's log, not a committed record): exploration
    # by the loss, beside exploration by the rollout T
    "ent0.01": dict(label="entropy bonus 0.01", hyperparams={"ent_coef": "0.01"}),
    # KL to the task's SFT model (DVLAPolicy(entropy_term="reference_kl"), ent_coef = its weight) at lr 1e-5: RL
    # trades push-v3's variations (five that SFT solves 6-8 / 8 times fall to 1-3), an anchor should keep them;
    # the lr 1e-5 round's final model is 22-25 nats per path (32 tokens, T = 0.5) from the push SFT (a 64-decision
    # smoke run of sb3-dvla train --reference, not a committed record)
    "kl0.05": dict(
        label="KL 0.05 to the SFT, lr 1e-5",
        hyperparams={"ent_coef": "0.05", "learning_rate": "1e-5"},
        policy_kwargs="entropy_term='reference_kl'",
        reference="sft",
    ),
    # the same anchor 10x weaker: at 0.05 the KL term undid push-v3's gain (0.590 -> 0.380, KL 0.45 nats at update
    # 13); RL also trades variations (SFT-solved ones lost while others are gained), which an anchor should limit
    "kl0.005": dict(
        label="KL 0.005 to the SFT, lr 1e-5",
        hyperparams={"ent_coef": "0.005", "learning_rate": "1e-5"},
        policy_kwargs="entropy_term='reference_kl'",
        reference="sft",
    ),
    # groups of 16 episodes per variation instead of 8 (same decisions, half as many variations per update): a
    # variation that the policy solves 1 time in 20 gets a success in some group 1 - 0.95^16 = 56 % of the time
    # (34 % at G = 8), so fewer of push-v3's hard variations sit in all-fail groups that carry no signal
    "g16-lr1e-5": dict(
        label="G = 16, lr 1e-5",
        hyperparams={"vec_env_wrapper": "[{'sb3_dvla.VariationGroups': {'group_size': 16}}]", "learning_rate": "1e-5"},
    ),
    "dense": dict(
        label="dense reward",
        env_kwargs={"reward": "'dense'"},
        hyperparams={"callback": DENSE_CALLBACK},
        policy_kwargs="detach_value_input=True",
    ),
}
#: push-v3 seed 0's 0.600 model (the group run and five rounds), the start of the plateau probes
PUSH_PLATEAU = "mt1-push-sft10-k2-paper-group-then-T0.5-then-T0.5-then-T0.5-lr1e-5-then-T0.5-lr1e-5"
CONTINUATIONS: tuple[tuple[str, float] | tuple[str, float, str], ...] = (
    ("mt1-reach-sft50-k2-paper-group", 1.0),
    ("mt1-reach-sft50-k2-paper-group", 0.5),
    ("mt1-push-sft10-k2-paper-group", 0.5),
    ("mt1-reach-sft50-k2-paper-group-then-T0.5", 0.5),
    ("mt1-push-sft10-k2-paper-group-then-T0.5", 0.5),
    ("mt1-reach-sft50-k2-paper-group-then-T0.5-then-T0.5", 0.25),  # greedy lags T = 0.5 sampling on seed 1
    ("mt1-reach-sft50-k2-paper-group", 1.6),  # SimpleVLA-RL's rollout temperature: exploration vs sharpening
    ("mt1-push-sft10-k2-paper-group-then-T0.5-then-T0.5", 1.0, "dense"),  # the second T = 0.5 round: +0.005
    ("mt1-push-sft10-k2-paper-group-then-T0.5-then-T0.5", 0.5, "lr1e-5"),
    # the lr 1e-5 round lifted push-v3 0.550 -> 0.590 (+0.040 +- 0.030): a second one from its final model
    ("mt1-push-sft10-k2-paper-group-then-T0.5-then-T0.5-then-T0.5-lr1e-5", 0.5, "lr1e-5"),
    ("mt1-reach-sft50-k2-paper-group", 1.0, "ent0.01"),  # against the T = 1.0 and T = 1.6 rounds
    # from the lr 1e-5 round's final model, beside a second plain lr 1e-5 round from the same start
    ("mt1-push-sft10-k2-paper-group-then-T0.5-then-T0.5-then-T0.5-lr1e-5", 0.5, "kl0.05"),
    # push-v3's second lr 1e-5 round gained +0.010 at T = 0.5; a sharper rollout, as T = 0.25 did on reach seed 1
    (PUSH_PLATEAU, 0.25, "lr1e-5"),
    (PUSH_PLATEAU, 0.5, "kl0.005"),
    (PUSH_PLATEAU, 0.5, "g16-lr1e-5"),
    # push-v3 seed 1's T = 0.5 round at lr 3e-5 lost 0.065 (seed 0's gained 0.060); the same round at lr 1e-5
    # straight from each seed's group run
    ("mt1-push-sft10-k2-paper-group", 0.5, "lr1e-5"),
    # the rollout-temperature cell on push-v3 (as on reach-v3: T = 1.0 vs SimpleVLA-RL's 1.6 from the group run)
    ("mt1-push-sft10-k2-paper-group", 1.0),
    ("mt1-push-sft10-k2-paper-group", 1.6),
    # the T = 1.6 group run (seed 0: +0.150 greedy, the best 48-update push-v3 cell) sharpened as reach's were
    ("mt1-push-sft10-k2-paper-group-T1.6", 0.5),
    # the entropy bonus on the exact per-step entropy against the same 16 updates without it, both at T = 1.0 from
    # the T = 1.6 group run (committed model; reach's ent0.01 start, the paper-group run, lost its model)
    ("mt1-push-sft10-k2-paper-group-T1.6", 1.0),
    ("mt1-push-sft10-k2-paper-group-T1.6", 1.0, "ent0.01"),
)
#: the models picked by looking at their evaluation pool (now "validation"), issue 49: reach-v3's three >= 0.95
#: chains (seed 1's third round added after it scored 0.875 there) and push-v3's best of about ten models of seed 0.
#: Their weights were never committed, so ``rl_results.py --chain RUN --out benchmarks/results/reruns`` trains each
#: chain again from its SFT zip, and ``test_pool.py --root benchmarks/results/reruns`` evaluates it on the test pool
SELECTED = (
    "mt1-reach-sft50-k2-paper-group-then-T0.5-then-T0.5-then-T0.25-s1",
    "mt1-reach-sft50-k2-paper-group-then-T0.5-then-T0.5-s2",
    "mt1-reach-sft50-k2-paper-group-then-T0.5-then-T0.5-s0",
    f"{PUSH_PLATEAU}-s0",
)


def chain(run: str) -> list[str]:
    """A continuation run and the runs it starts from, first start first: ``a-then-T0.5-then-T0.25-s1`` ->
    ``[a-s1, a-then-T0.5-s1, a-then-T0.5-then-T0.25-s1]`` (a run that continues nothing is a chain of one)."""
    group, _, seed = run.rpartition("-s")
    parts = group.split("-then-T")
    return ["-then-T".join(parts[: i + 1]) + f"-s{seed}" for i in range(len(parts))]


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
    reference: str | None = None  # sb3-dvla train --reference: the KL reference of entropy_term="reference_kl"
    bc: str | None = None  # sb3-dvla train --bc: the continuous BC anchor a SquashedGaussianPolicy starts from
    paired_sft: bool = False  # record the SFT start's rows on the same episodes (benchmarks/sft_pairs.py)
    vec_env: str | None = None  # sb3-dvla train --vec-env: "envpool" trains on EnvPool's C++ Meta-World

    def train_args(self, log_dir: Path) -> list[str]:
        args = ["--config", self.config, "--env", self.env_id]
        if self.sft:
            args += ["--sft", self.sft]
        if self.policy_kwargs:
            args += ["--policy-kwargs", self.policy_kwargs]
        if self.reference:
            args += ["--reference", self.reference]
        if self.bc:
            args += ["--bc", self.bc]
        args += ["-n", str(self.timesteps), "--seed", str(self.seed), "-f", str(log_dir), "--eval-freq", "-1"]
        args += ["--num-threads", "1", "--log-interval", "10", "--tensorboard-log", str(log_dir / "tb")]
        if self.resumable:  # checkpoint after every update; launching the run again resumes it
            args += ["--checkpoint", str(checkpoint_folder(log_dir))]
        if self.env_kwargs:
            args += ["--env-kwargs", *(f"{k}:{v}" for k, v in self.env_kwargs.items())]
        if self.vec_env:
            args += ["--vec-env", self.vec_env]
        if self.hyperparams:
            args += ["-params", *(f"{k}:{v}" for k, v in self.hyperparams.items())]
        return args


def start_of(run: dict[str, Any]) -> tuple[str, str] | None:
    """A run's start as ``(kind, path)``: its SFT zip (``"SFT"``) or, for a BC-initialised Gaussian, its BC anchor
    (``"BC anchor"``); ``None`` from scratch. ``run``: a :class:`Run` as ``dataclasses.asdict`` gives it, which is
    also how run records store it (records made before ``bc`` existed lack that key)."""
    if run.get("sft"):
        return "SFT", str(run["sft"])
    return ("BC anchor", str(run["bc"])) if run.get("bc") else None


@dataclass(frozen=True)
class Group:
    """One experiment group: the runs that differ only by seed (one table row, one curve).

    ``max_seed``: only seeds below it run (``None``: every requested seed); ``resumable_from``: seeds from it on
    checkpoint after every update (runs made before ``--checkpoint`` existed have none).
    """

    only: str  #: the ``--only`` set
    name: str
    env_id: str
    decisions: int
    sft: Path | None = None
    policy_kwargs: str | None = None
    env_kwargs: dict[str, str] = field(default_factory=dict)
    hyperparams: dict[str, str] = field(default_factory=dict)
    eval_episodes: int | None = None
    max_seed: int | None = None
    resumable_from: int | None = None
    config: str = "zoo_configs/ppo.yml"
    bc: Path | None = None
    paired_sft: bool = False
    vec_env: str | None = None

    def run(self, seed: int) -> Run:
        sft, bc = (str(p.relative_to(ROOT)) if p else None for p in (self.sft, self.bc))
        resumable = self.resumable_from is not None and seed >= self.resumable_from
        return Run(f"{self.name}-s{seed}", self.name, self.env_id, seed, self.decisions, self.config, sft,
                   self.policy_kwargs, dict(self.env_kwargs), dict(self.hyperparams), self.eval_episodes,
                   resumable, bc=bc, paired_sft=self.paired_sft, vec_env=self.vec_env)  # fmt: skip


def mt10(only: str, name: str, decisions: int = MT10_DECISIONS, **kwargs: Any) -> Group:
    """The MT10 env (all tasks, or one with ``env_kwargs={"fixed_task": ...}``) from the 50-demo MT10 SFT zip.

    A group that sets no ``denoising_steps`` runs ``sb3-dvla select-k``'s map for that zip (:func:`hybrid`), which
    ``zoo_configs/ppo.yml``'s MT10 entry held when these groups ran; it is pinned here because the YAML now holds
    the map of the 50-demo defaults SFT (the headline runs' start)."""
    given = kwargs.get("policy_kwargs")
    if given is None or "denoising_steps" not in given:
        kwargs["policy_kwargs"] = hybrid(MT10_SFT) if given is None else f"{{**{hybrid(MT10_SFT)}, **{given}}}"
    return Group(only, name, MT10, decisions, MT10_SFT, **kwargs)


def push(only: str, label: str, decisions: int = MT1_DECISIONS, **kwargs: Any) -> Group:
    """MetaWorld-push-v3 (group ``mt1-push-sft10-k2<label>``) from its 10-demo SFT zip, K = 2."""
    kwargs.setdefault("policy_kwargs", K2)
    return Group(only, f"mt1-push-sft10-k2{label}", PUSH_MT1, decisions, PUSH_MT1_SFT, **kwargs)


def reach(only: str, name: str, decisions: int, hyperparams: dict[str, str], **kwargs: Any) -> Group:
    """MetaWorld-reach-v3 from its 50-demo SFT zip, K = 2, 200 evaluation episodes, resumable."""
    kwargs.setdefault("resumable_from", 0)
    kwargs.setdefault("policy_kwargs", K2)
    return Group(only, name, REACH_MT1, decisions, REACH_MT1_SFT, hyperparams=hyperparams,
                 eval_episodes=MT1_EPISODES, **kwargs)  # fmt: skip


K1, K2 = "dict(denoising_steps=1)", "dict(denoising_steps=2)"
PUSH_TASK, PICK_TASK, REACH_TASK = {"fixed_task": "1"}, {"fixed_task": "2"}, {"fixed_task": "0"}
BIG_UPDATES = dict(n_steps="256", batch_size="2048", n_epochs="4", target_kl="0.05", callback=warmup(2))
#: the BC-Gaussian's PPO step (zoo_configs/ppo_gaussian_bc.yml) over the DVLA Meta-World entry's 8 envs x 64
#: decisions: 4 epochs of 2 minibatches at lr 1e-5, target_kl 0.02, rewards normalised (training only)
GAUSS_STEP = dict(batch_size="256", n_epochs="4", learning_rate="1e-5", target_kl="0.02",
                  normalize="dict(norm_obs=False, norm_reward=True)")  # fmt: skip
K4_TRAJECTORY = "dict(denoising_steps=4, log_prob_mode='trajectory', value_learning_rate=2e-3)"


# The headline sets (``--only headline``, benchmarks/report_headline.py): the paper-group recipe of
# zoo_configs/ppo.yml (16 envs x 1024 decisions per update, 512-decision minibatches, 1 epoch, same-variation groups
# of 8 with leave-one-out advantages) from the `sb3-dvla sft` defaults zips (benchmarks/results/sft/defaults), every
# run resumable, 3 seeds. Budgets (decisions; simulator steps are about 8x, less where episodes end early):
# MT10 and Fetch 48 updates' worth (786,432 decisions, the budget of the one-task cells); trajectory vs final-step
# 24 updates; the Gaussian baselines the DVLA rows' simulator steps (from scratch: one step per decision, about 3 h
# of one core per run at the old rows' 550 steps/s, so only on MT10, reach-v3 and push-v3).
DEFAULTS = SFT / "defaults"
MT10_DEFAULTS = {demos: DEFAULTS / f"MetaWorld-MT10-v3-{demos}demos.zip" for demos in (10, 50)}
MT50_DEFAULTS = DEFAULTS / "MetaWorld-MT50-v3-50demos.zip"
#: the joint MT10 SFT on 50 demos per task seen as pixels + proprio + instruction from the table camera
#: (mt10_sft.py --settings pixels-instr-table; chosen over the corner camera on the validation pool: 0.870 vs 0.488)
PIXEL_SFT = ROOT / "benchmarks" / "results" / "mt10_sft" / "50demos" / "models" / "joint-pixels-instr-table.zip"


def zip_env_kwargs(sft: Path) -> dict[str, str]:
    """An SFT zip's observation mode (:func:`sb3_dvla.zoo.zip_view`) as rl-zoo's ``--env-kwargs`` (values as
    source text), so a run and its evaluation see what the zip saw (camera included)."""
    from sb3_dvla.zoo import zip_view

    return {k: repr(v) for k, v in zip_view(sft).items()}


FETCH_DEFAULTS = {env: DEFAULTS / f"{env.split('/')[1]}-50demos.zip" for env in (PICK, PUSH)}
ONE_TASK_DEFAULTS = {  # the one-task cells' tasks: SFT zip, BC anchor (sb3-dvla bc on the same demos)
    REACH_MT1: (DEFAULTS / "MetaWorld-reach-v3-50demos.zip", DEFAULTS / "MetaWorld-reach-v3-50demos-bc.pt"),
    PUSH_MT1: (DEFAULTS / "MetaWorld-push-v3-10demos.zip", DEFAULTS / "MetaWorld-push-v3-10demos-bc.pt"),
}
HEADLINE_DECISIONS, ABLATION_UPDATES = SCALE_DECISIONS, 24
# the pixel runs' updates (16,384 decisions each, about 6 min of one core from pixels: pixel_cost.md's 47.7
# decisions/s), half the trajectory-vs-final-step ablation's 24
PIXEL_UPDATES = 12
# Fetch episodes are 7 decisions: 16 envs x 256 decisions = 4,096 per update, about 585 complete episodes (the
# paper's 512), 8 gradient steps
FETCH_GROUP = {**GROUP, "n_steps": "256"}


def hybrid_steps(sft: Path) -> dict[str, Any]:
    """What ``sb3-dvla select-k`` chose for an SFT zip: its ``hybrid_steps.json`` (written by
    ``benchmarks/sft_results.py``): ``by_task``, ``denoising_steps`` (task index -> K) and ``policy_kwargs``."""
    return dict(json.loads((sft.with_suffix("") / "hybrid_steps.json").read_text()))


def hybrid_map(sft: Path) -> dict[int, int]:
    """The per-task K of :func:`hybrid_steps` as ``DVLAPolicy(denoising_steps=...)`` takes it: task index (an int;
    the JSON keys are strings) -> K."""
    return {int(k): v for k, v in hybrid_steps(sft)["denoising_steps"].items()}


def hybrid(sft: Path) -> str:
    """The ``policy_kwargs`` of the per-task K that ``sb3-dvla select-k`` chose for an SFT zip."""
    return str(hybrid_steps(sft)["policy_kwargs"])


def headline(name: str, env_id: str, decisions: int, **kwargs: Any) -> Group:
    """A resumable ``--only headline`` group ``hl-<name>``; one-task units get 200 evaluation episodes; a run from
    an SFT zip (or a BC anchor) records its start's rows on its evaluation episodes."""
    all_tasks = env_id in (MT10, MT50) and "fixed_task" not in kwargs.get("env_kwargs", {})
    kwargs.setdefault("eval_episodes", None if all_tasks else MT1_EPISODES)
    paired = "sft" in kwargs or "bc" in kwargs
    return Group("headline", f"hl-{name}", env_id, decisions, resumable_from=0, paired_sft=paired, **kwargs)


def pixel_group(name: str, task: dict[str, str], recipe: str = "group") -> Group:
    """Issue 45's RL from the pixel SFT (:data:`PIXEL_SFT`, seen as it saw its demos: :func:`zip_env_kwargs`),
    ``--only px``, at K = 2: ``recipe="group"`` the paper-group recipe (16 envs x 1024 decisions, RLOO groups of 8)
    for :data:`PIXEL_UPDATES` updates; ``"yaml"`` the YAML entry's (8 envs x 64 decisions, one gradient step per
    update) for 80k decisions, seed 0 only (reach-v3 lost success with it, as push-v3's state runs had)."""
    yaml = recipe == "yaml"
    extra: dict[str, Any] = dict(max_seed=1) if yaml else dict(hyperparams=GROUP)
    group = headline(f"px-{name}-sft50-k2" + ("" if yaml else "-group"), MT10,
                     MT1_DECISIONS if yaml else PIXEL_UPDATES * 16 * 1024, sft=PIXEL_SFT, policy_kwargs=K2,
                     env_kwargs={**task, **zip_env_kwargs(PIXEL_SFT)}, **extra)  # fmt: skip
    return replace(group, only="px")


def headline_groups() -> tuple[Group, ...]:
    """Issue 13's runs: MT10 (10 / 50 demos; K = 1, 2, hybrid), Fetch, trajectory vs final-step (push-v3 and
    pick-place-v3 pinned in MT10, 10 demos, K = 2 and 4), and the Gaussian baselines (from the BC anchor; from
    scratch with dense and sparse reward)."""
    mt10 = tuple(
        headline(f"mt10-sft{demos}-{k}", MT10, HEADLINE_DECISIONS, sft=sft, policy_kwargs=kwargs, hyperparams=GROUP)
        for demos, sft in MT10_DEFAULTS.items()
        for k, kwargs in (("k1", K1), ("k2", K2), ("hybrid", hybrid(sft)))
    )
    short = {MT10: "mt10", PICK: "fetchpickandplace", PUSH: "fetchpush", REACH_MT1: "reach", PUSH_MT1: "push"}
    fetch = tuple(
        headline(f"{short[env]}-sft50-k2", env, HEADLINE_DECISIONS, sft=sft, policy_kwargs=K2, hyperparams=FETCH_GROUP)
        for env, sft in FETCH_DEFAULTS.items()
    )
    ablation = tuple(
        headline(
            f"{name}-sft10-k{k}-{mode}",
            MT10,
            ABLATION_UPDATES * 16 * 1024,
            sft=MT10_DEFAULTS[10],
            policy_kwargs=f"dict(denoising_steps={k}, log_prob_mode='{mode}')",
            env_kwargs=task,
            hyperparams=GROUP,
        )
        for task, name in ((PUSH_TASK, "push"), (PICK_TASK, "pick-place"))
        for k in (2, 4)
        for mode in ("trajectory", "final_step")
    )
    # DVLA against the BC-initialised Gaussian: each from its defaults file of the same demos (the SFT zip
    # standardises observations with the demos' statistics, as the anchor does), at the same decisions
    one_task = tuple(
        headline(
            f"dvla-{short[env]}-sft{demos}-k2",
            env,
            HEADLINE_DECISIONS,
            sft=ONE_TASK_DEFAULTS[env][0],
            policy_kwargs=K2,
            hyperparams=GROUP,
        )
        for env, demos in ((PUSH_MT1, 10), (REACH_MT1, 50))  # push-v3 first: the earlier cells' larger gap
    )
    from_bc = tuple(
        headline(f"gauss-bc-{short[env]}", env, HEADLINE_DECISIONS, config="zoo_configs/ppo_gaussian_bc.yml", bc=bc)
        for env, (_sft, bc) in ONE_TASK_DEFAULTS.items()
    )
    scratch = tuple(
        headline(
            f"gauss-{short[env]}-{reward}",
            env,
            8 * HEADLINE_DECISIONS,
            config="zoo_configs/ppo_gaussian.yml",
            env_kwargs={"chunk_size": "None", "reward": f"'{reward}'"},
        )
        for env in (MT10, REACH_MT1, PUSH_MT1)  # Fetch: the old 140k-step rows of results.md (cost, see above)
        for reward in ("dense", "sparse")
    )
    return (*mt10, *fetch, *ablation, *one_task, *from_bc, *scratch)


# Re-tuning the BC-Gaussian recipe (``--only bctune --out benchmarks/results/bc_tune``, page
# benchmarks/report_bc_tune.py): zoo_configs/ppo_gaussian_bc.yml from the push-v3 10-demo BC anchor for 192
# updates of 512 decisions (about 0.79M simulator steps, 1/8 of the headline budget), each with one change.
BC_TUNE_DECISIONS = 192 * 512
BC_TUNE: tuple[tuple[str, dict[str, str]], ...] = (  # label, -params over the YAML entry
    ("lr1e-4", {"learning_rate": "1e-4"}),  # the YAML's step before the re-tuning: the failure at this budget
    ("lr1e-5", {"learning_rate": "1e-5"}),
    ("lr3e-6", {"learning_rate": "3e-6"}),
    ("lr1e-5-b2048", {"learning_rate": "1e-5", "n_steps": "256", "batch_size": "512"}),
)


def bc_tune_groups() -> tuple[Group, ...]:
    """The :data:`BC_TUNE` groups ``bct-push-<label>``: 200 evaluation episodes, resumable. They ran before
    ``SquashedGaussianPolicy`` clipped its mean (``clip_mean``, now 5 by default and in the YAML), so they pin the
    unclipped policy they ran with (``clip_mean=None``): a re-run repeats them."""
    bc = ONE_TASK_DEFAULTS[PUSH_MT1][1]
    config = "zoo_configs/ppo_gaussian_bc.yml"
    return tuple(
        Group("bctune", f"bct-push-{label}", PUSH_MT1, BC_TUNE_DECISIONS, config=config, bc=bc, hyperparams=params,
              policy_kwargs="dict(clip_mean=None)", eval_episodes=MT1_EPISODES, resumable_from=0)
        for label, params in BC_TUNE
    )  # fmt: skip


SWEEP_RECORD = ROOT / "benchmarks" / "results" / "sweep.json"  #: benchmarks/sweep.py's: its trials, best, budget


def sweep_groups(record: Path = SWEEP_RECORD) -> tuple[Group, ...]:
    """Issue 46's comparison (``--only sweep``): ``sweep-push-best``, the settings of ``benchmarks/sweep.py``'s best
    trial, and ``sweep-push-recipe``, the paper-group recipe, each from push-v3's 10-demo SFT at the trials' budget
    on EnvPool, 200 evaluation episodes; none while the study has no complete trial."""
    sweep = json.loads(record.read_text()) if record.exists() else {}
    if sweep.get("best") is None:
        return ()
    p, decisions = sweep["best"]["params"], int(sweep["decisions"])
    callbacks = ast.literal_eval(GROUP["callback"])  # the recipe's, with the trial's critic warm-up first
    if p["critic_warmup"]:
        callbacks.insert(0, {"sb3_dvla.CriticWarmup": {"n_updates": p["critic_warmup"]}})
    tuned = {**GROUP, "learning_rate": repr(p["learning_rate"]), "clip_range": repr(p["clip_range"]),
             "vec_env_wrapper": repr([{"sb3_dvla.VariationGroups": {"group_size": p["group_size"]}}]),
             "callback": repr(callbacks)}  # fmt: skip
    common: dict[str, Any] = dict(sft=ONE_TASK_DEFAULTS[PUSH_MT1][0], eval_episodes=MT1_EPISODES, resumable_from=0,
                                  paired_sft=True, vec_env="envpool")  # fmt: skip
    policy = f"dict(denoising_steps={p['denoising_steps']}, temperature={p['temperature']!r})"
    best = Group("sweep", "sweep-push-best", PUSH_MT1, decisions, policy_kwargs=policy, hyperparams=tuned, **common)
    recipe = Group("sweep", "sweep-push-recipe", PUSH_MT1, decisions, policy_kwargs=K2, hyperparams=GROUP, **common)
    return best, recipe


#: every group, in launch order within a seed (the ``--only`` set first)
GROUPS: tuple[Group, ...] = (
    mt10("mt10", "mt10-hybrid"),
    mt10("mt10", "mt10-k1", policy_kwargs=K1),
    mt10("mt10", "mt10-k2", policy_kwargs=K2),
    # larger, multi-epoch updates: 2048 decisions, full batch, 4 epochs
    mt10("variant", "mt10-hybrid-b2048", hyperparams=BIG_UPDATES, max_seed=1),
    # the value loss kept out of the denoiser (value head on h0.detach())
    mt10("variant", "mt10-hybrid-detach", policy_kwargs="dict(detach_value_input=True)", max_seed=1),
    # the ablation's collapsing case with a 3x smaller actor step
    mt10(
        "variant",
        "abl-push-k4-trajectory-lr1e-5",
        ABLATION_DECISIONS,
        policy_kwargs=K4_TRAJECTORY,
        env_kwargs=PUSH_TASK,
        hyperparams=dict(learning_rate="1e-5"),
        max_seed=1,
    ),
    # MT10 with the one-task critic settings (mt1-push-sft10-k2-critic)
    mt10(
        "variant", "mt10-hybrid-critic", policy_kwargs="dict(value_net_arch=(256, 256))", hyperparams=CRITIC, max_seed=2
    ),
    # the recipe with a 3x smaller actor step; with a 4x longer warm-up
    mt10("variant", "mt10-hybrid-lr1e-5", hyperparams=dict(learning_rate="1e-5"), max_seed=2),
    mt10("variant", "mt10-hybrid-warmup20", hyperparams=dict(callback=warmup(20)), max_seed=2),
    # one Meta-World task: MT10 pinned to reach-v3; to push-v3 with the YAML recipe and larger KL-capped updates
    mt10("mt1", "mt1-reach-k1", policy_kwargs=K1, env_kwargs=REACH_TASK),
    mt10("mt1", "mt1-push-k2", MT1_DECISIONS, policy_kwargs=K2, env_kwargs=PUSH_TASK),
    mt10("mt1", "mt1-push-k2-big", MT1_DECISIONS, policy_kwargs=K2, env_kwargs=PUSH_TASK, hyperparams=BIG),
    # a real MT1 env (39-d obs) from its own 10-demo SFT zip: the YAML recipe, larger KL-capped updates, and the
    # critic fed (an MLP value head, 4 epochs of 4 minibatches, 10 warm-up updates)
    push("mt1", ""),
    push("mt1", "-big", hyperparams=BIG),
    push("mt1", "-critic", policy_kwargs=MLP_CRITIC_K2, hyperparams=CRITIC, eval_episodes=MT1_EPISODES),
    # twice the budget, the MLP critic, and less noisy actor steps
    *(
        push(
            "mt1long", label, 2 * MT1_DECISIONS, policy_kwargs=MLP_CRITIC_K2, hyperparams=hp, eval_episodes=MT1_EPISODES
        )
        for label, hp in MT1_LONG
    ),
    # paper-scale updates, with and without the group baseline (reach seed 0 ran before --checkpoint existed)
    *(
        reach("scale", f"mt1-reach-sft50-k2{label}", SCALE_DECISIONS, hp, resumable_from=1)
        for label, hp in SCALE_GROUPS
    ),
    *(
        push("scale", label, SCALE_DECISIONS, hyperparams=hp, eval_episodes=MT1_EPISODES, resumable_from=0)
        for label, hp in SCALE_GROUPS
    ),
    # the issue's comparison cells on reach-v3 at the paper-group budget (48 updates' decisions): the suite's
    # YAML recipe (8 envs x 64 decisions, one gradient step per update); the length-normalised (GSPO-style) path
    # log-prob at its own best probed learning rate (1e-5: +0.065 at 12 updates, 3e-5: -0.005, docs/rl_at_scale.md)
    reach("compare", "mt1-reach-sft50-k2-yaml", SCALE_DECISIONS, {}),
    reach(
        "compare",
        "mt1-reach-sft50-k2-paper-group-mean",
        SCALE_DECISIONS,
        {**GROUP, "learning_rate": "1e-5"},
        policy_kwargs="dict(denoising_steps=2, log_prob_reduction='mean')",
    ),
    # the same two cells on push-v3 (from its 10-demo SFT, at the paper-group run's decisions)
    push("compare", "-yaml", SCALE_DECISIONS, eval_episodes=MT1_EPISODES, resumable_from=0),
    # the BC-initialised Gaussian's PPO step (zoo_configs/ppo_gaussian_bc.yml: 1,536 updates of 512 decisions, 4
    # epochs of 2 minibatches = 12,288 gradient steps at lr 1e-5, target_kl 0.02, normalised reward, critic) on the
    # DVLA policy: is the update count the gap of the headline's DVLA vs BC-Gaussian target on push-v3?
    push(
        "compare", "-gaussrecipe", SCALE_DECISIONS, hyperparams=GAUSS_STEP, eval_episodes=MT1_EPISODES, resumable_from=0
    ),
    push(
        "compare",
        "-paper-group-mean",
        SCALE_DECISIONS,
        policy_kwargs="dict(denoising_steps=2, log_prob_reduction='mean')",
        hyperparams={**GROUP, "learning_rate": "1e-5"},
        eval_episodes=MT1_EPISODES,
        resumable_from=0,
    ),
    # the headline's hl-dvla-push recipe (paper-group, 48 updates, standardised observations) from the ordinal-head
    # SFT of the same 10 demos, which starts above the BC anchor: is the DVLA vs BC-Gaussian gap on push-v3 the
    # start (the defaults SFT's 0.335) or the learner?
    Group(
        "compare",
        "mt1-push-sft10-ordinal-k2-paper-group",
        PUSH_MT1,
        SCALE_DECISIONS,
        PUSH_MT1_ORDINAL_SFT,
        policy_kwargs=K2,
        hyperparams=GROUP,
        eval_episodes=MT1_EPISODES,
        resumable_from=0,
        paired_sft=True,
    ),
    # rollout temperature 1.6 (SimpleVLA-RL's) for the whole group run on push-v3, instead of a continuation: the
    # T = 1.0 / 1.6 continuations of push's group runs need their final models, which were never committed
    push(
        "compare",
        "-paper-group-T1.6",
        SCALE_DECISIONS,
        policy_kwargs="dict(denoising_steps=2, temperature=1.6)",
        hyperparams=GROUP,
        eval_episodes=MT1_EPISODES,
        resumable_from=0,
    ),
    # diagnostic: the same start with the suite's dense reward (normalised)
    push(
        "mt1",
        "-dense",
        env_kwargs={"reward": "'dense'"},
        hyperparams=dict(normalize="dict(norm_obs=False, norm_reward=True)"),
        max_seed=1,
    ),
    # one-task recipe search on reach-v3 (K = 1: the path log-prob is exact)
    *(
        mt10(
            "mt1sweep",
            f"mt1-reach-k1-{label}",
            policy_kwargs=pk or K1,
            env_kwargs=REACH_TASK,
            hyperparams=hp,
            max_seed=2,
        )
        for label, hp, pk in MT1_SWEEP
    ),
    *(
        Group("fetch", env_id.split("/")[1].removesuffix("-v4").lower() + "-k2", env_id, FETCH_DECISIONS, sft)
        for env_id, sft in FETCH_SFT.items()
    ),
    *(
        mt10(
            "ablation",
            f"abl-{name}-k{k}-{mode}",
            ABLATION_DECISIONS,
            env_kwargs=task,
            max_seed=1,
            policy_kwargs=f"dict(denoising_steps={k}, log_prob_mode='{mode}')",
        )
        for task, name in ((PUSH_TASK, "push"), (PICK_TASK, "pick-place"))
        for k in (2, 4)
        for mode in ("trajectory", "final_step")
    ),
    *(
        Group(
            "gaussian",
            f"gauss-{short}-{reward}",
            env_id,
            budget,
            config="zoo_configs/ppo_gaussian.yml",
            env_kwargs={"chunk_size": "None", "reward": f"'{reward}'"},
            max_seed=1,
        )
        for reward in ("dense", "sparse")
        for env_id, budget, short in (
            (MT10, MT10_SIM_STEPS, "mt10"),
            (PUSH, FETCH_SIM_STEPS, "fetchpush"),
            (PICK, FETCH_SIM_STEPS, "fetchpickandplace"),
        )
    ),
    *headline_groups(),
    *bc_tune_groups(),
    # issue 50: a headline cell trained on EnvPool's C++ Meta-World (one EnvPoolVecEnv, EnvPool's same-variation
    # groups), evaluated like its Farama record (the shared harness on Farama's env, validation pool)
    replace(
        headline(
            "mt10-sft10-k2-envpool",
            MT10,
            HEADLINE_DECISIONS,
            sft=MT10_DEFAULTS[10],
            policy_kwargs=K2,
            hyperparams=GROUP,
        ),
        only="envpool",
        vec_env="envpool",
    ),
    # issue 50's MT50 row: the paper-group recipe at K = 2 from the joint SFT on 50 demos per task, on EnvPool, at
    # the headline budget (48 updates of 16,384 decisions: about 15,700 per task, a fifth of an MT10 task's)
    replace(
        headline(
            "mt50-sft50-k2-envpool", MT50, HEADLINE_DECISIONS, sft=MT50_DEFAULTS, policy_kwargs=K2, hyperparams=GROUP
        ),
        only="mt50",
        vec_env="envpool",
    ),
    # issue 45: RL from the joint MT10 SFT on pixels + proprio + instruction (Farama's env, FastRenderer frames) at
    # K = 2 on reach-v3 and push-v3 pinned, and on MT10: the paper-group recipe; the YAML recipe's reach-v3 run first
    pixel_group("reach", REACH_TASK, recipe="yaml"),
    *(pixel_group(name, task) for task, name in ((REACH_TASK, "reach"), (PUSH_TASK, "push"), ({}, "mt10"))),
    *sweep_groups(),
)


def continuation_group(start_group: str, temperature: float, variant: str = "") -> str:
    """The group of a :data:`CONTINUATIONS` entry: ``<start group>-then-T<temperature>[-<variant>]``."""
    return f"{start_group}-then-T{temperature}" + (f"-{variant}" if variant else "")


def continuation_groups(task_prefix: str) -> tuple[str, ...]:
    """The continuation groups whose start group begins with ``task_prefix`` (``"mt1-reach"``), in
    :data:`CONTINUATIONS` order."""
    return tuple(continuation_group(start, t, *v) for start, t, *v in CONTINUATIONS if start.startswith(task_prefix))


def continuation(
    start_group: str, temperature: float, seed: int, out: Path = RL_RESULTS, variant: str = ""
) -> Run | None:
    """16 more paper-group updates (group ``<start_group>-then-T<temperature>[-<variant>]``) from the final model
    of the finished run ``<start_group>-s<seed>``, on its task, at rollout temperature T, with a
    :data:`VARIANTS` entry's settings on top; None while the start has not finished."""
    start = f"{start_group}-s{seed}"
    record = out / "runs" / f"{start}.json"
    if not record.exists():
        return None
    extra = VARIANTS[variant] if variant else {}
    group = continuation_group(start_group, temperature, variant)
    own = out / "runs" / f"{group}-s{seed}.json"
    try:
        sft = str(final_model(start, out).relative_to(ROOT))
    except FileNotFoundError:  # a fresh clone of a run older than models/: logs/ is not committed
        if own.exists():  # done: its record holds the run as it was launched
            return Run(**json.loads(own.read_text())["run"])
        print(f"skipping {group}-s{seed}: the model of {start} is not on disk; re-run {start} first")
        return None
    env_id = json.loads(record.read_text())["run"]["env_id"]
    # reference "sft": the SFT zip the chain's first run started from (the KL anchor of entropy_term="reference_kl")
    root = out / "runs" / f"{start_group.split('-then-T')[0]}-s{seed}.json"
    reference = json.loads(root.read_text())["run"]["sft"] if extra.get("reference") == "sft" else None
    policy_kwargs = ", ".join(["denoising_steps=2", f"temperature={temperature}"] + (
        [extra["policy_kwargs"]] if "policy_kwargs" in extra else []))  # fmt: skip
    return Run(f"{group}-s{seed}", group, env_id, seed, CONTINUE_DECISIONS, sft=sft, reference=reference,
               policy_kwargs=f"dict({policy_kwargs})", env_kwargs=dict(extra.get("env_kwargs", {})),
               hyperparams={**GROUP, **extra.get("hyperparams", {})}, eval_episodes=MT1_EPISODES,
               resumable=True)  # fmt: skip


#: whether the BC-Gaussian groups launch after all others (a baseline whose recipe is in doubt): True while
#: zoo_configs/ppo_gaussian_bc.yml was at lr 1e-4, which destroyed the anchor (first push-v3 run, seed 0,
#: 2026-12-18: 1,511 of 1,536 updates stopped on target_kl in epoch 0, greedy success 0.605 -> 0.005); False since
#: its re-tuning to lr 1e-5 (benchmarks/results/bc_tune/results.md)
BC_LAST = False


def headline_rank(run: Run) -> int:
    """Where a headline run comes in launch order: every DVLA and BC-Gaussian group at seeds 0 and 1 first (the
    runs the issue's targets are decided on), then the from-scratch Gaussian groups at seed 0 (the costliest,
    about 1.5-2 h each, and no target of their own), the DVLA and BC groups at seed 2, and the from-scratch
    groups at seeds 1 and 2; seeds above 2 after all of them. With :data:`BC_LAST` the BC-Gaussian groups come
    after everything else."""
    from_bc = run.group.startswith("hl-gauss-bc-")
    if BC_LAST and from_bc:
        return 100 + run.seed
    scratch = run.group.startswith("hl-gauss-") and not from_bc
    return ((2, 4, 5) if scratch else (0, 1, 3))[run.seed] if run.seed < 3 else run.seed + 3


def runs(seeds: list[int], only: set[str], out: Path = RL_RESULTS) -> list[Run]:
    """The runs of the ``only`` sets (:data:`GROUPS`, then the continuations of finished runs), seed 0 of every
    group before the other seeds; the headline set alone in :func:`headline_rank` order (groups in their order
    within a rank)."""
    table: list[Run] = []
    for seed in seeds:
        table += [g.run(seed) for g in GROUPS if g.only in only and (g.max_seed is None or seed < g.max_seed)]
        if "continue" in only:
            table += [run for start, t, *v in CONTINUATIONS if (run := continuation(start, t, seed, out, *v))]
    return sorted(table, key=headline_rank) if only == {"headline"} else table


def run_folders(name: str, out: Path = RL_RESULTS) -> list[Path]:
    """A run's rl-zoo folders ``<env>_1, <env>_2, ...`` in order (a resumed run continues in a new one)."""
    return sorted((out / "logs" / name / "ppo").glob("*_[0-9]*"), key=lambda f: int(f.name.rpartition("_")[2]))


def resumed_episodes(name: str, folders: list[Path], out: Path = RL_RESULTS) -> pd.DataFrame:
    """The episodes of a run's rl-zoo ``folders`` joined into one run, without what an interrupted process redid
    (:func:`sb3_dvla.curves.load_resumed_episodes` with the starts its checkpoint folder logged)."""
    from sb3_dvla.callbacks.resume import read_starts
    from sb3_dvla.curves import load_resumed_episodes

    return load_resumed_episodes(folders, read_starts(checkpoint_folder(out / "logs" / name)))


def algorithm_folder_starts(folder: Path) -> list[tuple[float | None, float]]:
    """The start log of the run whose rl-zoo algorithm folder is ``folder`` (``logs/<run>/ppo``): the
    ``starts_of`` of :func:`sb3_dvla.curves.group_curve` for this script's layout."""
    from sb3_dvla.callbacks.resume import read_starts

    return read_starts(checkpoint_folder(Path(folder).parent))


def committed_model(name: str, out: Path = RL_RESULTS) -> Path:
    """Where ``rl_results.py`` keeps the policy of a finished resumable run (committed, unlike ``logs/``), so a
    continuation can start from it on a fresh clone."""
    return out / "models" / f"{name}.zip"


def final_model(name: str, out: Path = RL_RESULTS) -> Path:
    """The model zip a finished run saved (in its last folder that has one), else its :func:`committed_model`.

    :raises FileNotFoundError: if neither is on disk.
    """
    folders = [f for f in reversed(run_folders(name, out)) if any(f.glob("*.zip"))]
    if folders:
        return next(folders[0].glob("*.zip"))
    if committed_model(name, out).exists():
        return committed_model(name, out)
    raise FileNotFoundError(f"no model of {name}: logs/{name} (not committed) and models/{name}.zip are missing")
