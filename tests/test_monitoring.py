"""DVLAMetrics logs per-task success, K per task, post-update ratio/KL and per-step entropy; curves from monitors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_dvla  # noqa: F401
from sb3_dvla import DVLAMetrics
from sb3_dvla.cli import main as cli
from sb3_dvla.curves import load_episodes, load_resumed_episodes, success_curve


def train_logged(tmp_path, learning_rate: float, denoising_steps, updates: int = 3, **policy_kwargs) -> pd.DataFrame:
    venv = make_vec_env(
        "sb3_dvla/TargetChunkDict-v0",
        n_envs=4,
        seed=0,
        env_kwargs=dict(chunk_size=2),
        monitor_dir=str(tmp_path / "monitor"),
        monitor_kwargs=dict(info_keywords=("is_success", "inner_steps")),
    )
    model = PPO(
        "DVLAPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, learning_rate=learning_rate, seed=0,
        policy_kwargs=dict(n_bins=8, denoising_steps=denoising_steps, **policy_kwargs),
    )  # fmt: skip
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    model.learn(16 * 4 * updates, callback=DVLAMetrics(window=20))
    return pd.read_csv(tmp_path / "log" / "progress.csv")


def test_metrics_after_an_update_are_exact_and_move_with_the_policy(tmp_path):
    frozen = train_logged(tmp_path / "frozen", 0.0, 2)
    # learning rate 0: the update changes nothing, so the replayed ratio is exactly 1 and the KL exactly 0
    rows = frozen.dropna(subset=["train/ratio_mean"])
    assert len(rows) >= 2
    assert np.allclose(rows["train/ratio_mean"], 1.0, atol=1e-5) and np.allclose(
        rows["train/ratio_max"], 1.0, atol=1e-5
    )
    assert np.allclose(rows["train/approx_kl_after_update"], 0.0, atol=1e-6)
    moving = train_logged(tmp_path / "moving", 3e-3, 2).dropna(subset=["train/ratio_mean"])
    assert (moving["train/approx_kl_after_update"] > 1e-4).all()
    assert (moving["train/ratio_std"] > 1e-3).all()
    assert (moving["train/approx_kl"] == 0).all()  # PPO's own: one epoch of one minibatch measures before the step
    for k in (0, 1):
        assert (moving[f"train/entropy_step_{k}"] > 0).all()


def test_mean_reduced_runs_also_log_the_path_scale_kl(tmp_path):
    summed = train_logged(tmp_path / "sum", 3e-3, 2).dropna(subset=["train/ratio_mean"])
    assert "train/path_approx_kl_after_update" not in summed  # with "sum" the ratio is the path's already
    frozen = train_logged(tmp_path / "frozen", 0.0, 2, log_prob_reduction="mean").dropna(subset=["train/ratio_mean"])
    assert np.allclose(frozen["train/path_approx_kl_after_update"], 0.0, atol=1e-5)
    moving = train_logged(tmp_path / "mean", 3e-3, 2, log_prob_reduction="mean").dropna(subset=["train/ratio_mean"])
    per_token, path = moving["train/approx_kl_after_update"], moving["train/path_approx_kl_after_update"]
    # (e^x - 1) - x is convex with its minimum 0 at 0, so scaling each log-ratio by N = L = 4 tokens can only raise
    # it; for small moves by about N² = 16
    assert (per_token > 1e-6).all() and (path > 4 * per_token).all()


@pytest.mark.parametrize("mode", ["trajectory", "final_step"])
def test_n_counted_turns_the_mean_reduced_log_prob_back_into_the_path_log_prob(mode):
    import torch as th

    from sb3_dvla.diffusion.denoiser import Denoiser
    from sb3_dvla.diffusion.distribution import DenoisingPathDistribution, n_counted
    from sb3_dvla.diffusion.schedule import reveal_counts

    th.manual_seed(0)
    net = Denoiser(features_dim=3, n_tokens=8, n_bins=5, embed_dim=16, n_layers=1, n_heads=2)
    cond = net.condition(th.randn(6, 3))
    counts = th.tensor([reveal_counts(8, 3, "cosine")] * 6)
    dists = {r: DenoisingPathDistribution(net, cond, counts, log_prob_mode=mode, log_prob_reduction=r)
             for r in ("sum", "mean")}  # fmt: skip
    path = dists["sum"].sample().path
    with th.no_grad():
        summed, mean = (dists[r].replay(path).log_prob for r in ("sum", "mean"))
    n = n_counted(path, mode, "mean")
    assert th.allclose(mean * n, summed, rtol=1e-6, atol=1e-6)
    assert n_counted(path, mode, "sum") == 1.0
    assert not th.allclose(mean, summed)  # the reduction really divides (3 steps reveal several tokens each)


def test_per_task_success_k_per_task_and_env_steps(tmp_path):
    log = train_logged(tmp_path, 3e-4, {0: 1, 1: 2, "default": 4})
    last = log.iloc[-1]
    assert last["dvla/denoising_steps/0"] == 1 and last["dvla/denoising_steps/1"] == 2
    assert last["dvla/denoising_steps/default"] == 4
    assert 1 <= last["dvla/denoising_steps_mean"] <= 4
    task_cols = [c for c in log if c.startswith("rollout/success_rate/task_")]
    assert task_cols and all(0 <= last[c] <= 1 for c in task_cols)
    # TargetChunk episodes are one chunk of 2 inner steps: simulator steps = 2 x decisions
    assert last["rollout/env_steps"] == 2 * last["time/total_timesteps"]


def test_success_curve_is_the_rolling_mean_at_simulator_steps():
    episodes = pd.DataFrame({"is_success": [0.0, 1.0, 1.0, 0.0], "env_steps": [10, 20, 30, 40]})
    curve = success_curve(episodes, np.array([20.0, 25.0, 40.0]), window=2)
    assert curve == pytest.approx([0.5, 0.75, 0.5])  # from the 2nd episode: (0 + 1) / 2, halfway to 1, (1 + 0) / 2
    with pytest.raises(ValueError, match="smaller --window"):
        success_curve(episodes, np.array([20.0]), window=5)


def test_a_runs_compact_curve_averages_with_others_on_their_common_span():
    """``run_curve`` keeps a run's rolling success at evenly spaced x from its window-th episode to its last;
    ``mean_curve`` interpolates runs onto the span they share (latest start, earliest end) and averages them."""
    from sb3_dvla.curves import mean_curve, run_curve

    episodes = pd.DataFrame({"is_success": [0.0, 1.0, 1.0, 0.0], "env_steps": [10, 20, 30, 40], "t": [1, 2, 3, 4.0]})
    curve = run_curve(episodes, window=2, n_points=3)
    assert curve == {"env_steps": [20.0, 30.0, 40.0], "success": [0.5, 1.0, 0.5]}
    assert run_curve(episodes, window=2, x="t", n_points=2) == {"t": [2.0, 4.0], "success": [0.5, 0.5]}
    other = {"env_steps": [10.0, 30.0], "success": [1.0, 1.0]}  # ends at 30: the common span is [20, 30]
    points = mean_curve([curve, other], n_points=3)
    assert points["env_steps"] == [20.0, 25.0, 30.0] and points["n_runs"] == 2
    assert points["mean"] == pytest.approx([0.75, 0.875, 1.0])  # curve at 20, 25, 30: 0.5, 0.75, 1.0; other 1.0
    assert points["std"] == pytest.approx([0.25, 0.125, 0.0])


def test_plot_command_averages_seeds(tmp_path):
    for seed in (0, 1):
        train_logged(tmp_path / f"run_{seed}", 3e-4, 1, updates=2)
    episodes = load_episodes(tmp_path / "run_0" / "monitor")
    assert episodes["env_steps"].is_monotonic_increasing and episodes["env_steps"].iloc[0] == 2
    out = tmp_path / "curve.png"
    cli(["plot", f"K=1={tmp_path}/run_*/monitor", str(tmp_path / "run_0" / "monitor"), "--out", str(out)])
    assert out.stat().st_size > 5000
    points = json.loads(out.with_suffix(".json").read_text())["groups"]
    assert points["K=1"]["n_runs"] == 2 and points["monitor"]["n_runs"] == 1
    mean = np.array(points["K=1"]["mean"])
    assert ((mean >= 0) & (mean <= 1)).all()
    assert cli(["plot", f"{tmp_path}/nothing_*", "--out", str(out)]) == 1  # one line on stderr
    with pytest.raises(FileNotFoundError, match="no run folder"):
        cli(["--debug", "plot", f"{tmp_path}/nothing_*", "--out", str(out)])


def test_resumed_folders_make_one_curve(tmp_path):
    """A run resumed into a second rl-zoo folder continues its env-step and time axes from the first's end."""
    header = '#{"t_start": 0.0, "env_id": "x"}\nr,l,t,is_success,inner_steps\n'
    for name, rows in (("run_1", ["1,8,1.0,True,8", "0,16,2.0,False,16"]), ("run_2", ["1,24,0.5,True,24"])):
        (tmp_path / name).mkdir()
        (tmp_path / name / "0.monitor.csv").write_text(header + "\n".join(rows) + "\n")
    (tmp_path / "cut").mkdir()  # a process cut before any of its episodes ended: adds nothing
    (tmp_path / "cut" / "0.monitor.csv").write_text(header)
    frame = load_resumed_episodes([tmp_path / "run_1", tmp_path / "cut", tmp_path / "run_2"])
    assert frame["env_steps"].tolist() == [8, 24, 48]
    assert frame["t"].tolist() == [1.0, 2.0, 2.5]
    assert frame["is_success"].tolist() == [1.0, 0.0, 1.0]


def test_resumed_folders_drop_what_the_restart_redid(tmp_path):
    """run_1 started at Unix time 100, was checkpointed at 101.5 and killed after its episode at 102; run_2 resumed
    from that checkpoint at 110: run_1's episode after 101.5 was redone, so its steps and time count once."""
    rows = {"run_1": (100.0, ["1,8,1.0,True,8", "0,16,2.0,False,16"]), "run_2": (110.0, ["1,24,0.5,True,24"])}
    for name, (t_start, lines) in rows.items():
        (tmp_path / name).mkdir()
        header = f'#{{"t_start": {t_start}, "env_id": "x"}}\nr,l,t,is_success,inner_steps\n'
        (tmp_path / name / "0.monitor.csv").write_text(header + "\n".join(lines) + "\n")
    folders = [tmp_path / "run_1", tmp_path / "run_2"]
    assert load_resumed_episodes(folders)["env_steps"].tolist() == [8, 24, 48]  # no resume log: all counted
    frame = load_resumed_episodes(folders, starts=[(101.5, 110.0)])
    assert frame["env_steps"].tolist() == [8, 32] and frame["t"].tolist() == [1.0, 1.5]
    assert frame["time"].tolist() == [101.0, 110.5]
    assert load_resumed_episodes(folders, starts=[(None, 110.0)])["env_steps"].tolist() == [8, 24, 48]  # old
    assert load_resumed_episodes(folders, starts=[(0.0, 110.0)])["env_steps"].tolist() == [24]  # a fresh start


def test_plot_joins_resumed_folders_and_draws_wall_time(tmp_path):
    header = '#{"t_start": 0.0, "env_id": "x"}\nr,l,t,is_success,inner_steps\n'
    for part in (1, 2):
        folder = tmp_path / "run-s0" / "ppo" / f"env_{part}"
        folder.mkdir(parents=True)
        rows = [f"{i % 2},8,{i}.0,{bool(i % 2)},8" for i in range(1, 31)]
        (folder / "0.monitor.csv").write_text(header + "\n".join(rows) + "\n")
    from sb3_dvla.curves import load_run, plot_learning_curves

    assert len(load_run(tmp_path / "run-s0" / "ppo")) == 60
    spec = f"run={tmp_path}/run-s*/ppo"
    plot_learning_curves([spec], tmp_path / "steps.png", window=10)
    plot_learning_curves([spec], tmp_path / "wall.png", window=10, x="t")
    steps = json.loads((tmp_path / "steps.json").read_text())["groups"]["run"]
    wall = json.loads((tmp_path / "wall.json").read_text())["groups"]["run"]
    assert steps["env_steps"][-1] == 480 and wall["t"][-1] == 60.0  # both folders, end to end


def test_curves_count_what_a_restart_redid_once(tmp_path):
    """The curve of a run resumed into ``env_2`` ends at the steps that count once when ``starts_of`` gives its
    start log: env_1's episodes after its last checkpoint (time 20.5) were redone by env_2."""
    for part, t_start in ((1, 0.0), (2, 100.0)):
        folder = tmp_path / "run-s0" / "ppo" / f"env_{part}"
        folder.mkdir(parents=True)
        header = f'#{{"t_start": {t_start}, "env_id": "x"}}\nr,l,t,is_success,inner_steps\n'
        rows = [f"{i % 2},8,{i}.0,{bool(i % 2)},8" for i in range(1, 31)]
        (folder / "0.monitor.csv").write_text(header + "\n".join(rows) + "\n")
    from sb3_dvla.curves import group_curve

    spec = f"run={tmp_path}/run-s0/ppo"
    assert group_curve(spec, window=10)[1]["env_steps"][-1] == 480  # no start log: all 60 episodes
    starts = [(0.0, 0.0), (20.5, 100.0)]  # fresh start, then resumed from the checkpoint written at 20.5
    points = group_curve(spec, window=10, starts_of=lambda folder: starts)[1]
    assert points["env_steps"][-1] == (20 + 30) * 8
    assert group_curve(spec, window=10, x="t", starts_of=lambda folder: starts)[1]["t"][-1] == 20.0 + 30.0


def test_group_curve_and_draw_curves_are_plot_learning_curves(tmp_path):
    """The points of :func:`group_curve`, drawn by :func:`draw_curves`, are what ``plot_learning_curves`` saves."""
    header = '#{"t_start": 0.0, "env_id": "x"}\nr,l,t,is_success,inner_steps\n'
    folder = tmp_path / "run-s0"
    folder.mkdir()
    (folder / "0.monitor.csv").write_text(header + "\n".join(f"{i % 2},8,{i}.0,{bool(i % 3)},8" for i in range(40)))
    from sb3_dvla.curves import draw_curves, group_curve, plot_learning_curves

    plot_learning_curves([f"run={folder}"], tmp_path / "wall.png", window=10, x="t")
    label, points = group_curve(f"run={folder}", window=10, x="t")
    draw_curves({label: points}, tmp_path / "again.png", window=10)
    assert (tmp_path / "again.json").read_text() == (tmp_path / "wall.json").read_text()
    assert (tmp_path / "again.png").stat().st_size > 0 and points["t"][-1] == 39.0


def test_per_task_keys_of_mt50_names_reach_the_csv_past_the_console_table(tmp_path):
    from stable_baselines3.common.logger import configure

    from sb3_dvla.callbacks.metrics import PER_TASK_EXCLUDE

    logger = configure(str(tmp_path), ["stdout", "csv"])
    names = ("button-press-topdown-v3", "button-press-topdown-wall-v3")  # equal in SB3's 36-character cut
    for i, name in enumerate(names):
        logger.record(f"rollout/success_rate/{name}", float(i), exclude=PER_TASK_EXCLUDE)
    logger.record("rollout/ep_len_mean", 3.0)
    logger.dump(0)  # without the exclusion: "Key ... truncated ... that already exists"
    logger.close()
    row = pd.read_csv(tmp_path / "progress.csv").iloc[0]
    assert [row[f"rollout/success_rate/{n}"] for n in names] == [0.0, 1.0]
    with pytest.raises(ValueError, match="truncated"):  # what the exclusion avoids
        clash = configure(str(tmp_path / "clash"), ["stdout"])
        for name in names:
            clash.record(f"rollout/success_rate/{name}", 1.0)
        clash.dump(0)
