"""The paper's Table 4 for this library: latency, FLOPs, replay speed and time per PPO update for K = 1, 2, 4 and
hybrid, for the default policy and a larger one, with ``PPO("MlpPolicy")`` as the reference row.

Protocol (one script run; every config in its own subprocess, so its peak memory is its own):

- env: ``sb3_dvla/MetaWorld-MT10-v3`` (39-float state + a 10-way one-hot task id, chunks of ``H = 8`` steps of
  ``D = 4``, so ``L = 32`` tokens); the hybrid row uses the per-task K of ``zoo_configs/ppo.yml``'s MT10 entry;
- ``predict`` latency per action chunk at batch 1 and batch ``--n-envs`` (16, the recipe's): median and p95 over
  ``--calls`` warm calls on recorded observations (every task appears in the batch);
- FLOPs per chunk counted by ``torch.utils.flop_counter`` next to the analytic count
  (:meth:`sb3_dvla.diffusion.denoiser.Denoiser.pass_flops`);
- ``evaluate_actions`` forward + backward at the recipe's minibatch (512): time, FLOP/s (counted), and its share of
  the dense-matmul FLOP/s this machine reaches at one thread in the same process (a square float32 ``mm``);
- one PPO update at the paper-group recipe's settings (``--n-envs`` x ``--n-steps`` decisions, 512-decision
  minibatches, 1 epoch): wall time split into simulator (``VecEnv.step``), rollout policy calls (the rest of the
  rollout), replay (``evaluate_actions`` forward) and the rest of ``train()`` (backward, optimizer, bookkeeping);
- peak resident memory of the config's process (``ru_maxrss``).

One torch thread; run it on idle cores (nothing else running) or the times mean nothing.

``--update-only --batches recipe`` times only the PPO update, on the envs the headline runs train on: the MT10 id
with tasks sampled per episode and same-variation groups of 8 (``VariationGroups``, as the paper-group recipe of
``zoo_configs/ppo.yml``), so that a per-task K map meets the task mix of a real batch instead of every task in
every batch (every env's ten task simulators are built before the timing, as a long run has them); ``--steps``
picks the K configs, among them the maps ``sb3-dvla select-k`` chose for the headline SFT zips (``hybrid-sft10``,
``hybrid-sft50``). Its rows run back to back in one script run, so they compare.

    python benchmarks/efficiency.py                    # writes benchmarks/results/efficiency.{json,md}
    python benchmarks/efficiency.py --n-steps 64 --calls 50 --out /tmp/eff   # a quick look
    python benchmarks/efficiency.py --update-only --batches recipe --archs default \
        --steps K=1,K=2,K=4,hybrid-sft10,hybrid-sft50 --out benchmarks/results/efficiency_recipe
"""

from __future__ import annotations

import argparse
import itertools
import json
import platform
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from experiments import MT10_DEFAULTS, MT10_SFT, hybrid_map  # benchmarks/experiments.py

RESULTS = Path(__file__).parent / "results"
ENV_ID = "sb3_dvla/MetaWorld-MT10-v3"
#: the full table's hybrid row: select-k's map for the earlier 50-demo MT10 SFT zip (the history groups' map)
HYBRID = hybrid_map(MT10_SFT)
ARCHS = {"default": {}, "large": dict(embed_dim=256, n_layers=4, n_heads=8)}
STEPS: dict[str, Any] = {"K=1": 1, "K=2": 2, "K=4": 4, "hybrid": HYBRID}
DEFAULT_STEPS = tuple(STEPS)  #: the full table's K configs
for _demos, _sft in MT10_DEFAULTS.items():  # the per-task K of the headline runs' SFT zips
    STEPS[f"hybrid-sft{_demos}"] = hybrid_map(_sft)
BATCHES = ("pinned", "recipe")  #: every task in every batch / the paper-group recipe's sampled tasks and groups
MINIBATCH = 512
CHUNK = 8  #: simulator steps per DVLA decision (the MT10 id's chunk size)
TASK_SLICE = (39, 49)  #: the one-hot task id in MT10's observation, which the hybrid map reads


def dvla_kwargs(steps: Any, arch: dict[str, Any]) -> dict[str, Any]:
    """``DVLAPolicy`` kwargs of one config: its K (an int or the hybrid map) and architecture."""
    return dict(denoising_steps=steps, task_slice=TASK_SLICE, **arch)


def percentiles(fn: Callable[[], object], calls: int) -> dict[str, float]:
    """Median and p95 wall time of ``fn`` in milliseconds over ``calls`` calls after 20 warm-up calls."""
    for _ in range(20):
        fn()
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return dict(median_ms=round(float(np.median(times)), 4), p95_ms=round(float(np.percentile(times, 95)), 4))


def counted_flops(fn: Callable[[], object]) -> int:
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def matmul_flops_per_s(size: int = 1024, calls: int = 20) -> float:
    """Dense float32 ``(n, n) @ (n, n)`` FLOP/s at the current thread count (median of ``calls``)."""
    a, b = th.randn(size, size), th.randn(size, size)
    ms = percentiles(lambda: a @ b, calls)["median_ms"]
    return 2 * size**3 / (ms / 1e3)


class Timed:
    """Wraps a callable and accumulates its wall time in seconds."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn, self.seconds = fn, 0.0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - start


def make_model(policy: str, steps: Any, arch: dict[str, Any], args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """A PPO at the paper-group recipe's update shape on ``args.n_envs`` MT10 envs: each env pinned to one task, so
    every batch holds every task (``--batches pinned``), or the MT10 id's envs with a task sampled per episode in
    same-variation groups of 8, as the recipe trains (``--batches recipe``; DVLA only)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecEnv

    import sb3_dvla
    from sb3_dvla.envs.metaworld import make_metaworld_vec_env

    chunk = CHUNK if policy == "DVLAPolicy" else None
    env: VecEnv
    if args.batches == "recipe":
        env = sb3_dvla.VariationGroups(make_vec_env(ENV_ID, n_envs=args.n_envs, seed=0), group_size=8, seed=0)
        for task in range(10):  # build every env's ten task envs now: a long run pays this once, not per update
            env.env_method("_env", task)
    else:
        env = make_metaworld_vec_env("MT10", seed=0, tasks=[i % 10 for i in range(args.n_envs)], chunk_size=chunk)
    kwargs: dict[str, Any] = {}
    if policy == "DVLAPolicy":
        kwargs = dvla_kwargs(steps, arch)
    ppo = dict(n_steps=args.n_steps, batch_size=MINIBATCH, n_epochs=1, learning_rate=3e-5)
    return PPO(policy, env, seed=0, policy_kwargs=kwargs or None, **ppo)


def latency_rows(model: Any, obs: np.ndarray, calls: int) -> dict[str, Any]:
    """``predict`` latency (deterministic, as deployed) at batch 1 (one env's observation per call, in turn) and
    at the envs' batch; FLOPs per chunk, counted by torch and analytic (one conditioning map and ``K_b`` denoiser
    passes per decision ``b``), over the envs' batch."""
    from sb3_dvla import DVLAPolicy

    one_by_one = itertools.cycle([obs[i : i + 1] for i in range(len(obs))])  # batch 1 visits every env's task
    row: dict[str, Any] = {
        "predict_batch1": percentiles(lambda: model.predict(next(one_by_one), deterministic=True), calls),
        f"predict_batch{len(obs)}": percentiles(lambda: model.predict(obs, deterministic=True), calls),
    }
    row["flops_per_chunk_counted"] = counted_flops(lambda: model.predict(obs, deterministic=True)) // len(obs)
    policy = model.policy
    if isinstance(policy, DVLAPolicy):
        obs_t, _ = policy.obs_to_tensor(obs)
        k_mean = float(policy.steps.for_obs(obs_t, len(obs), policy.device).float().mean())
        denoiser = policy.denoiser
        row["mean_k"] = k_mean
        row["flops_per_chunk_analytic"] = round(denoiser.condition_flops(1) + k_mean * denoiser.pass_flops(1))
    return row


def replay_row(model: Any, args: argparse.Namespace, matmul: float) -> dict[str, Any]:
    """``evaluate_actions`` forward + backward on one 512-decision minibatch of the last rollout."""
    buffer = model.rollout_buffer
    batch = next(buffer.get(MINIBATCH))
    policy = model.policy

    def step() -> None:
        values, log_prob, entropy = policy.evaluate_actions(batch.observations, batch.actions)
        (log_prob.mean() + values.mean() + (0 if entropy is None else entropy.mean())).backward()
        policy.zero_grad(set_to_none=True)

    timing = percentiles(step, max(5, args.calls // 10))
    flops = counted_flops(step)
    per_s = flops / (timing["median_ms"] / 1e3)
    return dict(**timing, flops=flops, flops_per_s=round(per_s), share_of_matmul=round(per_s / matmul, 4))


def update_row(model: Any) -> dict[str, Any]:
    """One rollout + one update, timed by parts."""
    env = model.get_env()
    env_step, replay = Timed(env.step), Timed(model.policy.evaluate_actions)
    env.step, model.policy.evaluate_actions = env_step, replay  # instance attributes: this model only
    collect, train = Timed(model.collect_rollouts), Timed(model.train)
    model.collect_rollouts, model.train = collect, train
    start = time.perf_counter()
    model.learn(model.n_steps * model.n_envs, reset_num_timesteps=False)
    total = time.perf_counter() - start
    sim_steps = model.n_steps * model.n_envs * (CHUNK if model.policy.__class__.__name__ == "DVLAPolicy" else 1)
    return dict(
        total_s=round(total, 3),
        simulator_s=round(env_step.seconds, 3),
        rollout_policy_s=round(collect.seconds - env_step.seconds, 3),
        replay_forward_s=round(replay.seconds, 3),
        train_rest_s=round(train.seconds - replay.seconds, 3),
        other_s=round(total - collect.seconds - train.seconds, 3),
        decisions=model.n_steps * model.n_envs,
        sim_steps=sim_steps,
    )


def inference_mode_row(model: Any, obs: np.ndarray, calls: int) -> dict[str, Any]:
    """The rollout's policy call (``forward`` under ``no_grad``, as ``collect_rollouts`` calls it) with and without
    ``torch.inference_mode`` inside (``DVLAPolicy.inference_mode``, the default on; MlpPolicy: an outer
    ``inference_mode`` instead of ``no_grad``), alternating call by call on the same observations."""
    from sb3_dvla import DVLAPolicy

    policy = model.policy
    dvla = isinstance(policy, DVLAPolicy)
    obs_t, _ = policy.obs_to_tensor(obs)
    times: dict[str, list[float]] = {"no_grad": [], "inference_mode": []}
    for i in range(2 * (calls + 20)):
        on = i % 2 == 1
        if dvla:
            policy.inference_mode = on
        start = time.perf_counter()
        with th.inference_mode() if on and not dvla else th.no_grad():
            policy(obs_t)
        if i >= 40:  # 20 warm-up calls of each
            times["inference_mode" if on else "no_grad"].append((time.perf_counter() - start) * 1e3)
    if dvla:
        policy.inference_mode = True
    timings = {name: dict(median_ms=round(float(np.median(t)), 4), p95_ms=round(float(np.percentile(t, 95)), 4))
               for name, t in times.items()}  # fmt: skip
    ratio = timings["inference_mode"]["median_ms"] / timings["no_grad"]["median_ms"]
    return dict(**timings, ratio=round(ratio, 3))


def run_config(policy: str, arch: str, steps: str, args: argparse.Namespace) -> dict[str, Any]:
    th.set_num_threads(1)
    th.manual_seed(0)
    model = make_model(policy, STEPS.get(steps), ARCHS.get(arch, {}), args)
    if args.update_only:
        k = STEPS[steps]  # an int or a per-task map
        return dict(policy=policy, arch=arch, steps=steps, update=update_row(model),
                    map_mean_k=float(np.mean(list(k.values())) if isinstance(k, dict) else k))  # fmt: skip
    matmul = matmul_flops_per_s()
    obs = model.get_env().reset()
    row: dict[str, Any] = dict(policy=policy, arch=arch, steps=steps, matmul_flops_per_s=round(matmul))
    row.update(latency_rows(model, obs, args.calls))
    row["rollout_forward"] = inference_mode_row(model, obs, args.calls)
    row["update"] = update_row(model)  # also fills the rollout buffer replay_row reads
    row["replay"] = replay_row(model, args, matmul)
    row["peak_rss_mib"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    return row


NO_INFERENCE_MODE = " (inference_mode off)"  #: interleaved-latency name suffix: the model with the flag off
COMPILED = " (compile_predict)"  #: interleaved-latency name suffix: a twin whose predict runs torch.compile


def interleaved_latency(args: argparse.Namespace) -> dict[str, Any]:
    """``predict`` latency at batch 1 of every K (and MlpPolicy) measured in one process (:func:`alternating_latency`):
    ``round_robin`` (call ``i`` of each model back to back) for every model, ``warm`` (blocks of :data:`BLOCK`)
    for MlpPolicy and the default architecture. Median and p95 ms."""
    from stable_baselines3 import PPO

    from sb3_dvla.envs.metaworld import make_metaworld_vec_env

    th.set_num_threads(1)
    th.manual_seed(0)
    tasks = [i % 10 for i in range(args.n_envs)]
    chunked = make_metaworld_vec_env("MT10", seed=0, tasks=tasks, chunk_size=CHUNK)
    plain = make_metaworld_vec_env("MT10", seed=0, tasks=tasks, chunk_size=None)
    models: dict[str, tuple[Any, Any]] = {"MlpPolicy": (PPO("MlpPolicy", plain, seed=0), plain.reset())}
    for arch in args.archs.split(","):
        for steps, spec in ((k, STEPS[k]) for k in DEFAULT_STEPS):
            model = PPO("DVLAPolicy", chunked, seed=0, policy_kwargs=dvla_kwargs(spec, ARCHS[arch]))
            models[f"{arch} {steps}"] = models[f"{arch} {steps}{NO_INFERENCE_MODE}"] = (model, chunked.reset())
            twin = PPO("DVLAPolicy", chunked, seed=0, policy_kwargs=dvla_kwargs(spec, ARCHS[arch]))
            twin.policy.load_state_dict(model.policy.state_dict())
            twin.policy.compile_predict()  # type: ignore[operator]  # DVLAPolicy's; same weights, torch.compile
            models[f"{arch} {steps}{COMPILED}"] = (twin, chunked.reset())
    round_robin = alternating_latency(models, args.calls, block=1)
    # warm caches: BLOCK calls of one model in a row (the first of each block not counted), the blocks alternating
    # between the models, for MlpPolicy and the default architecture's eager and compiled models
    warm = {n: m for n, m in models.items() if n == "MlpPolicy" or (n.startswith("default ") and NO_INFERENCE_MODE
                                                                       not in n)}  # fmt: skip
    return dict(round_robin=round_robin, warm=alternating_latency(warm, args.calls, block=BLOCK))


BLOCK = 25  #: calls per block of the warm-cache latency (``alternating_latency``)


def alternating_latency(
    models: dict[str, tuple[Any, np.ndarray]], calls: int, block: int, warmup: int = 20, batch: int = 1
) -> dict[str, Any]:
    """``predict`` latency of each model on ``batch`` observations per call (default 1), median and p95 ms over
    ``calls`` counted calls: rounds in which every model runs ``block`` calls in a row, so a slow spell of the
    machine hits every model alike. With ``block = 1`` (round-robin) each call finds the caches full of the other
    models; with a longer block all but the first call of a block (not counted) run warm, as a deployed policy
    does. ``warmup`` uncounted rounds first. A model is anything with SB3's ``predict``."""
    counted = max(1, block - 1)
    times: dict[str, list[float]] = {name: [] for name in models}
    for i in range(-(-calls // counted) + warmup):
        for name, (model, obs) in models.items():
            policy = getattr(model, "policy", None)
            if hasattr(policy, "inference_mode") and not name.endswith(COMPILED):
                policy.inference_mode = not name.endswith(NO_INFERENCE_MODE)  # type: ignore[union-attr]
            for j in range(block):
                first = (i * block + j) * batch
                x = np.take(obs, range(first, first + batch), axis=0, mode="wrap")
                start = time.perf_counter()
                model.predict(x, deterministic=True)
                if i >= warmup and (block == 1 or j > 0):  # warm-up rounds and each block's first call not counted
                    times[name].append((time.perf_counter() - start) * 1e3)
    return {name: dict(median_ms=round(float(np.median(t)), 4), p95_ms=round(float(np.percentile(t, 95)), 4))
            for name, t in times.items()}  # fmt: skip


def linear_fit(latency: dict[str, dict[str, float]], arch: str, suffix: str = "") -> dict[str, float]:
    """Least squares ``latency = overhead + per_step · K`` over one architecture's fixed-K interleaved medians
    (of the model variant named by ``suffix``)."""
    k = np.array([1, 2, 4])
    ms = np.array([latency[f"{arch} K={j}{suffix}"]["median_ms"] for j in k])
    per_step, overhead = np.polyfit(k, ms, 1)
    return dict(overhead_ms=round(float(overhead), 4), per_step_ms=round(float(per_step), 4))


def git_commit() -> str:
    """The checked-out commit (with ``+dirty`` when the tree has uncommitted changes), or ``"unknown"``."""
    root = Path(__file__).resolve().parents[1]
    try:
        git = ["git", "-C", str(root)]
        head = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty else "")


def add_latency(result: dict[str, Any], args: argparse.Namespace) -> None:
    """The interleaved batch-1 latencies and their fit in ``K``, into ``result``."""
    latency = interleaved_latency(args)
    result["latency_interleaved"], result["latency_warm"] = latency["round_robin"], latency["warm"]
    result["latency_measured_at"] = dict(commit=git_commit(), date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    result["latency_fit"] = {
        f"{a}{suffix}": linear_fit(result["latency_interleaved"], a, suffix)
        for a in args.archs.split(",")
        for suffix in ("", COMPILED)
    }
    result["latency_fit_warm"] = {f"default{suffix}": linear_fit(latency["warm"], "default", suffix)
                                  for suffix in ("", COMPILED)}  # fmt: skip


def markdown(result: dict[str, Any]) -> str:
    """The page of a record: the full table, or :func:`update_markdown` of an ``--update-only`` one."""
    if result["protocol"].get("update_only"):
        return update_markdown(result)
    rows, batch = result["rows"], f"predict_batch{result['protocol']['n_envs']}"
    mlp = next(r for r in rows if r["policy"] == "MlpPolicy")
    lines = [
        "# Efficiency (benchmarks/efficiency.py)",
        "",
        f"{result['protocol']['env']}, one torch thread, {result['machine']['platform']}, torch "
        f"{result['machine']['torch']}. Latency: median (p95) of {result['protocol']['calls']} warm `predict` calls "
        f"per action chunk (8 simulator steps; MlpPolicy: one step). Update: one rollout of "
        f"{result['protocol']['n_envs']} x {result['protocol']['n_steps']} decisions and one epoch of "
        f"{MINIBATCH}-decision minibatches; its `policy` part is everything outside `VecEnv.step` (rollout policy "
        "calls, replay, the rest of `train()`), the part that depends on K; the simulator part is the same work for "
        "every row and varies by about 10 % between rows run minutes apart. Replay: `evaluate_actions` forward + "
        "backward on one minibatch.",
        "",
        "| policy | K | predict, batch 1 (ms) | per sim step vs MlpPolicy | predict, batch "
        f"{result['protocol']['n_envs']} (ms) | FLOPs / chunk (torch) | analytic / torch | update (s) | simulator "
        "| policy | rollout policy | replay fwd | rest of train | replay (ms) | replay GFLOP/s | share of matmul "
        "| peak RSS (MiB) |",
        "|---" * 17 + "|",
    ]
    for r in rows:
        chunk = CHUNK if r["policy"] == "DVLAPolicy" else 1
        b1 = r["predict_batch1"]
        per_step = b1["median_ms"] / chunk / mlp["predict_batch1"]["median_ms"]
        analytic = r.get("flops_per_chunk_analytic")
        agree = f"{analytic / r['flops_per_chunk_counted']:.3f}" if analytic else "-"
        u, rp = r["update"], r["replay"]
        name = r["policy"] if r["policy"] == "MlpPolicy" else f"DVLA {r['arch']}"
        lines.append(
            f"| {name} | {r['steps']} | {b1['median_ms']:.3f} "
            f"({b1['p95_ms']:.3f}) | {per_step:.2f}x | {r[batch]['median_ms']:.3f} | {r['flops_per_chunk_counted']:,} "
            f"| {agree} | {u['total_s']:.1f} | {u['simulator_s']:.1f} | {u['total_s'] - u['simulator_s']:.1f} "
            f"| {u['rollout_policy_s']:.1f} "
            f"| {u['replay_forward_s']:.1f} | {u['train_rest_s']:.1f} | {rp['median_ms']:.1f} "
            f"| {rp['flops_per_s'] / 1e9:.2f} | {rp['share_of_matmul']:.3f} | {r['peak_rss_mib']:.0f} |"
        )
    lines += ["", f"Optimisation: the rollout's policy call (batch {result['protocol']['n_envs']}, under SB3's "
              "`no_grad`) without -> with `torch.inference_mode` inside (`DVLAPolicy.inference_mode`, on by default; "
              "MlpPolicy: an outer `inference_mode`), alternating call by call, median ms (ratio < 1: faster):",
              ""]  # fmt: skip
    for r in rows:
        f = r["rollout_forward"]
        lines.append(f"- {r['policy']} {r['arch']} {r['steps']}: {f['no_grad']['median_ms']:.3f} -> "
                     f"{f['inference_mode']['median_ms']:.3f} (x{f['ratio']:.3f})")  # fmt: skip
    interleaved = result["latency_interleaved"]
    if "latency_measured_at" in result:
        at = result["latency_measured_at"]
        lines += [
            "",
            f"The latency sections below were measured at commit {at['commit']} ({at['date']}); a "
            "`--latency-only` rerun replaces them and leaves the table above (the full run's) as it was.",
        ]
    lines += ["", "`predict` at batch 1, all models in one process, called round-robin (so a slow spell of the machine "
              "hits every model alike; the table's batch-1 column ran each model alone). `(inference_mode off)`: the "
              "same model with `DVLAPolicy.inference_mode = False` (SB3's `no_grad` only), its calls interleaved "
              "with the default's; `(compile_predict)`: a twin with the same weights after "
              "`policy.compile_predict()` (torch.compile, default inductor backend; compiled during the warm-up "
              "calls):", "",
              "| model | median ms (p95) | per simulator step vs MlpPolicy |", "|---|---|---|"]  # fmt: skip
    base = interleaved["MlpPolicy"]["median_ms"]
    for name, t in interleaved.items():
        chunk = 1 if name == "MlpPolicy" else CHUNK
        lines.append(f"| {name} | {t['median_ms']:.3f} ({t['p95_ms']:.3f}) | {t['median_ms'] / chunk / base:.2f}x |")
    lines += ["", "Interleaved latency at batch 1 against K (least squares over K = 1, 2, 4):", ""]
    for arch, fit in result["latency_fit"].items():
        lines.append(f"- {arch}: {fit['overhead_ms']:.3f} ms per call + {fit['per_step_ms']:.3f} ms per step")
    if "latency_warm" in result:
        warm = result["latency_warm"]
        lines += ["", f"Warm caches: the same models in blocks of {BLOCK} calls in a row (the first call of a block "
                  "not counted), the blocks alternating between the models, as a deployed policy runs:", "",
                  "| model | median ms (p95) | per simulator step vs MlpPolicy |", "|---|---|---|"]  # fmt: skip
        for name, t in warm.items():
            chunk = 1 if name == "MlpPolicy" else CHUNK
            ratio = t["median_ms"] / chunk / warm["MlpPolicy"]["median_ms"]
            lines.append(f"| {name} | {t['median_ms']:.3f} ({t['p95_ms']:.3f}) | {ratio:.2f}x |")
        lines += ["", "Warm latency at batch 1 against K:", ""]
        for arch, fit in result["latency_fit_warm"].items():
            lines.append(f"- {arch}: {fit['overhead_ms']:.3f} ms per call + {fit['per_step_ms']:.3f} ms per step")
    lines += ["", f"Dense float32 matmul on this machine (1024², one thread): "
              f"{rows[0]['matmul_flops_per_s'] / 1e9:.1f} GFLOP/s.", ""]  # fmt: skip
    return "\n".join(lines)


def update_markdown(result: dict[str, Any]) -> str:
    """The ``--update-only`` page: one PPO update per K config, by part (seconds)."""
    p = result["protocol"]
    lines = [
        "# Time per PPO update by K (benchmarks/efficiency.py --update-only)",
        "",
        f"{p['env']}, batches: {p['batches']} ({BATCH_NOTES[p['batches']]}); one rollout of {p['n_envs']} x "
        f"{p['n_steps']} decisions and one epoch of {MINIBATCH}-decision minibatches from a fresh policy, one torch "
        f"thread, the rows back to back in one script run ({result['measured_at']['date']}, commit "
        f"{result['measured_at']['commit']}, {result['machine']['platform']}). `policy` is everything outside "
        "`VecEnv.step`, the part that depends on K.",
        "",
        "| K | map mean K | update (s) | simulator | policy | rollout policy | replay fwd | rest of train |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        u = r["update"]
        lines.append(
            f"| {r['steps']} | {r['map_mean_k']:.1f} | {u['total_s']:.1f} | {u['simulator_s']:.1f} | "
            f"{u['total_s'] - u['simulator_s']:.1f} | {u['rollout_policy_s']:.1f} | {u['replay_forward_s']:.1f} | "
            f"{u['train_rest_s']:.1f} |"
        )
    maps = {name: {int(k): v for k, v in m.items()} for name, m in p["maps"].items() if isinstance(m, dict)}
    lines += ["", "Per-task maps (task index: K): " + "; ".join(f"{n} {m}" for n, m in maps.items()), ""]
    return "\n".join(lines)


BATCH_NOTES = {
    "pinned": "each env pinned to one task, so every batch holds every task",
    "recipe": "the MT10 id, a task sampled per episode, same-variation groups of 8 as in the paper-group recipe",
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--n-steps", type=int, default=1024, help="decisions per env per update (recipe: 1024)")
    parser.add_argument("--calls", type=int, default=300)
    parser.add_argument("--archs", default="default,large")
    parser.add_argument("--out", default=str(RESULTS / "efficiency"))
    parser.add_argument("--config", default=None, help=argparse.SUPPRESS)  # internal: policy:arch:steps
    parser.add_argument("--latency-only", action="store_true", help="rerun the interleaved latency into --out's JSON")
    parser.add_argument("--update-only", action="store_true", help="time only the PPO update (update_markdown)")
    parser.add_argument("--batches", choices=BATCHES, default="pinned")
    parser.add_argument("--steps", default=",".join(DEFAULT_STEPS), help=f"K configs, of: {', '.join(STEPS)}")
    args = parser.parse_args()
    out = Path(args.out)
    steps = args.steps.split(",")
    if unknown := [s for s in steps if s not in STEPS]:
        parser.error(f"unknown --steps {unknown}; choose from {', '.join(STEPS)}")
    if args.batches == "recipe" and not args.update_only:
        parser.error("--batches recipe times the update only: add --update-only")
    if args.latency_only:  # redo the interleaved latency of an existing record
        result = json.loads(out.with_suffix(".json").read_text())
        add_latency(result, args)
        out.with_suffix(".json").write_text(json.dumps(result, indent=1))
        out.with_suffix(".md").write_text(markdown(result))
        print(markdown(result))
        return
    if args.config:  # one config, in its own process: print its row as JSON
        policy, arch, steps = args.config.split(":")
        print(json.dumps(run_config(policy, arch, steps, args)))
        return
    configs = [] if args.update_only else [("MlpPolicy", "-", "-")]
    configs += [("DVLAPolicy", arch, k) for arch in args.archs.split(",") for k in steps]
    rows = []
    for config in configs:
        cmd = [sys.executable, __file__, "--config", ":".join(config), "--n-envs", str(args.n_envs),
               "--n-steps", str(args.n_steps), "--calls", str(args.calls), "--batches", args.batches]  # fmt: skip
        cmd += ["--update-only"] if args.update_only else []
        done = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(
            ":".join(config), json.dumps({k: v for k, v in rows[-1].items() if k != "matmul_flops_per_s"}), flush=True
        )
    result = dict(
        protocol=dict(env=ENV_ID, n_envs=args.n_envs, n_steps=args.n_steps, minibatch=MINIBATCH, calls=args.calls,
                      hybrid=HYBRID, archs=ARCHS, threads=1),
        machine=dict(platform=platform.platform(), torch=th.__version__, processor=platform.processor()),
        rows=rows,
    )  # fmt: skip
    if args.update_only:
        result["protocol"].update(
            update_only=True, batches=args.batches, steps=steps, maps={k: STEPS[k] for k in steps}
        )
        result["measured_at"] = dict(commit=git_commit(), date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
        out.parent.mkdir(parents=True, exist_ok=True)
        out.with_suffix(".json").write_text(json.dumps(result, indent=1))
        out.with_suffix(".md").write_text(markdown(result))
        print(markdown(result))
        return
    add_latency(result, args)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    out.with_suffix(".md").write_text(markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
