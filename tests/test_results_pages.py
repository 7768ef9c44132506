"""Every generated results page rebuilds, byte for byte, from the committed records by its own script's code.

A page that a script writes from records must not drift from them: a record lost, edited by hand or committed
without its page shows up here.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
RESULTS = BENCHMARKS / "results"


pytestmark = pytest.mark.usefixtures("benchmarks_on_path")


def _pages() -> list:
    sys.path[:0] = [str(BENCHMARKS), str(BENCHMARKS / "probes")]
    try:
        from report import PAGES
    finally:
        del sys.path[:2]
    return list(PAGES)


@pytest.mark.parametrize("page", _pages(), ids=lambda page: page.name)
def test_every_page_rebuilds_from_its_records(page):
    """``benchmarks/report.py``'s page: each of its committed files is what its builder makes of the records."""
    from report import stale

    assert stale(page) == []


def test_headline_figures_are_the_mean_of_their_runs_committed_curves():
    """Each group of a committed headline figure is :func:`mean_curve` of its recorded runs' committed curve files
    (``curves/by_run/<run>.json``): the figure can be redrawn, and a new seed averaged in, without ``logs/``. The
    only groups without such files are the one-task DVLA rows recorded before them, drawn as another page's figure
    holds them."""
    from report_headline import FIGURES
    from report_tables import CURVE_WINDOW, figure_runs, load_groups, run_curve_file

    from sb3_dvla.curves import mean_curve

    out = RESULTS / "rl"
    groups, checked = load_groups(out), 0
    for figure, names in FIGURES.items():
        for x, suffix in (("env_steps", ""), ("t", "-wall")):
            path = out / "curves" / f"{figure}{suffix}.json"
            saved = json.loads(path.read_text())["groups"] if path.exists() else {}
            for group, runs in figure_runs(groups, names).items():
                if group not in saved:
                    continue
                if not all(run_curve_file(out, r).exists() for r in runs):
                    assert group in ("mt1-push-sft10-k2-paper-group", "mt1-reach-sft50-k2-paper-group"), group
                    scale = json.loads((out / "curves" / f"mt1-{group.split('-')[1]}-scale{suffix}.json").read_text())
                    assert saved[group] == scale["groups"][group]
                    continue
                curves = [json.loads(run_curve_file(out, r).read_text())[str(CURVE_WINDOW)][x] for r in runs]
                drawn = mean_curve(curves, x)
                assert saved[group]["n_runs"] == len(runs), (figure, group)
                for key in (x, "mean", "std"):
                    assert saved[group][key] == pytest.approx(drawn[key], abs=1e-9), (figure, group, key)
                checked += 1
    assert checked >= 2 * 17  # every headline figure's recorded groups, both axes


def test_every_published_sft_zip_is_committed():
    """Each model on the SFT defaults page is in the repository (RL starts from these zips)."""
    defaults = RESULTS / "sft" / "defaults"
    names = [entry["name"] for entry in json.loads((defaults / "summary.json").read_text())]
    assert names, "no published SFT models"
    assert [n for n in names if not (defaults / f"{n}.zip").is_file()] == []


def test_exploration_spread_measures_each_entrys_draws_around_the_greedy_chunk():
    """``spread_of``: a deterministic policy spreads 0 with every entry frozen; a policy that draws ±0.1 around its
    greedy chunk on half its entries spreads 0.05 with half of them frozen and lies 0.05 off greedy on average."""
    import numpy as np
    from exploration_spread import spread_of

    obs = np.zeros((5, 3), dtype=np.float32)
    rng = np.random.default_rng(0)

    def greedy_only(o, deterministic):
        return np.full((len(o), 2, 2), 0.3)

    def half_noisy(o, deterministic):
        chunk = np.full((len(o), 2, 2), 0.3)
        if not deterministic:
            chunk[:, 0] += rng.choice([-0.1, 0.1], size=(len(o), 2))
        return chunk

    assert spread_of(greedy_only, obs, draws=8) == dict(spread=0.0, frozen=1.0, off_greedy=0.0)
    noisy = spread_of(half_noisy, obs, draws=400)
    assert noisy["frozen"] == 0.5 and noisy["off_greedy"] == pytest.approx(0.05)
    assert noisy["spread"] == pytest.approx(0.05, abs=2e-3)  # std of ±0.1 draws is 0.1 on half the entries


def test_returns_to_go_stop_at_episode_starts():
    """``gradient_agreement.returns_to_go``: the discounted sum of each episode's later rewards, in SB3's (T, E)
    buffer layout; an episode start cuts the sum, and an episode cut by the rollout's end counts what it saw."""
    import numpy as np
    from gradient_agreement import returns_to_go

    rewards = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    starts = np.array([[1.0, 1.0], [0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])  # env 0: episodes at t = 0 and 2
    out = returns_to_go(rewards, starts, gamma=0.5)
    np.testing.assert_allclose(out[:, 0], [0.5, 1.0, 0.5, 1.0])  # t = 0 sees t = 1's reward, not t = 3's
    np.testing.assert_allclose(out[:, 1], [1.0, 0.25, 0.5, 1.0])  # env 1: a new episode from t = 1 on


def test_clip_contributions_caps_each_decision_at_the_median():
    """``gradient_agreement.clip_contributions``: ``|Â_i| |∇ log π_i|`` above the batch's median is scaled down to
    it (sign kept), the rest is unchanged, so a heavy-tailed decision no longer outweighs the others."""
    import torch as th
    from gradient_agreement import clip_contributions

    adv = th.tensor([1.0, -2.0, 0.5, 3.0, -1.0])
    norms = th.tensor([1.0, 1.0, 2.0, 10.0, 0.5])  # contributions 1, 2, 1, 30, 0.5: median 1
    out = clip_contributions(adv, norms)
    th.testing.assert_close(out, th.tensor([1.0, -1.0, 0.5, 0.1, -1.0]))
    assert bool(((out.abs() * norms) <= 1.0 + 1e-6).all()) and bool((th.sign(out) == th.sign(adv)).all())


def test_direction_shares_tell_parallel_from_unrelated_gradients():
    """``gradient_agreement.direction_shares``: M orthogonal equal gradients put 1/M of their energy on the top
    direction and have pair cosines 0; gradients along one axis (random signs and lengths) put all of it there."""
    import torch as th
    from gradient_agreement import direction_shares

    orthogonal = direction_shares(th.eye(8, 20) * 3.0)
    assert orthogonal["top_direction_share"] == pytest.approx(1 / 8) and orthogonal["mean_abs_pair_cosine"] == 0
    assert orthogonal["top5_direction_share"] == pytest.approx(5 / 8)
    axis = th.cat([th.zeros(12), th.randn(8)])  # the shared axis lies in the second of two tensors
    parallel = direction_shares(th.tensor([2.0, -1.0, 0.5, -3.0])[:, None] * axis, [("a", 12), ("b", 8)])
    assert parallel["top_direction_share"] == pytest.approx(1.0)
    assert parallel["mean_abs_pair_cosine"] == pytest.approx(1.0)
    assert parallel["top_direction_part"] == "b" and parallel["top_direction_part_share"] == pytest.approx(1.0)


def test_a_figure_draws_each_run_from_its_logs_or_its_committed_curve(tmp_path, capsys):
    """``draw_figure``: a run with monitor files gets its compact curve recomputed and committed
    (``curves/by_run/<run>.json``); a run whose logs are gone is drawn from that file, so a new seed joins a group
    whose older seeds' logs were never committed; a group with a run that has neither keeps its committed points,
    the figure's own or another figure's at the same window."""
    from report_tables import draw_figure, run_curve_file

    header = '#{"t_start": 0.0, "env_id": "x"}\nr,l,t,is_success,inner_steps\n'

    def write(run: str, success: str) -> None:
        (tmp_path / "logs" / run / "ppo").mkdir(parents=True, exist_ok=True)
        rows = "\n".join(f"1,8,{i + 1}.0,{success[i % len(success)]},8" for i in range(40))
        (tmp_path / "logs" / run / "ppo" / "0.monitor.csv").write_text(header + rows)

    write("a-s0", ["True", "False"])  # rolling success 0.5 throughout
    draw_figure(tmp_path, "fig", {"a": ["a-s0"]}, window=10, title="fig")
    alone = json.loads((tmp_path / "curves" / "fig.json").read_text())["groups"]["a"]
    stored = json.loads(run_curve_file(tmp_path, "a-s0").read_text())["10"]
    assert stored["env_steps"]["env_steps"][0] == 80.0 and stored["env_steps"]["env_steps"][-1] == 320.0
    assert stored["t"]["t"][-1] == 40.0 and set(stored["env_steps"]["success"]) == {0.5}
    assert alone["n_runs"] == 1 and alone["mean"] == pytest.approx([0.5] * 200)
    (tmp_path / "logs" / "a-s0" / "ppo" / "0.monitor.csv").unlink()  # its logs are gone (a fresh clone)
    write("a-s1", ["True"])  # a new seed, always successful
    draw_figure(tmp_path, "fig", {"a": ["a-s0", "a-s1"]}, window=10, title="fig")
    both = json.loads((tmp_path / "curves" / "fig.json").read_text())["groups"]["a"]
    assert (
        both["n_runs"] == 2
        and both["mean"] == pytest.approx([0.75] * 200)
        and both["std"] == pytest.approx([0.25] * 200)
    )
    draw_figure(tmp_path, "fig", {"a": ["a-s0", "a-s1"]}, window=10, title="fig", axes=("t",))  # wall time
    assert json.loads((tmp_path / "curves" / "fig-wall.json").read_text())["groups"]["a"]["t"][-1] == 40.0
    draw_figure(tmp_path, "fig", {"a": ["a-s0", "a-s1", "a-s2"]}, window=10, title="fig", axes=("t",))  # a-s2: none
    assert json.loads((tmp_path / "curves" / "fig-wall.json").read_text())["groups"]["a"]["n_runs"] == 2  # kept
    warning = "fig-wall: a keeps its committed points (no curve at window 10, from logs or a curve file: ['a-s2'])"
    assert warning in capsys.readouterr().err
    (tmp_path / "curves" / "by_run" / "a-s0.json").unlink()  # a's points now live in figure "fig" alone
    draw_figure(tmp_path, "third", {"a": ["a-s0", "a-s1"]}, window=10, title="third", axes=("t",))  # fig-wall's
    assert json.loads((tmp_path / "curves" / "third-wall.json").read_text())["groups"]["a"]["n_runs"] == 2
    draw_figure(tmp_path, "fourth", {"a": ["a-s0", "a-s1"]}, window=20, title="fourth", axes=("t",))  # not at 20
    assert not (tmp_path / "curves" / "fourth-wall.png").exists()
    draw_figure(tmp_path, "other", {"b": ["b-s0"]}, window=10, title="other")  # no curve at all: nothing drawn
    write("c-s0", ["True"])
    draw_figure(tmp_path, "other", {"c": ["c-s0"]}, window=50, title="other")  # 40 episodes < window: none either
    assert not (tmp_path / "curves" / "other.png").exists()


def test_training_success_by_task_counts_each_quarters_episodes_of_each_task(tmp_path):
    """``train_success_by_task``: a multi-task run's episodes split by the quarter of its simulator steps they
    finished in, one success rate per task and quarter (resumed folders joined), None for a task with no episode
    there; a one-task run or a run without logs gives None."""
    from report_tables import run_episodes, train_success_by_task

    header = '#{"t_start": 0.0, "env_id": "x"}\nr,l,t,is_success,inner_steps,task_id\n'
    ppo = tmp_path / "logs" / "run" / "ppo"
    # 16 episodes of 10 steps (160 steps): task 0 fails in the first half and succeeds after; task 1 succeeds
    # every other episode; task 2 finishes only in the last quarter
    episodes = [(i, [(0, i >= 8), (1, i % 4 == 1)][i % 2] if i < 12 else (2, True)) for i in range(16)]
    for part, chunk in enumerate((episodes[:6], episodes[6:])):  # a resumed run: two rl-zoo folders
        (ppo / f"env_{part + 1}").mkdir(parents=True)
        rows = "".join(f"0,1,{i}.0,{ok},10,{task}\n" for i, (task, ok) in chunk)
        (ppo / f"env_{part + 1}" / "0.monitor.csv").write_text(header + rows)
    found = train_success_by_task(run_episodes(tmp_path, {"run": {"name": "run"}}))
    # quarters of 40 steps: episodes 0-3, 4-7, 8-11, 12-15
    assert found == {
        "parts": 4,
        "sim_steps": 160.0,
        "by_task": {"0": [0.0, 0.0, 1.0, None], "1": [0.5, 0.5, 0.5, None], "2": [None, None, None, 1.0]},
        "sim_steps_by_task": {"0": 60.0, "1": 60.0, "2": 40.0},
    }
    one_task = "".join(f"0,1,{i}.0,True,10,3\n" for i in range(8))
    (ppo / "env_1" / "0.monitor.csv").write_text(header + one_task)
    (ppo / "env_2" / "0.monitor.csv").unlink()
    assert train_success_by_task(run_episodes(tmp_path, {"run": {"name": "run"}})) is None
    assert run_episodes(tmp_path, {"run": {"name": "gone"}}) is None and train_success_by_task(None) is None


def _row(task: str, env_id: str, fixed: int | None, k: int, mode: str, outcomes: str) -> dict:
    n, s = len(outcomes), outcomes.count("1")
    return dict(task=task, env_id=env_id, fixed_task=fixed, denoising_steps=k, mode=mode, episodes=n, successes=s,
                success_rate=s / n, ci_low=0.0, ci_high=1.0, outcomes=outcomes)  # fmt: skip


def _record(group: str, seed: int, units: list[tuple[str, str, int | None]], k: int, rl: str, sft: str) -> dict:
    """A run record whose every unit and mode has the outcomes ``rl`` (its SFT start's: ``sft``)."""
    from experiments import GROUPS

    run = next(g for g in GROUPS if g.name == group).run(seed)
    rows = [_row(t, e, f, k, m, rl) for t, e, f in units for m in ("deterministic", "stochastic")]
    sft_rows = [_row(t, e, f, k, m, sft) for t, e, f in units for m in ("deterministic", "stochastic")]
    return dict(run=run.__dict__, rows=rows, sft_rows=sft_rows, sim_steps=1_000_000, train_wall_seconds=100.0)


def test_headline_targets_follow_the_records(tmp_path):
    """The headline page's verdicts come from the records: met, not met, or not run yet when a part is missing."""
    from report_headline import CURVE_WINDOW, MT10_TASKS, headline_page

    (tmp_path / "runs").mkdir()
    fetch, mt10 = "sb3_dvla/FetchPickAndPlace-v4", "sb3_dvla/MetaWorld-MT10-v3"
    push, tasks = [("MT10/push-v3", mt10, 1)], [(t, mt10, i) for i, t in enumerate(MT10_TASKS)]
    half, sixty = "1" * 10 + "0" * 10, "1" * 12 + "0" * 8
    one_push = [("MetaWorld-push-v3", "sb3_dvla/MetaWorld-push-v3", None)]
    records = [
        _record("hl-fetchpickandplace-sft50-k2", 0, [("FetchPickAndPlace-v4", fetch, None)], 2, "1" * 19 + "0", sixty),
        _record("hl-fetchpush-sft50-k2", 0, [("FetchPush-v4", "sb3_dvla/FetchPush-v4", None)], 2, sixty, half),
        _record("hl-push-sft10-k2-trajectory", 0, push, 2, sixty, half),
        _record("hl-push-sft10-k2-final_step", 0, push, 2, half, half),
        _record("hl-mt10-sft10-k1", 0, tasks, 1, "1" * 8 + "00", "1" * 7 + "000"),  # +0.10 on every task
        # push-v3: DVLA 0.35 -> 0.50 from its SFT, the BC-initialised Gaussian 0.55 -> 0.60 from its anchor
        _record("hl-dvla-push-sft10-k2", 0, one_push, 2, half, "1" * 7 + "0" * 13),
        _record("hl-gauss-bc-push", 0, one_push, 0, sixty, "1" * 11 + "0" * 9),
        # earlier cells from another SFT (0.25): the paper-group recipe 0.25 -> 0.40, the Gaussian's PPO step -> 0.65
        _record("mt1-push-sft10-k2-paper-group", 0, one_push, 2, "1" * 8 + "0" * 12, "1" * 5 + "0" * 15),
        _record("mt1-push-sft10-k2-gaussrecipe", 0, one_push, 2, "1" * 13 + "0" * 7, "1" * 5 + "0" * 15),
        # a third SFT zip of the same demos (0.85): its own table, 0.85 -> 0.95
        _record("mt1-push-sft10-ordinal-k2-paper-group", 0, one_push, 2, "1" * 19 + "0", "1" * 17 + "000"),
    ]
    by_task = {str(i): [0.3, 0.3, 0.4, 0.5] if i == 0 else [0.9, 1.0, 1.0, 1.0] for i in range(len(MT10_TASKS))}
    steps = {str(i): 2e5 if i == 0 else 1e5 for i in range(len(MT10_TASKS))}
    records[4]["train_success_by_task"] = dict(parts=4, sim_steps=1.1e6, by_task=by_task, sim_steps_by_task=steps)
    for record in records:
        (tmp_path / "runs" / f"{record['run']['name']}.json").write_text(json.dumps(record))
    # the training success column reads the first and last point of each group's committed mean curve
    (tmp_path / "curves").mkdir()
    curve = {"env_steps": [1e5, 5e5, 1e6], "mean": [0.35, 0.9, 0.43], "std": [0.0] * 3, "n_runs": 1}
    saved = {"window": CURVE_WINDOW, "groups": {"hl-dvla-push-sft10-k2": curve}}
    (tmp_path / "curves" / "headline-gauss-push.json").write_text(json.dumps(saved))
    text, summary = headline_page(tmp_path)
    lines = {line.split(":")[0]: line for line in text.splitlines() if line.startswith("- ")}
    dvla_row = next(line for line in text.splitlines() if line.startswith("| DVLA (hl-dvla-push-sft10-k2)"))
    assert "| 0.35 → 0.43 |" in dvla_row and summary["gaussian"]["push"]["hl-dvla-push-sft10-k2"][
        "training_success_first_last"
    ] == [0.35, 0.43]
    gauss_row = next(line for line in text.splitlines() if line.startswith("| Gaussian PPO from the BC anchor"))
    assert gauss_row.split(" | ")[6] == "-"  # no committed curve: no training cell
    saved["window"] = CURVE_WINDOW + 1
    (tmp_path / "curves" / "headline-gauss-push.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match="redraw"):
        headline_page(tmp_path)
    (tmp_path / "curves" / "headline-gauss-push.json").unlink()
    pick_line = lines["- FetchPickAndPlace ≥ 0.90"]  # a level needs a seed spread to be tested
    assert "undecided (greedy 0.950; test: none with one seed (no seed spread) (H0: ≤ 0.90); 1 seed" in pick_line
    k2 = "- trajectory > final-step at K = 2 on both tasks (one-sided test each, alpha 0.05)"
    assert lines[k2].endswith("not run yet")  # pick-place missing
    assert summary["ablation"]["push K=2"]["trajectory - final_step"][0][0] == pytest.approx(0.1)
    lift = lines["- MT10 from 10 demos, ≥ +0.15 average over SFT (greedy)"]
    sft = 1 - summary["MT10 10 demos greedy"]["SFT k1"]["avg"]  # what the SFT row (committed eval) leaves to gain
    reason = f"+0.100, ceiling over its SFT start +{sft:.3f}; training success in its last quarter under 0.90 on "
    reason += "reach 0.50 (third quarter 0.40; 0.20M steps on it)"  # still rising
    assert f"not met (best RL k1: {reason}; test: paired-episode z (1 seed), z = " in lift
    assert "(H0: lift ≤ +0.15; the best of 1 K); 1 seed, provisional: 3 asked)" in lift
    assert "| reach | 0.30 → 0.50 |" in text and "| push | 0.90 → 1.00 |" in text
    assert lines["- MT10 from 50 demos, ≥ 0.95 average and every task ≥ 0.85 (greedy)"].endswith("not run yet")
    # each Fetch task's table has its own SFT start (they start from different zips)
    pick, push_table = text.split("### fetchpickandplace")[1].split("### fetchpush")
    assert "| SFT start | - | 0.600 | 0.600 |" in pick
    assert "| SFT → RL K=2 | 1 | 0.950 | 0.950 | +0.350 ± 0.109 |" in pick
    assert "| SFT start | - | 0.500 | 0.500 |" in push_table.split("## ")[0]
    assert "| SFT → RL K=2 | 1 | 0.600 | 0.600 | +0.100 ± 0." in push_table
    # DVLA against the BC-initialised Gaussian: each start has its row, the verdict names both starts and lifts
    gauss = lines["- DVLA > the BC-initialised Gaussian on push-v3 (one-sided test, alpha 0.05)"]
    assert "not met (DVLA - Gaussian -0.100 ± 0.0" in gauss
    assert "starts on the same episodes: SFT 0.350, BC anchor 0.550; lift over its own start: DVLA +0.150" in gauss
    reach = lines["- DVLA > the BC-initialised Gaussian on reach-v3 (one-sided test, alpha 0.05)"]
    assert ", Gaussian +0.050 ± " in gauss and reach.endswith("not run yet")
    # the other DVLA starts (a table per SFT start) in the verdict's clause, not deciding it
    from report_headline import OTHER_DVLA

    probe = OTHER_DVLA["push"][1][0]  # the DVLA policy at the BC-Gaussian's PPO step, from the earlier SFT
    earlier = (
        "; other DVLA starts: DVLA, issue 16's SFT (raw observations), paper-group recipe: DVLA - Gaussian -0.200 ± 0."
    )
    assert earlier in gauss and ", lift over its SFT start +0.150 ± 0." in gauss
    assert f"; {probe}: DVLA - Gaussian +0.050 ± 0." in gauss and ", lift over its SFT start +0.400 ± 0." in gauss
    assert gauss.startswith("- DVLA > the BC-initialised Gaussian on push-v3 (one-sided test, alpha 0.05): not met "
                            "(DVLA - Gaussian -0.100")  # fmt: skip
    assert "; test: paired-episode z (1 seed), z = " in gauss
    main, early, ordinal = text.split("### push\n")[1].split("## ")[0].split("Other DVLA starts")
    assert "| SFT start | - | 0.350 | 0.350 |" in main and "| BC anchor start | - | 0.550 | 0.550 |" in main
    assert early.startswith(" against the same BC-Gaussian (hl-gauss-bc-push): from `benchmarks/results/sft/Meta")
    assert "| SFT start | - | 0.250 | 0.250 |" in early and f"| {probe} | 1 | 0.650 |" in early
    assert f"{probe} - the BC-Gaussian, greedy, paired per seed: +0.050 ± 0." in early
    label = OTHER_DVLA["push"][2][0]
    assert "sft/probes/MetaWorld-push-v3-10demos-ordinal.zip`" in ordinal.splitlines()[0]
    assert "| SFT start | - | 0.850 | 0.850 |" in ordinal and f"| {label} | 1 | 0.950 |" in ordinal
    assert f"{label} - the BC-Gaussian, greedy, paired per seed: +0.350 ± 0." in ordinal
    assert f"; {label}: DVLA - Gaussian +0.350 ± 0." in gauss and gauss.count("DVLA - Gaussian") == 4
    # efficiency by K: 100 s of training over 48 updates and 1M simulator steps
    assert "| K=1 | hl-mt10-sft10-k1 | 1 | 1.00M | 48 | 2 | 100 |" in text


def test_one_table_refuses_rows_from_different_sft_starts():
    """A table has one SFT start row, so rows that start from another SFT cannot share it."""
    from report_headline import one_task_section

    unit = [("FetchPush-v4", "sb3_dvla/FetchPush-v4", None)]
    groups = {
        "a": [_record("hl-fetchpush-sft50-k2", 0, unit, 2, "1" * 10, "1" * 5 + "0" * 5)],
        "b": [_record("hl-fetchpickandplace-sft50-k2", 0, unit, 2, "1" * 10, "1" * 6 + "0" * 4)],
    }
    with pytest.raises(ValueError, match="own table"):
        one_task_section(groups, [("A", "a"), ("B", "b")], {}, {})
    assert len(one_task_section(groups, [("A", "a")], {}, {})) == 4  # header, rule, SFT start, A


TIED = ["1" * 8 + "00", "1" * 9 + "0"]  # hybrid episode for episode as K = 1 (0.85 ± 0.05)
WITHIN = ["1" * 7 + "000", "1" * 9 + "0"]  # hybrid 0.80 ± 0.10: -0.100 and +0.000 paired against K = 1


@pytest.mark.parametrize(
    ("hybrid", "seconds", "state"),
    [
        (["1" * 8 + "00"], 80.0, "undecided"),  # one seed: no seed spread to be within
        (TIED, 80.0, "**met**"),  # no worse than K = 1 minus the seed std (0.05) by the one-sided t: p = 0
        (WITHIN, 80.0, "not met"),  # within the old rule's spread, but t = 1.00 over 2 seeds, p = 0.250
        (TIED, 95.0, "not met"),  # slower per update than K = 4 (90 s)
        (TIED, None, "undecided"),  # the map's update not timed
        (["1" * 5 + "0" * 5] * 2, 80.0, "not met"),  # 0.50 ± 0 against 0.85 ± 0.05
    ],
)
def test_hybrid_target_is_decided_by_the_seed_spread(tmp_path, monkeypatch, hybrid, seconds, state):
    """Hybrid K against the best fixed K: a one-sided non-inferiority t that hybrid − best fixed K is above minus
    the largest seed std, and faster than K = 4 per timed update of its own map on the recipe's batches; undecided
    with one seed or no timing; the paired difference and the test are on the page."""
    import report_headline
    from report_headline import MT10_TASKS, headline_page

    timed = [("K=4", 90.0), *([("hybrid-sft10", seconds)] if seconds else [])]
    timing = tmp_path / "efficiency_recipe.json"
    timing.write_text(json.dumps({"rows": [dict(arch="default", steps=k, update=dict(total_s=t)) for k, t in timed]}))
    monkeypatch.setattr(report_headline, "RECIPE_TIMING", timing)
    (tmp_path / "runs").mkdir()
    tasks = [(t, "sb3_dvla/MetaWorld-MT10-v3", i) for i, t in enumerate(MT10_TASKS)]
    fixed = ["1" * 8 + "00", "1" * 9 + "0"][: len(hybrid)]
    records = [_record("hl-mt10-sft10-k1", s, tasks, 1, rl, "1" * 5 + "0" * 5) for s, rl in enumerate(fixed)]
    records += [_record("hl-mt10-sft10-hybrid", s, tasks, 1, rl, "1" * 5 + "0" * 5) for s, rl in enumerate(hybrid)]
    for record in records:
        (tmp_path / "runs" / f"{record['run']['name']}.json").write_text(json.dumps(record))
    text, summary = headline_page(tmp_path)
    target = "- hybrid K within the best fixed K's seed spread, faster per update than K = 4 (10 demos, greedy)"
    line = next(line for line in text.splitlines() if line.startswith(target))
    assert line.startswith(f"{target}: {state} (hybrid ") and "best fixed k1" in line
    assert (f"timed update hybrid {seconds:.1f} s, K=4 90.0 s" if seconds else "not timed yet") in line
    assert ("test: paired t over 2 seeds" if len(hybrid) == 2 else "test: none with one seed") in line
    pairs = summary["MT10 10 demos greedy"]["RL hybrid"]["vs"]["RL k1"]
    assert len(pairs) == len(hybrid) and "Hybrid - k1, paired per seed: " in text


def test_every_headline_run_starts_from_a_committed_file():
    """A headline run's --sft zip or --bc anchor is in git (a fresh clone can launch every run): the four MT10 and
    Fetch SFT zips, and the one-task SFT zip and BC anchor of reach-v3 and push-v3; so is the SFT zip of every
    other DVLA start on the page."""
    import subprocess

    from experiments import GROUPS, ROOT, headline_groups
    from report_headline import OTHER_DVLA

    tracked = set(subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split())
    starts = {str(p.relative_to(ROOT)) for g in headline_groups() for p in (g.sft, g.bc) if p is not None}
    assert len(starts) == 8 and starts <= tracked, starts - tracked
    other = {g for cells in OTHER_DVLA.values() for _, g in cells}
    found = {g.name: str(g.sft.relative_to(ROOT)) for g in GROUPS if g.name in other and g.sft is not None}
    assert set(found) == other and set(found.values()) <= tracked, set(found.values()) - tracked


def test_headline_runs_launch_the_targets_seeds_first(monkeypatch):
    """``--only headline`` launches every headline run once: the DVLA and BC-Gaussian groups at seeds 0 and 1
    before any from-scratch Gaussian run, the scratch ones at seed 0 before seed 2 of the others, and each group
    in its declared order within a rank; other sets keep seed-major order."""
    import experiments
    from experiments import headline_groups, runs

    monkeypatch.setattr(experiments, "BC_LAST", False)
    table = runs([0, 1, 2], {"headline"})
    groups = [g.name for g in headline_groups()]
    assert sorted(r.name for r in table) == sorted(f"{g}-s{s}" for g in groups for s in (0, 1, 2))

    def scratch(group: str) -> bool:
        return group.startswith("hl-gauss-") and not group.startswith("hl-gauss-bc-")

    tiers = [(scratch(r.group), r.seed) for r in table]
    expected = [(False, 0), (False, 1), (True, 0), (False, 2), (True, 1), (True, 2)]
    assert [t for i, t in enumerate(tiers) if i == 0 or tiers[i - 1] != t] == expected
    for tier in expected:  # within a tier, the groups' declared order
        names = [r.group for r, t in zip(table, tiers, strict=True) if t == tier]
        assert names == [g for g in groups if scratch(g) == tier[0]]
    monkeypatch.setattr(experiments, "BC_LAST", True)  # until the BC-Gaussian recipe is re-tuned: those last
    last = [r.group for r in runs([0, 1, 2], {"headline"})][-6:]
    assert all(g.startswith("hl-gauss-bc-") for g in last)
    mt10 = runs([0, 1], {"mt10"})
    assert [r.seed for r in mt10] == sorted(r.seed for r in mt10)


HALF, AHEAD = "1" * 10 + "0" * 10, "1" * 12 + "0" * 8  #: 20 episodes' outcomes: 0.50 and 0.60 success
STRONG = "1" * 16 + "0" * 4  #: 0.80: +0.300 over HALF on the same 20 episodes, z = 2.85 on one seed


def _k4_verdict(out: Path, trajectory: dict[tuple[str, int], str]) -> str:
    """The headline page's K = 4 trajectory verdict line from records of the push-v3 / pick-place-v3 cells: per
    (task, seed) of ``trajectory``, a trajectory run with those outcomes and a final-step run at :data:`HALF`
    (both from an SFT start at :data:`HALF`)."""
    from report_headline import headline_page

    (out / "runs").mkdir()
    index = {"push": 1, "pick-place": 2}
    for (task, seed), outcomes in trajectory.items():
        unit = [(f"MT10/{task}-v3", "sb3_dvla/MetaWorld-MT10-v3", index[task])]
        for record in (_record(f"hl-{task}-sft10-k4-trajectory", seed, unit, 4, outcomes, HALF),
                       _record(f"hl-{task}-sft10-k4-final_step", seed, unit, 4, HALF, HALF)):  # fmt: skip
            (out / "runs" / f"{record['run']['name']}.json").write_text(json.dumps(record))
    text, _ = headline_page(out)
    return next(x for x in text.splitlines() if x.startswith("- trajectory > final-step at K = 4"))


@pytest.mark.parametrize(
    ("pick_trajectory", "state"),
    [(STRONG, "**met**"), (HALF, "not met"), (AHEAD, "not met")],  # AHEAD: +0.100 on one seed, z = 1.45, p = 0.073
)
def test_trajectory_verdict_needs_a_one_sided_test_on_both_tasks(tmp_path, pick_trajectory, state):
    """At K = 4 trajectory − final-step must pass its one-sided test (α = 0.05) on both tasks: one seed each, the
    paired-episode z; a tie, or a difference within the episodes' noise, on pick-place-v3 is not met, even with
    push-v3 clearly ahead."""
    line = _k4_verdict(tmp_path, {("push", 0): STRONG, ("pick-place", 0): pick_trajectory})
    assert f"(one-sided test each, alpha 0.05): {state} (push +0.300 ± " in line
    assert "(paired-episode z (1 seed), z = 2.85, one-sided p = 0.002)" in line
    assert "seed;" not in line.split(";")[0]  # one seed count for both tasks: only the line's own


def test_trajectory_verdict_names_each_tasks_seeds_when_they_differ(tmp_path):
    """push-v3 with 2 seeds and pick-place-v3 with 1: the K = 4 line gives each task's count beside its test, then
    the smaller one as the line's (it decides how provisional the verdict is)."""
    line = _k4_verdict(tmp_path, {("push", 0): STRONG, ("push", 1): STRONG, ("pick-place", 0): STRONG})
    assert "push +0.300 ± 0.000 (2 seeds; paired t over 2 seeds, t = inf, one-sided p = 0.000), pick-place " in line
    assert "(1 seed; paired-episode z (1 seed), z = 2.85" in line and "; 1 seed, provisional" in line
    assert line.split(": ")[1].startswith("**met**") and "by seed" not in line  # met: no reason to give


def test_trajectory_verdict_gives_each_seed_of_a_task_that_fails(tmp_path):
    """At K = 4, push-v3 ahead at seed 0 (+0.100) and tied at seed 1: +0.050 over 2 seeds is t = 1.00, p = 0.250,
    not met, and the line says why, seed by seed; pick-place-v3 (ahead at both, no spread) is not listed."""
    cells = {("push", 0): AHEAD, ("push", 1): HALF, ("pick-place", 0): AHEAD, ("pick-place", 1): AHEAD}
    line = _k4_verdict(tmp_path, cells)
    assert "not met (push +0.050 ± 0.050 (paired t over 2 seeds, t = 1.00, one-sided p = 0.250), pick-place " in line
    assert "pick-place +0.100 ± 0.000 (paired t over 2 seeds, t = inf, one-sided p = 0.000)" in line
    assert "; push by seed: +0.100 ± " in line
    assert " / +0.000 ± 0.000; 2 seeds" in line and "pick-place by seed" not in line


def test_trajectory_verdict_is_the_t_test_over_seeds_not_one_standard_error(tmp_path):
    """Three push-v3 seeds at +0.15 / +0.10 / −0.05: the mean +0.067 is above its standard error (0.060), which met
    the old rule, but the t over 3 seeds is 1.11, one-sided p = 0.191: not met."""
    ones = {("push", 0): "1" * 13 + "0" * 7, ("push", 1): AHEAD, ("push", 2): "1" * 9 + "0" * 11}
    line = _k4_verdict(tmp_path, ones | {("pick-place", seed): STRONG for seed in range(3)})
    assert "not met (push +0.067 ± 0.085 (paired t over 3 seeds, t = 1.11, one-sided p = 0.191), pick-place" in line


def _bc_tune_logs(out: Path, name: str, successes: list[bool], stops: int, kls: list[float]) -> None:
    """Monitor rows (10 steps each) and an SB3 stdout log with ``stops`` early stops and one table per ``kls``."""
    ppo = out / "logs" / name / "ppo" / "env_1"
    ppo.mkdir(parents=True)
    rows = "".join(f"0,1,{i}.0,{ok},10\n" for i, ok in enumerate(successes))
    (ppo / "0.monitor.csv").write_text('#{"t_start": 0.0, "env_id": "x"}\nr,l,t,is_success,inner_steps\n' + rows)
    tables = [f"| iterations | {10 * (i + 1)} |\n| approx_kl | {kl} |\n| std | 0.3 |" for i, kl in enumerate(kls)]
    early = ["Early stopping at step 0 due to reaching max kl: 9.00"] * stops
    (out / "logs" / name / "job.log").write_text("\n".join(early + tables) + "\n")


def test_bc_tune_page_pairs_each_recipe_with_the_anchor_and_reads_its_logs(tmp_path, monkeypatch):
    """``report_bc_tune``: each run's greedy success paired with the anchor's on the same episodes, its training
    success by quarter, early stops and logged approx KL from its logs (kept in the record), and the pass test:
    a recipe that falls below the anchor, or whose training success drops, does not pass."""
    import report_bc_tune
    from experiments import GROUPS

    monkeypatch.setattr(report_bc_tune, "draw_figure", lambda *a, **k: None)
    (tmp_path / "runs").mkdir()
    task, env_id, bc = "MetaWorld-push-v3", "sb3_dvla/MetaWorld-push-v3", "MetaWorld-push-v3-10demos-bc"
    anchor = [_row(task, env_id, None, 0, m, "1111100000") for m in ("deterministic", "stochastic")]
    (tmp_path / "pairs" / bc).mkdir(parents=True)  # the anchor's rows as benchmarks/sft_pairs.py stores them
    entry = dict(sft=f"benchmarks/results/sft/defaults/{bc}.pt", rows=anchor)
    (tmp_path / "pairs" / bc / f"{task}-k0-10.json").write_text(json.dumps(entry))
    cases = {  # group: greedy outcomes, training successes (8 episodes: two per quarter), early stops, logged KLs
        "bct-push-lr1e-4": ("0000000000", [True, True, True, False, False, False, False, False], 18, [0.03, 5.0, 7.0]),
        "bct-push-lr1e-5": ("1111110000", [False, True, True, True, True, True, True, False], 1, [0.01, 0.02]),
    }
    for group, (greedy, train, stops, kls) in cases.items():
        run = next(g for g in GROUPS if g.name == group).run(0)
        rows = [_row(task, run.env_id, None, 0, m, greedy) for m in ("deterministic", "stochastic")]
        run.timesteps = 30 * 512  # a run's decisions, as rl_results records them (run and record agree)
        record = dict(run=run.__dict__, rows=rows, decisions=run.timesteps)
        (tmp_path / "runs" / f"{run.name}.json").write_text(json.dumps(record))
        _bc_tune_logs(tmp_path, run.name, train, stops, kls)
    text, summary = report_bc_tune.bc_tune_page(tmp_path, update=True, pairs=tmp_path / "pairs")
    bad, good = summary["bct-push-lr1e-4-s0"], summary["bct-push-lr1e-5-s0"]
    assert bad["greedy_vs_anchor"][0] == pytest.approx(-0.5) and good["greedy_vs_anchor"][0] == pytest.approx(0.1)
    assert bad["train_success_by_quarter"] == [1.0, 0.5, 0.0, 0.0] and bad["early_stops"] == 18
    assert bad["updates"] == 30 and bad["median_logged_approx_kl"] == pytest.approx(5.0)
    assert good["train_success_by_quarter"] == [0.5, 1.0, 1.0, 0.5] and (bad["passes"], good["passes"]) == (False, True)
    assert "| bct-push-lr1e-4-s0 | learning_rate 1e-4 | 0.500 | 0.000 (-0.500 ± 0.167) |" in text and "18 of 30" in text
    # the facts live in the records now: the page rebuilds without the logs
    import shutil

    shutil.rmtree(tmp_path / "logs")
    assert report_bc_tune.bc_tune_page(tmp_path, pairs=tmp_path / "pairs") == (text, summary)


@pytest.mark.parametrize(
    "greedy, quarters, ok",
    [((-0.02, 0.03), [0.4, 0.38, 0.5, 0.6], True), ((-0.04, 0.03), [0.4, 0.5], False),
     ((0.1, 0.03), [0.4, 0.5, 0.34, 0.6], False), ((0.0, 0.0), [None, None], False)],
)  # fmt: skip
def test_a_bc_recipe_passes_only_near_the_anchor_without_a_training_drop(greedy, quarters, ok):
    from report_bc_tune import passes

    assert passes(greedy, quarters) is ok


def test_compute_line_sums_each_seeds_recorded_training_hours():
    """Seed 0's two runs add up; a record without a wall time is left out of both the sum and the count."""
    from report_headline import compute_line

    records = [
        {"run": {"seed": 0}, "train_wall_seconds": 3600.0},
        {"run": {"seed": 0}, "train_wall_seconds": 5400.0},
        {"run": {"seed": 1}, "train_wall_seconds": 1800.0},
        {"run": {"seed": 1}},
    ]
    line = compute_line(records)
    assert "seed 0 2.5 h over 2 runs" in line
    assert line.endswith("seed 1 0.5 h over 1 run.")


def test_every_test_pool_record_was_claimed_in_the_ledger():
    from report_test_pool import OUT, rows_of

    ledger = json.loads((OUT / "ledger.json").read_text())
    assert len(ledger) >= len(rows_of())  # every recorded run was claimed (a claim may precede its record)


def test_the_headline_reports_each_model_s_test_pool_evaluation(tmp_path):
    """On the test-pool page a record's figures are its model's test-pool rows, its start's are the same episodes
    of the start's one longer test-pool evaluation, a record without a test-pool evaluation is left out, and a
    row of any other pool is refused."""
    from report_headline import headline_page, on_test_pool

    (tmp_path / "runs").mkdir()
    pool = tmp_path / "test_pool"
    (pool / "runs").mkdir(parents=True)
    (pool / "sft").mkdir()
    one_push = [("MetaWorld-push-v3", "sb3_dvla/MetaWorld-push-v3", None)]
    records = [_record("hl-dvla-push-sft10-k2", s, one_push, 2, "1" * 20, "0" * 20) for s in (0, 1)]
    for record in records:  # validation: every episode solved, from an SFT that solves none
        (tmp_path / "runs" / f"{record['run']['name']}.json").write_text(json.dumps(record))
    # seed 0 on the test pool: 12 of 20; its SFT's 40-episode test evaluation: 10 sub-envs of 4 episodes, the first
    # 2 of each (the 20 a 20-episode run has) solve "10" per sub-env, the other 2 all fail
    tested = [_row(*one_push[0], 2, m, "1" * 12 + "0" * 8) | {"pool": "test"} for m in ("deterministic", "stochastic")]
    (pool / "runs" / "hl-dvla-push-sft10-k2-s0.json").write_text(json.dumps(dict(rows=tested)))
    start = [_row(*one_push[0], 2, m, "1000" * 10) | {"pool": "test"} for m in ("deterministic", "stochastic")]
    sft = records[0]["run"]["sft"]
    (pool / "sft" / "start.json").write_text(json.dumps(dict(sft=sft, rows=start)))
    groups = on_test_pool({"hl-dvla-push-sft10-k2": records}, pool)
    (only,) = groups["hl-dvla-push-sft10-k2"]  # seed 1 has no test-pool evaluation
    # rows come back as EvalRow gives them: a record from before rows named their simulator reads as Farama's
    assert only["run"]["seed"] == 0 and only["rows"] == [r | {"backend": "metaworld"} for r in tested]
    assert [(r["episodes"], r["outcomes"]) for r in only["sft_rows"]] == [(20, "10" * 10)] * 2
    text, summary = headline_page(tmp_path, test_pool=pool)
    entry = summary["gaussian"]["push"]["hl-dvla-push-sft10-k2"]
    assert entry["success"]["deterministic"] == [0.6] and entry["delta"]["deterministic"][0][0] == pytest.approx(0.1)
    assert "**Test pool.**" in text
    validation, _ = headline_page(tmp_path)  # the history page keeps the records' own figures
    assert "**History: the validation pool.**" in validation
    tested[1]["pool"] = "validation"
    (pool / "runs" / "hl-dvla-push-sft10-k2-s0.json").write_text(json.dumps(dict(rows=tested)))
    with pytest.raises(ValueError, match="test-pool figures only"):
        on_test_pool({"hl-dvla-push-sft10-k2": records}, pool)


def test_pixel_page_counts_a_lift_only_at_two_standard_errors(tmp_path):
    from report_pixels import pixels_page

    def row(mode: str, outcomes: str) -> dict:
        n, k = len(outcomes), outcomes.count("1")
        return dict(task="MT10/push-v3", env_id="sb3_dvla/MetaWorld-MT10-v3", fixed_task=1, denoising_steps=2,
                    mode=mode, episodes=n, successes=k, success_rate=k / n, ci_low=0.0, ci_high=1.0,
                    outcomes=outcomes)  # fmt: skip

    start = "1" * 50 + "0" * 150  # 0.25
    lifts = {0: "1" * 50 + "1" * 40 + "0" * 110, 1: "1" * 50 + "1" * 3 + "0" * 147}  # +0.20; +0.015 (under 2 s.e.)
    (tmp_path / "runs").mkdir()
    for seed, after in lifts.items():
        record = dict(run=dict(seed=seed), sim_steps=1000, train_wall_seconds=3600.0,
                      rows=[row(m, after) for m in ("deterministic", "stochastic")],
                      sft_rows=[row(m, start) for m in ("deterministic", "stochastic")])  # fmt: skip
        (tmp_path / "runs" / f"hl-px-push-sft50-k2-group-s{seed}.json").write_text(json.dumps(record))
    page = pixels_page(tmp_path)
    section = page.split("### `hl-px-push-sft50-k2-group`")[1].split("###")[0]
    assert "| 0 | 200 | 0.250 | 0.450 | +0.200 ± 0.028 | yes |" in section
    assert "| 1 | 200 | 0.250 | 0.265 | +0.015 ± 0.009 | no |" in section  # 2 x 0.0086 > 0.015
    assert "Not yet recorded: seeds 2." in section
