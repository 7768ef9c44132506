"""The success-rate harness every result uses (SFT and RL alike).

Protocol: each *task unit* (a single-task id, or one task of an MT10/MT50 id pinned with ``fixed_task``) runs in
``n_envs`` parallel envs made with ``seed_pool=pool`` (``"validation"``, where choices are made, or ``"test"``,
where figures are reported: :mod:`sb3_dvla.protocol`) and seeded ``seed, seed+1, ...``; SB3's ``evaluate_policy``
gives every env its share of the ``episodes`` (so short, successful episodes are not over-counted); success is
the final ``info["is_success"]`` of an episode. With the default sparse reward an episode ends at its first
success, so this is success at any step. The 95 % interval is Wilson's score interval.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_dvla.data.views import View, check_same_view, sft_view
from sb3_dvla.envs.seeding import pool_name
from sb3_dvla.protocol import CHOICE_POOL, REPORT_POOL, TestLedger

MODES = ("deterministic", "stochastic")


def success_rate(model: Any, env: VecEnv, n_episodes: int = 100, deterministic: bool = True) -> float:
    """Fraction of ``n_episodes`` whose final ``info["is_success"]`` is true.

    :param model: anything with SB3's ``predict(obs, state, episode_start, deterministic)``.
    :raises ValueError: if the env never reports ``is_success``.
    """
    return float(np.mean(episode_successes(model, env, n_episodes, deterministic)))


def episode_successes(model: Any, env: VecEnv, n_episodes: int, deterministic: bool) -> list[bool]:
    """Per-episode success flags, via ``evaluate_policy`` (balanced across the env's sub-envs).

    The flags are ordered by (sub-env, episode index within it), not by when episodes finish: with the seed pool's
    own RNG the j-th episode of sub-env i is the same task variation for every agent, so two calls on the same
    seeded env pair up flag by flag (see :func:`paired_difference`).
    """
    by_key: dict[tuple[int, int], bool] = {}

    def record(local_vars: dict, _globals: dict) -> None:
        if local_vars["done"]:
            info = local_vars["info"]
            if "is_success" not in info:
                raise ValueError("the env reports no info['is_success']; wrap it with sb3_dvla.ActionChunkWrapper")
            i = int(local_vars["i"])
            by_key[(i, int(local_vars["episode_counts"][i]))] = bool(info["is_success"])

    evaluate_policy(model, env, n_eval_episodes=n_episodes, deterministic=deterministic, callback=record, warn=False)
    return [by_key[key] for key in sorted(by_key)]


def paired_difference(before: EvalRow, after: EvalRow) -> tuple[float, float]:
    """Success difference ``after - before`` on the same episodes, and its standard error.

    With per-episode outcomes ``a_j, b_j ∈ {0, 1}`` of the same ``n`` task variations, ``d_j = b_j - a_j``:
    ``mean = Σ d_j / n`` and ``se = sqrt(Σ (d_j - mean)² / (n (n - 1)))``. Episodes both solve (or both fail)
    cancel, so this is much tighter than the difference of two independent success rates.

    :raises ValueError: if either row has no ``outcomes`` or they differ in length.
    """
    if not before.outcomes or len(before.outcomes) != len(after.outcomes):
        raise ValueError(
            f"paired rows need per-episode outcomes of equal length, got {len(before.outcomes)} and "
            f"{len(after.outcomes)}: evaluate both with the same episodes, n_envs and seed"
        )
    d = np.array([int(b) - int(a) for a, b in zip(before.outcomes, after.outcomes, strict=True)], dtype=float)
    se = float(np.sqrt(d.var(ddof=1) / len(d))) if len(d) > 1 else float("nan")
    return float(d.mean()), se


@dataclass(frozen=True)
class OneSidedTest:
    """The outcome of :func:`one_sided_test`: which test, its statistic, its one-sided p and the level."""

    name: str  #: e.g. ``"paired t over 3 seeds"``
    statistic: float  #: t or z (±inf when the seeds agree exactly)
    p: float
    alpha: float = 0.05

    @property
    def passed(self) -> bool:
        """``p < alpha``: the data show the difference above the margin."""
        return self.p < self.alpha

    def __str__(self) -> str:
        symbol = "z" if self.name.startswith("paired-episode z") else "t"
        return f"{self.name}, {symbol} = {self.statistic:.2f}, one-sided p = {self.p:.3f}"


def one_sided_test(pairs: Sequence[tuple[float, float]], margin: float = 0.0, alpha: float = 0.05) -> OneSidedTest:
    """Test ``H0: mean difference <= margin`` against ``H1: > margin`` from per-seed paired differences.

    ``pairs``: one ``(d_s, se_s)`` per seed, as :func:`paired_difference` gives them (``after - before`` on the same
    episodes). With ``n >= 2`` seeds, the paired t over seeds:

        t = (d̄ - margin) / (s / √n),   s² = Σ (d_s - d̄)² / (n - 1),   p = P(T_{n-1} >= t),

    which counts the training's seed-to-seed noise. With one seed, the paired-episode z test of that seed:
    ``z = (d - margin) / se``, ``p = P(Z >= z)`` (episodes only: provisional). When the spread is zero, ``p`` is 0
    if the mean is above the margin and 1 otherwise (a tie at the margin is not a win).

    :raises ValueError: with no pairs.
    """
    from scipy import stats

    if not pairs:
        raise ValueError("one_sided_test needs at least one seed's paired difference")
    d = np.array([p[0] for p in pairs], dtype=float)
    n = len(d)
    if n == 1:
        name, spread = "paired-episode z (1 seed)", float(pairs[0][1])
    else:
        name, spread = f"paired t over {n} seeds", float(d.std(ddof=1) / math.sqrt(n))
    gap = float(d.mean() - margin)
    if spread <= 1e-12 * max(1.0, abs(gap)) or not math.isfinite(spread):  # the seeds agree (to rounding)
        statistic = math.inf if gap > 0 else -math.inf if gap < 0 else 0.0
        return OneSidedTest(name, statistic, 0.0 if gap > 0 else 1.0, alpha)
    statistic = gap / spread
    p = float(stats.norm.sf(statistic) if n == 1 else stats.t.sf(statistic, df=n - 1))
    return OneSidedTest(name, statistic, p, alpha)


def first_episodes(outcomes: str, episodes: int, n_envs: int) -> str:
    """The outcomes an ``episodes``-episode evaluation would have, taken from a longer one with the same task,
    ``n_envs`` and seed: the first ``episodes / n_envs`` of each sub-env's block. Each sub-env draws its
    variations with its own RNG, so its j-th episode is the same variation whatever the total (both counts must
    split evenly over the sub-envs).

    :raises ValueError: when a count does not split evenly, or asks for more than there is.
    """
    per, sub = len(outcomes) // n_envs, episodes // n_envs
    if len(outcomes) % n_envs or episodes % n_envs or sub > per:
        raise ValueError(f"cannot take {episodes} episodes out of {len(outcomes)} in {n_envs} equal sub-env blocks")
    return "".join(outcomes[i * per : i * per + sub] for i in range(n_envs))


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for ``z = 1.96``)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class TaskUnit:
    """One task to evaluate: an env id, and the task index for MT10/MT50 ids (``None`` otherwise)."""

    env_id: str
    fixed_task: int | None = None

    @property
    def name(self) -> str:
        from sb3_dvla.envs import suite_of
        from sb3_dvla.envs.metaworld import benchmark_tasks

        tasks = benchmark_tasks(self.env_id)
        if self.fixed_task is None or tasks is None:
            return self.env_id.removeprefix("sb3_dvla/")
        return f"{suite_of(self.env_id)[1]}/{tasks[self.fixed_task]}"  # e.g. MT10/reach-v3


def task_units(env_ids: Sequence[str | TaskUnit]) -> list[TaskUnit]:
    """Expand MT10/MT50 ids into one unit per task; a :class:`TaskUnit` (one pinned task) is kept as it is."""
    from sb3_dvla.envs.metaworld import benchmark_tasks

    units: list[TaskUnit] = []
    for env_id in env_ids:
        if isinstance(env_id, TaskUnit):
            units.append(env_id)
            continue
        tasks = benchmark_tasks(env_id)
        if tasks is not None:
            units.extend(TaskUnit(env_id, i) for i in range(len(tasks)))
        else:
            units.append(TaskUnit(env_id))
    return units


EVAL_BACKENDS = ("metaworld", "envpool", "metaworld+envpool-variations")


def make_eval_env(
    unit: TaskUnit,
    n_envs: int,
    seed: int,
    chunk_size: int | None,
    pool: str = CHOICE_POOL,
    backend: str = "metaworld",
    env_kwargs: Mapping[str, Any] | None = None,
) -> VecEnv:
    """``n_envs`` envs of a task unit on the seed pool ``pool`` (validation or test), seeded ``seed + i``.

    :param env_kwargs: more ``gym.make`` kwargs: an observation mode (``obs_mode``, ``instruction``, ``camera``,
        ``image_size``, ``paraphrase``); not with ``"metaworld+envpool-variations"``.
    :param backend: ``"metaworld"`` (the suite ids as registered: Farama's env for Meta-World), ``"envpool"``
        (``backend="envpool"``: EnvPool's C++ Meta-World, whose variations are the ``(env seed, episode)`` streams
        of :mod:`sb3_dvla.envs.envpool_backend`), or ``"metaworld+envpool-variations"`` (Farama's env placing
        those same variations, :func:`sb3_dvla.envs.envpool_variations.farama_following`): the last two meet the
        same variations in the same slots, so a model's outcomes pair across the two simulators.
    """
    if pool_name(pool) not in (CHOICE_POOL, REPORT_POOL):
        raise ValueError(f"evaluation runs on the 'validation' or the 'test' pool, got {pool!r}")
    if backend not in EVAL_BACKENDS:
        raise ValueError(f"unknown evaluation backend {backend!r}; use one of {EVAL_BACKENDS}")
    kwargs: dict[str, Any] = dict(env_kwargs or {}, seed_pool=pool_name(pool), chunk_size=chunk_size)
    if unit.fixed_task is not None:
        kwargs["fixed_task"] = unit.fixed_task
    if backend == "metaworld+envpool-variations":
        if env_kwargs:
            raise ValueError(f"backend {backend!r} takes no env_kwargs (got {sorted(env_kwargs)}): use 'metaworld'")
        from sb3_dvla.envs import suite_of
        from sb3_dvla.envs.envpool_backend import draw_env_seeds
        from sb3_dvla.envs.envpool_variations import farama_following
        from sb3_dvla.envs.metaworld_tasks import EPISODE_STEPS
        from sb3_dvla.envs.seeding import resolve_pool

        task = suite_of(unit.env_id)[1] or ""
        seeds = [int(draw_env_seeds(resolve_pool(pool_name(pool)), seed + i, 1)[0]) for i in range(n_envs)]

        def following(env_seed: int) -> Callable[[], gym.Env]:
            stack: dict[str, Any] = dict(chunk_size=chunk_size, reward="sparse", episode_steps=EPISODE_STEPS)
            return lambda: Monitor(farama_following(task, env_seed, unit.fixed_task, **stack))

        venv = DummyVecEnv([following(e) for e in seeds])
    else:
        if backend == "envpool":
            kwargs["backend"] = "envpool"
        venv = DummyVecEnv([lambda: Monitor(gym.make(unit.env_id, **kwargs))] * n_envs)
    venv.seed(seed)
    return venv


@dataclass
class EvalRow:
    """Success of one (task, K, decoding mode)."""

    task: str
    env_id: str
    fixed_task: int | None
    denoising_steps: int
    mode: str
    episodes: int
    successes: int
    success_rate: float
    ci_low: float
    ci_high: float
    outcomes: str = ""  # per-episode success ("1"/"0"), ordered as episode_successes orders them
    pool: str = CHOICE_POOL  #: the seed pool of the episodes (rows saved before pools had names: the validation pool)
    backend: str = "metaworld"  #: the simulator and variations (:func:`make_eval_env`; rows saved before: Farama's)


def evaluate_units(
    agent_for_k: Callable[[int], Any],
    units: Sequence[TaskUnit],
    steps: Sequence[int],
    episodes: int,
    *,
    modes: Sequence[str] = MODES,
    n_envs: int = 8,
    seed: int = 0,
    chunk_size: int | None = 8,
    pool: str = CHOICE_POOL,
    backend: str = "metaworld",
    env_kwargs: Mapping[str, Any] | None = None,
) -> list[EvalRow]:
    """Evaluate ``agent_for_k(K)`` on every unit, K and mode (the low-level loop: :func:`evaluate_model` adds the
    test pool's once-per-model rule).

    :param agent_for_k: returns an object with SB3's ``predict`` decoding with ``K`` steps.
    :param pool: ``"validation"`` or ``"test"``; every row records it.
    :param backend: the simulator and its variations (:func:`make_eval_env`).
    :param env_kwargs: more ``gym.make`` kwargs (:func:`make_eval_env`).
    """
    rows = []
    for unit in units:
        venv = make_eval_env(unit, min(n_envs, episodes), seed, chunk_size, pool, backend, env_kwargs)
        for k in steps:
            agent = agent_for_k(k)
            for mode in modes:
                venv.seed(seed)  # every (K, mode) sees the same episodes
                flags = episode_successes(agent, venv, episodes, deterministic=mode == "deterministic")
                low, high = wilson_interval(sum(flags), len(flags))
                rows.append(
                    EvalRow(
                        unit.name,
                        unit.env_id,
                        unit.fixed_task,
                        k,
                        mode,
                        len(flags),
                        sum(flags),
                        sum(flags) / len(flags),
                        low,
                        high,
                        "".join("1" if f else "0" for f in flags),
                        pool_name(pool),
                        backend,
                    )
                )
        venv.close()
    return rows


def evaluate_model(
    model: BaseAlgorithm,
    env_ids: Sequence[str | TaskUnit],
    steps: Sequence[int] | None,
    episodes: int,
    *,
    ledger: TestLedger | None = None,
    name: str = "",
    **kwargs: Any,
) -> list[EvalRow]:
    """Evaluate a ``DVLAPolicy`` model at every ``K`` in ``steps`` (``None``: with the policy's own, per-task
    ``K``); warns for tasks it was not SFT-trained on.

    :param ledger: needed with ``pool="test"``: the model is checked against it before the run and claimed in it
        after (:class:`TestLedger`), so a second test-pool evaluation of the same weights is refused.
    :param name: what the ledger calls the model (default: its class name).
    :param kwargs: :func:`evaluate_units`'s (``modes``, ``n_envs``, ``seed``, ``pool``, ``backend``,
        ``env_kwargs``). ``env_kwargs`` defaults to the observation mode the model was SFT-trained on
        (:func:`view_kwargs`); ``paraphrase`` among them evaluates a held-out instruction.
    :raises ValueError: if the model's observation space is not the eval env's (another observation mode).
    """
    from sb3_dvla.policy import DVLAPolicy

    policy = model.policy
    if not isinstance(policy, DVLAPolicy):
        raise ValueError("evaluate_model needs a DVLAPolicy model; use evaluate_units for other agents")
    units = task_units(env_ids)
    kwargs["env_kwargs"] = {**view_kwargs(model), **(kwargs.get("env_kwargs") or {})}
    check_model_sees(model, units[0], kwargs["env_kwargs"])
    info = getattr(model, "sft_info", {}) or {}
    if info.get("env_kwargs") is not None and info.get("env_id"):
        try:  # another camera or size gives the same space: said, not refused (a probe may mean it)
            check_same_view(info["env_kwargs"], info["env_id"], View.of_kwargs(kwargs["env_kwargs"]), "the model")
        except ValueError as error:
            warnings.warn(str(error), stacklevel=2)
    trained = info.get("tasks")
    if trained is not None:
        known = {tuple(t) for t in trained}
        for unit in units:
            if (unit.env_id, unit.fixed_task) not in known and (unit.env_id, None) not in known:
                warnings.warn(
                    f"the model was not trained on {unit.name} (SFT tasks: {sorted(known, key=str)})", stacklevel=2
                )
    if pool_name(kwargs.get("pool", CHOICE_POOL)) != REPORT_POOL:
        return _evaluate_dvla(model, units, steps, episodes, **kwargs)
    if ledger is None:
        raise ValueError("a test-pool evaluation needs ledger=TestLedger(path) (sb3-dvla eval --ledger FILE): "
                         "each model is evaluated on the test pool once")  # fmt: skip
    with ledger.once(model, name or type(model).__name__):  # claimed after the run, before anyone sees its figures
        return _evaluate_dvla(model, units, steps, episodes, **kwargs)


def view_kwargs(model: BaseAlgorithm) -> dict[str, Any]:
    """The observation-mode kwargs (:data:`sb3_dvla.data.views.VIEW_KEYS`) of the env a model was SFT-trained in (its
    ``sft_info``), ``{}`` for a state model or one without SFT record."""
    return sft_view(getattr(model, "sft_info", None))


def sb3_layout(space: gym.spaces.Space) -> gym.spaces.Space:
    """``space`` as SB3 hands it to a policy: channel-last image boxes transposed (``VecTransposeImage``)."""
    from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
    from stable_baselines3.common.vec_env import VecTransposeImage

    if isinstance(space, gym.spaces.Dict):
        return gym.spaces.Dict({k: sb3_layout(s) for k, s in space.spaces.items()})
    if isinstance(space, gym.spaces.Box) and is_image_space(space) and not is_image_space_channels_first(space):
        return VecTransposeImage.transpose_space(space)
    return space


def check_model_sees(model: BaseAlgorithm, unit: TaskUnit, env_kwargs: Mapping[str, Any]) -> None:
    """:raises ValueError: if ``unit``'s env with ``env_kwargs`` observes another space than the model, saying
    which kwargs to pass."""
    kwargs = {**env_kwargs, **({"fixed_task": unit.fixed_task} if unit.fixed_task is not None else {})}
    env = gym.make(unit.env_id, **kwargs, chunk_size=model.action_space.shape[0])  # type: ignore[index]
    space = env.observation_space
    env.close()
    space = sb3_layout(space)  # SB3 transposed the model's env's channel-last images
    if space != model.observation_space:
        raise ValueError(f"the model observes {model.observation_space}, {unit.env_id} with env_kwargs "
                         f"{dict(env_kwargs)} gives {space}: pass the observation mode the model was trained on "
                         "(env_kwargs / --env-kwargs obs_mode=..., instruction=...)")  # fmt: skip


def _evaluate_dvla(
    model: BaseAlgorithm, units: list[TaskUnit], steps: Sequence[int] | None, episodes: int, **kwargs: Any
) -> list[EvalRow]:
    """:func:`evaluate_model`'s loop: every unit at every ``K`` (``None``: each unit's own ``K``)."""
    from sb3_dvla.policy import DVLAPolicy

    policy = model.policy
    assert isinstance(policy, DVLAPolicy)
    chunk_size = policy.tokenizer.chunk_size
    if steps is None:  # the policy's own K: per task for a hybrid mapping; rows record the K each task used
        return [
            row
            for unit in units
            for row in evaluate_units(
                lambda _k: model,
                [unit],
                [policy.steps.for_task(unit.fixed_task)],
                episodes,
                chunk_size=chunk_size,
                **kwargs,
            )
        ]
    original = policy.steps.to_spec()

    def agent_for_k(k: int) -> BaseAlgorithm:
        policy.set_denoising_steps(k)
        return model

    try:
        return evaluate_units(agent_for_k, units, steps, episodes, chunk_size=chunk_size, **kwargs)
    finally:
        policy.set_denoising_steps(original)


def write_results(rows: Sequence[EvalRow], out_dir: str | Path, title: str = "") -> dict[str, str]:
    """Write ``eval.json``, ``eval.csv`` and ``eval.png`` (success vs K per task, 95 % intervals)."""
    from matplotlib.figure import Figure  # no pyplot: no backend switch, no global figure state

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = [asdict(r) for r in rows]
    (out / "eval.json").write_text(json.dumps(dict(protocol=__doc__, rows=records), indent=2))
    with open(out / "eval.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(records[0]))
        writer.writeheader()
        writer.writerows(records)
    tasks = list(dict.fromkeys(r.task for r in rows))
    fig = Figure(figsize=(5 * len(MODES) + 2.5, 4))
    axes = fig.subplots(1, len(MODES), sharey=True, squeeze=False)
    for ax, mode in zip(axes[0], MODES, strict=True):
        for task in tasks:
            sel = sorted((r for r in rows if r.task == task and r.mode == mode), key=lambda r: r.denoising_steps)
            if not sel:
                continue
            x = [r.denoising_steps for r in sel]
            y = np.array([r.success_rate for r in sel])
            err = np.array([[r.success_rate - r.ci_low for r in sel], [r.ci_high - r.success_rate for r in sel]])
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=task)
        ax.set_title(f"{title} {mode} decoding".strip())
        ax.set_xlabel("denoising steps K")
        ks = sorted({r.denoising_steps for r in rows})
        if ks[0] > 0:  # K = 0 marks agents without denoising steps (Gaussian PPO, the continuous BC anchor)
            ax.set_xscale("log", base=2)
        ax.set_xticks(ks, [str(k) for k in ks])
        ax.set_ylim(-0.02, 1.02)
    axes[0][0].set_ylabel("success rate (95 % CI)")
    axes[0][-1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.tight_layout()
    fig.savefig(out / "eval.png", dpi=100)
    return {kind: str(out / f"eval.{kind}") for kind in ("json", "csv", "png")}
