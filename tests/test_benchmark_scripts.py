"""The diagnostic scripts of ``benchmarks/`` run end to end at toy sizes (their pages' figures are rebuilt from
their JSON in test_results_pages.py; this checks that the scripts themselves still build their envs and policies
from the committed files and measure what they say). Nothing under ``benchmarks/results`` is written."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.usefixtures("benchmarks_on_path")


def captured(monkeypatch: pytest.MonkeyPatch, module: object) -> dict:
    """Replace ``module.publish`` so that a script's record lands in the returned dict, not in results/."""
    out: dict = {}

    def publish(name: str, record: dict, page) -> None:
        out.update(name=name, record=record, page=page(record))

    monkeypatch.setattr(module, "publish", publish)
    return out


def test_gradient_agreement_runs_on_every_policy(monkeypatch):
    import gradient_agreement as script

    for name, value in dict(N_ENVS=2, N_STEPS=8, SPLITS=2, RANK_SAMPLE=4, SEEDS=(0,)).items():
        monkeypatch.setattr(script, name, value)
    out = captured(monkeypatch, script)
    script.main()
    rows = out["record"]["rows"]
    assert len(rows) == 4 and {row["decisions"] for row in rows} == {16}  # 2 DVLA zips (one at K = 1), Gaussian
    for row in rows:
        assert 1 / 16 <= row["top1_share"] <= 1 and row["norm_max_over_median"] >= 1
        assert 0 < row["top_direction_share"] <= row["top5_direction_share"] <= 1 + 1e-6
        assert -1 <= row["cosine_mean"] <= 1
    assert out["name"] == "gradient_agreement" and rows[-1]["policy"] in out["page"]


def test_exploration_spread_samples_every_policy(monkeypatch):
    import exploration_spread as script

    monkeypatch.setattr(script, "EPISODES", 1)
    monkeypatch.setattr(script, "DRAWS", 3)
    out = captured(monkeypatch, script)
    script.main()
    rows = {row["policy"]: row for row in out["record"]["rows"]}
    assert len(rows) == 6 and out["record"]["states"] > 0
    anchor = next(row for name, row in rows.items() if name.startswith("BC-Gaussian at its start"))
    assert anchor["spread"] > 0 and anchor["frozen"] == 0  # continuous draws never repeat an entry exactly
    assert all(0 <= row["frozen"] <= 1 and row["spread"] >= 0 for row in rows.values())


def test_bc_saturation_clip_bounds_the_mean(benchmarks_on_path, tmp_path):
    """Run as its command line runs it, in a fresh interpreter (an env made before ``sb3_dvla`` registers its ids
    fails only there)."""
    out = tmp_path / "saturation.json"
    command = [
        sys.executable,
        str(benchmarks_on_path / "probes" / "bc_saturation.py"),
        "--n-envs",
        "2",
        "--n-steps",
        "8",
    ]
    subprocess.run([*command, "--batch", "8", "--out", str(out)], check=True, capture_output=True, timeout=300)
    unclipped, clipped = json.loads(out.read_text())["rows"]
    assert unclipped["clip_mean"] is None and clipped["clip_mean"] == 5.0
    assert clipped["max_abs_mean"] <= 5.0 + 1e-6 < unclipped["max_abs_mean"]  # the drifted policy's mean ran past 5


class _ConstantPolicy:
    """A stand-in for a PPO model: the same action at every state."""

    def __init__(self, action: list[float]) -> None:
        import numpy as np

        self.action = np.asarray([action], dtype=np.float32)  # (1, 4): one env

    def predict(self, obs, deterministic: bool = True):
        return self.action, None


def test_greedy_stall_tells_a_still_hand_from_a_moving_one():
    """A zero action leaves the hand where it starts, short of the goal: each episode fails and stalls. Of given
    episodes, only a failure whose goal distance barely changed over the window counts; a moving one and a success
    do not."""
    import greedy_stall as script

    still = script.summary(script.play(_ConstantPolicy([0.0, 0.0, 0.0, 0.0]), True, 2))
    assert still["failures"] == 2 and still["stalled"] == 2 and still["stalled_action_norm_max"] == 0.0
    assert all(d > script.SUCCESS_RADIUS for d in still["stalled_distance"])
    episodes = [
        dict(success=True, final_distance=0.01, tail_distance_change=0.0, tail_action_norm=0.0),
        dict(success=False, final_distance=0.08, tail_distance_change=0.01, tail_action_norm=0.3),  # moving
        dict(success=False, final_distance=0.07, tail_distance_change=0.0002, tail_action_norm=0.002),
    ]
    row = script.summary(episodes)
    assert row == dict(
        episodes=3,
        success_rate=0.333,
        failures=2,
        stalled=1,
        stalled_distance=[0.07, 0.07],
        stalled_action_norm_max=0.002,
        failed_tail_distance_change_max=0.01,
    )


def test_a_chain_is_each_run_a_continuation_starts_from_in_order(benchmarks_on_path):
    """``rl_results.py --chain``: a continuation's runs, first start first; ``selected`` chains every model of
    ``experiments.SELECTED``, each starting from a registered group's run."""
    from experiments import GROUPS, SELECTED, chain
    from rl_results import chains

    assert chain("g-then-T0.5-then-T0.25-lr1e-5-s1") == ["g-s1", "g-then-T0.5-s1", "g-then-T0.5-then-T0.25-lr1e-5-s1"]
    assert chain("g-s0") == ["g-s0"]
    names = chains("selected")
    assert [n for n in names if n in SELECTED] == list(SELECTED)
    firsts = [chain(run)[0] for run in SELECTED]
    assert {f.rpartition("-s")[0] for f in firsts} <= {g.name for g in GROUPS}


def test_the_language_page_pairs_each_variant_with_the_training_instruction(benchmarks_on_path):
    from pixel_language import VARIANTS, markdown, shown

    tasks = ("reach-v3", "push-v3")
    assert shown("paraphrase 2", 0, tasks) == dict(paraphrase=2) and shown("training", 1, tasks) == {}
    assert shown("control", 1, tasks) == dict(instruction_task="reach-v3")  # the next task, wrapping around
    outcomes = {"training": ("1111", "1100"), "paraphrase 0": ("1111", "1000"), "control": ("0000", "0100")}
    rows = [dict(variant=v, fixed_task=t, task=f"MT10/{tasks[t]}", outcomes=o, success_rate=o.count("1") / 4)
            for v, pair in outcomes.items() for t, o in enumerate(pair)]  # fmt: skip
    page = markdown(dict(model="m.zip", episodes=4, rows=rows))
    assert "| reach | 1.00 | 1.00 | - | - | 0.00 |" in page and len(VARIANTS) == 5
    assert "- paraphrase 0 - training: -0.125 ± 0.125" in page  # one of 8 paired episodes lost
    assert "- control - training: -0.625 ±" in page and "paraphrase 1 -" not in page  # not run: no line


def test_the_pixel_cost_row_counts_decisions_and_simulator_steps(benchmarks_on_path):
    from pixel_cost import learn_line, learn_row

    row = learn_row("pixels+proprio, instruction", 32)  # 2 decisions per env of 16: no episode ends
    assert row["decisions"] == 32 and row["sim_steps"] == 8 * 32 and row["extractor"] == "MultimodalTokens"
    assert 0 < row["peak_rss_gib"] < 24 and row["decisions_per_s"] > 0
    assert learn_line(row).startswith("| pixels+proprio, instruction | ")


def test_the_sweeps_best_trial_becomes_a_run_with_its_settings(benchmarks_on_path, tmp_path):
    """benchmarks/sweep.py picks the best complete trial; experiments.sweep_groups trains it beside the recipe."""
    import ast

    from experiments import GROUP, K2, sweep_groups
    from sweep import best_trial, markdown

    params = dict(learning_rate=2e-5, clip_range=0.3, denoising_steps=4, temperature=0.9, group_size=16,
                  critic_warmup=5)  # fmt: skip
    trials = [
        dict(number=0, state="COMPLETE", value=0.6, params={**params, "clip_range": 0.1}, seconds=100.0),
        dict(number=1, state="PRUNED", value=0.9, params=params, seconds=50.0),
        dict(number=2, state="COMPLETE", value=0.8, params=params, seconds=120.0),
        dict(number=3, state="COMPLETE", value=0.8, params={**params, "clip_range": 0.2}, seconds=9.0),
    ]
    best = best_trial(trials)
    assert best is not None and best["number"] == 2  # pruned trials never win; ties go to the earlier trial
    record = tmp_path / "sweep.json"
    assert sweep_groups(record) == ()  # no study yet: no runs
    record.write_text(json.dumps(dict(best=best, decisions=131072)))
    tuned, recipe = sweep_groups(record)
    assert (tuned.decisions, tuned.vec_env, recipe.policy_kwargs, recipe.hyperparams) == (131072, "envpool", K2, GROUP)
    assert tuned.policy_kwargs == "dict(denoising_steps=4, temperature=0.9)" and tuned.sft == recipe.sft
    hp = tuned.hyperparams
    assert (float(hp["learning_rate"]), float(hp["clip_range"])) == (2e-5, 0.3)
    assert ast.literal_eval(hp["vec_env_wrapper"]) == [{"sb3_dvla.VariationGroups": {"group_size": 16}}]
    assert ast.literal_eval(hp["callback"])[0] == {"sb3_dvla.CriticWarmup": {"n_updates": 5}}
    page = markdown(dict(protocol="p", sft="s.zip", trials=trials, best=best, comparison=[]))
    assert "Best trial: 2, validation success 0.800" in page and "Not run yet" in page


def test_the_sweep_comparison_pairs_each_seed_then_pools_the_seeds(benchmarks_on_path, tmp_path, monkeypatch):
    from dataclasses import asdict

    import sweep

    from sb3_dvla.evaluation import EvalRow

    monkeypatch.setattr(sweep, "TEST_RUNS", tmp_path)

    def write(group: str, seed: int, o: str) -> None:  # a test-pool record of 4 episodes, both modes alike
        rows = [asdict(EvalRow("push", "e", None, 2, m, 4, o.count("1"), o.count("1") / 4, 0, 0, o))
                for m in ("deterministic", "stochastic")]  # fmt: skip
        (tmp_path / f"{group}-s{seed}.json").write_text(json.dumps(dict(rows=rows)))

    best, recipe = sweep.GROUPS
    for seed, (a, b) in enumerate((("1100", "1000"), ("0000", "0011"))):
        write(best, seed, a)
        write(recipe, seed, b)
    write(recipe, 2, "1010")  # best-s2 missing: seeds 0 and 1 only, no pooled row
    rows = sweep.comparison()
    assert [(r["seed"], r["diff"]) for r in rows if r["mode"] == "deterministic"] == [(0, 0.25), (1, -0.5)]
    write(best, 2, "1010")
    pooled = [r for r in sweep.comparison() if r["seed"] == "all"]
    assert [(r["mode"], r["episodes"], r["best"], r["recipe"]) for r in pooled] == [
        ("deterministic", 12, round(4 / 12, 4), round(5 / 12, 4)),
        ("stochastic", 12, round(4 / 12, 4), round(5 / 12, 4)),
    ]
    assert pooled[0]["diff"] == round(-1 / 12, 4) and pooled[0]["se"] > 0  # (+0.25 - 0.5 + 0) / 3 seeds


def test_a_start_on_the_test_pool_is_evaluated_at_the_chosen_k_only(benchmarks_on_path, tmp_path):
    import test_pool

    from sb3_dvla.evaluation import TaskUnit
    from sb3_dvla.protocol import TestLedger

    ledger = TestLedger(tmp_path / "ledger.json")
    zip_path = "benchmarks/results/sft/defaults/MetaWorld-push-v3-10demos.zip"
    record = test_pool.evaluate_sft(zip_path, [TaskUnit("sb3_dvla/MetaWorld-push-v3", None)], 1, ledger, ks=(2,))
    rows = record["rows"]
    assert {(r["denoising_steps"], r["mode"]) for r in rows} == {(2, m) for m in test_pool.MODES}
    assert all(r["pool"] == "test" and r["episodes"] == 1 for r in rows)
    with pytest.raises(ValueError, match="evaluated on the test pool already"):  # the other K stay unmeasured
        test_pool.evaluate_sft(zip_path, [TaskUnit("sb3_dvla/MetaWorld-push-v3", None)], 1, ledger, ks=(1,))


def test_goal_ambiguity_measures_the_ray_inside_the_goal_box(benchmarks_on_path):
    import numpy as np
    from goal_ambiguity import best_point_success, ray_segment

    low, high = np.zeros(3), np.ones(3)
    camera = np.array([0.5, 0.5, 3.0])  # above the unit box: a vertical ray crosses it from z = 1 down to z = 0
    segment = ray_segment(camera, np.array([[0.5, 0.5, 0.5]]), low, high)
    np.testing.assert_allclose(segment, [[2.0, 3.0]])
    assert best_point_success(np.array([[2.0, 2.05]]), 0.05)[0] == 1.0  # shorter than the window: always met
    p = best_point_success(segment, 0.05)[0]  # a 0.1 window of a unit segment, density t^2: the far end is best
    np.testing.assert_allclose(p, (3.0**3 - 2.9**3) / (3.0**3 - 2.0**3), rtol=1e-6)
