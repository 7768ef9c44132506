"""SFT, the evaluation harness and hybrid K selection."""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

import sb3_dvla.sft as sft_module
from sb3_dvla.cli import main
from sb3_dvla.data import collect_demos
from sb3_dvla.data.samples import batch_obs, load_chunk_samples
from sb3_dvla.diffusion.schedule import reveal_counts
from sb3_dvla.evaluation import (
    EvalRow,
    TaskUnit,
    evaluate_model,
    evaluate_units,
    first_episodes,
    paired_difference,
    task_units,
    wilson_interval,
    write_results,
)
from sb3_dvla.experts import ExpertAgent, make_expert
from sb3_dvla.select_k import hybrid_mapping, select_steps
from sb3_dvla.sft import DEFAULT_EPOCHS, SFTConfig, epoch_budget, train_sft
from sb3_dvla.sft_loop import SFTEpochs, mask_counts, masked_token_loss, ordinal_targets


@pytest.fixture(scope="module")
def target_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets")
    result = collect_demos("sb3_dvla/TargetChunk-v0", 48, root=root, progress_bar=False)
    assert result.kept == 48  # the oracle always succeeds
    return root, result.dataset_id


def test_mask_counts_cover_the_sampler_states():
    rng = np.random.default_rng(0)
    counts = mask_counts(32, (1, 2, 4), 20_000, rng)
    expected = {32}  # K = 1 and step 0 of every K: fully masked
    for k in (2, 4):
        cum = np.cumsum(reveal_counts(32, k))[:-1]
        expected |= {32 - int(c) for c in cum}
    assert set(counts.tolist()) == expected and counts.min() >= 1


@pytest.mark.parametrize("target_sigma", [2.0, 0.0], ids=["soft targets (default)", "one-hot"])
def test_sft_learns_the_demonstrated_chunks(target_data, tmp_path, target_sigma):
    root, dataset_id = target_data
    # TargetChunk's observation does not show the time step, so the step-1 samples (same observation, other
    # chunk) would contradict the step-0 ones: train on the full chunks only
    config = SFTConfig(
        epochs=30,
        batch_size=32,
        learning_rate=3e-3,
        chunk_size=2,
        train_steps=(1, 2),
        drop_partial_chunks=True,
        target_sigma=target_sigma,
        policy_kwargs=dict(n_bins=8),
        progress_bar=False,
        checkpoint_every=10,
    )
    result = train_sft([dataset_id], tmp_path / "sft.zip", root=root, config=config, tensorboard_log=tmp_path / "tb")
    first, last = result.history[0], result.history[-1]
    if target_sigma == 0:  # σ = 2 over 8 bins keeps the one-hot loss high while the argmax is right
        assert last["train_loss"] < 0.3 * first["train_loss"]
    assert first["val_accuracy"] < last["val_accuracy"] and last["val_accuracy"] > 0.95
    assert list((tmp_path / "tb").glob("events.out.tfevents.*"))
    assert (tmp_path / "sft.checkpoints" / "epoch_30.zip").exists()
    # greedy decoding reproduces the demonstrated chunk of every task
    model = PPO.load(tmp_path / "sft.zip")
    assert model.sft_info["tasks"] == [["sb3_dvla/TargetChunk-v0", None]]
    expert = make_expert("sb3_dvla/TargetChunk-v0")
    for task in range(4):
        obs = np.eye(4, dtype=np.float32)[task]
        expert.reset()
        demo = np.stack([expert.act(obs), expert.act(obs)])
        for k in (1, 2):
            model.policy.set_denoising_steps(k)
            np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], demo, atol=1e-6)
    # the zip continues with RL
    env = gym.make("sb3_dvla/TargetChunk-v0", chunk_size=2)
    model.set_env(gym.wrappers.RecordEpisodeStatistics(env))
    model.n_steps, model.batch_size = 16, 16
    model._setup_model()  # a fresh buffer for the new n_steps; weights stay
    model.learn(32)
    assert model.num_timesteps == 32


def test_an_interrupted_sft_run_resumes_exactly(target_data, tmp_path, monkeypatch):
    root, dataset_id = target_data
    config = SFTConfig(epochs=6, batch_size=32, learning_rate=3e-3, chunk_size=2, train_steps=(1, 2), patience=3,
                       min_updates=0, average_last=2, checkpoint_every=1, report_every=0, progress_bar=False,
                       policy_kwargs=dict(n_bins=8))  # fmt: skip
    full = train_sft([dataset_id], tmp_path / "full.zip", root=root, config=config)
    original = SFTEpochs.epoch

    def cut(self, epoch, *args):
        if epoch == 4:
            raise KeyboardInterrupt  # the session ends during epoch 4
        return original(self, epoch, *args)

    monkeypatch.setattr(SFTEpochs, "epoch", cut)
    with pytest.raises(KeyboardInterrupt):
        train_sft([dataset_id], tmp_path / "cut.zip", root=root, config=config)
    resume_file = tmp_path / "cut.checkpoints" / "resume.pt"
    assert resume_file.exists()
    monkeypatch.undo()
    with pytest.raises(ValueError, match="another SFT run"):
        train_sft([dataset_id], tmp_path / "cut.zip", root=root, config=replace(config, learning_rate=1e-3))
    resumed = train_sft([dataset_id], tmp_path / "cut.zip", root=root, config=config)
    timing = ("epoch_seconds", "samples_per_second")
    rows = [[{k: v for k, v in r.items() if k not in timing} for r in run.history] for run in (full, resumed)]
    assert rows[0] == rows[1] and resumed.best_epoch == full.best_epoch and not resume_file.exists()
    a, b = (PPO.load(tmp_path / name).policy.state_dict() for name in ("full.zip", "cut.zip"))
    assert all(th.equal(a[k], b[k]) for k in a)


def test_early_stopping_keeps_the_best_validation_epoch(target_data, tmp_path, monkeypatch):
    root, dataset_id = target_data
    config = SFTConfig(epochs=40, batch_size=32, learning_rate=3e-3, chunk_size=2, train_steps=(1, 2), patience=1,
                       min_updates=0, early_stopping_monitor="val_loss", policy_kwargs=dict(n_bins=8),
                       progress_bar=False, checkpoint_every=1)  # fmt: skip
    result = train_sft([dataset_id], tmp_path / "es.zip", root=root, config=config)
    val = [row["val_loss"] for row in result.history]
    assert len(val) < 40  # it stopped (seeded: the validation loss rises at some epoch within 40)
    assert result.best_epoch == int(np.argmin(val)) + 1 and len(val) == result.best_epoch + 1
    assert result.kept["val_loss"] == min(val)
    saved, best = PPO.load(tmp_path / "es.zip"), PPO.load(tmp_path / "es.checkpoints/best.zip")
    last = PPO.load(tmp_path / f"es.checkpoints/epoch_{len(val)}.zip")
    assert sorted(p.name for p in (tmp_path / "es.checkpoints").iterdir()) == ["best.zip", f"epoch_{len(val)}.zip"]
    for (name, a), b in zip(saved.policy.state_dict().items(), best.policy.state_dict().values(), strict=True):
        assert th.equal(a, b), name
    assert any(not th.equal(b, c) for b, c in zip(best.policy.parameters(), last.policy.parameters(), strict=True))
    assert saved.sft_info["best_epoch"] == result.best_epoch and saved.sft_info["epochs_run"] == len(val)
    config = SFTConfig(epochs=40, batch_size=32, learning_rate=3e-3, chunk_size=2, train_steps=(1, 2), patience=1,
                       min_updates=0, early_stopping_monitor="val_accuracy", policy_kwargs=dict(n_bins=8),
                       progress_bar=False)  # fmt: skip
    by_acc = train_sft([dataset_id], tmp_path / "acc.zip", root=root, config=config)
    acc = [row["val_accuracy"] for row in by_acc.history]
    assert by_acc.best_epoch == int(np.argmax(acc)) + 1 and len(acc) == by_acc.best_epoch + 1
    monkeypatch.setattr(sft_module, "DEFAULT_EPOCHS", 2)  # epochs=None: 2 epochs unless min_updates raises them
    config = SFTConfig(batch_size=32, learning_rate=3e-3, chunk_size=2, train_steps=(1, 2), patience=1,
                       min_updates=200, policy_kwargs=dict(n_bins=8), progress_bar=False)  # fmt: skip
    late = train_sft([dataset_id], tmp_path / "late.zip", root=root, config=config)
    batches = -(-late.n_train // 32)
    first_watched = -(-200 // batches)  # the epoch whose end passes 200 gradient steps
    assert len(late.history) >= first_watched > 2  # the 2-epoch default was raised
    assert late.best_epoch >= first_watched  # nothing before min_updates is kept
    capped = train_sft([dataset_id], tmp_path / "cap.zip", root=root, config=replace(config, epochs=3))
    assert len(capped.history) == capped.best_epoch == 3  # an explicit count is a hard cap; its last epoch is kept
    with pytest.raises(ValueError, match="monitor must be one of"):
        train_sft([dataset_id], tmp_path / "m.zip", root=root, config=SFTConfig(epochs=1, chunk_size=2,
                  early_stopping_monitor="val_acc", progress_bar=False))  # fmt: skip
    with pytest.raises(ValueError, match="patience must be >= 1"):
        train_sft([dataset_id], tmp_path / "x.zip", root=root, config=SFTConfig(epochs=1, chunk_size=2, patience=-1,
                  progress_bar=False))  # fmt: skip
    with pytest.warns(UserWarning, match="early stopping is off"):
        r = train_sft([dataset_id], tmp_path / "y.zip", root=root, config=SFTConfig(epochs=2, chunk_size=2,
                      patience=1, val_fraction=0.0, progress_bar=False))  # fmt: skip
    assert r.best_epoch == len(r.history) == 2


def test_epoch_budget_raises_only_the_default_cap():
    # 9 gradient steps an epoch: min_updates=2000 is first watched at epoch ceil(2000 / 9) = 223
    assert epoch_budget(SFTConfig(min_updates=0), 9) == (DEFAULT_EPOCHS, 0)
    assert epoch_budget(SFTConfig(), 9) == (445 + 20, 445)  # the defaults: min_updates 4000, patience 20
    assert epoch_budget(SFTConfig(min_updates=900, patience=20), 9) == (DEFAULT_EPOCHS, 100)  # 120 < 200
    assert epoch_budget(SFTConfig(min_updates=2000, epochs=5), 9) == (5, 5)  # a hard cap: its last epoch watched
    assert epoch_budget(SFTConfig(min_updates=2000, epochs=300), 9) == (300, 223)
    with pytest.raises(ValueError, match="epochs must be >= 1"):
        epoch_budget(SFTConfig(epochs=0), 9)
    with pytest.raises(ValueError, match="min_updates must be >= 0"):
        epoch_budget(SFTConfig(min_updates=-1), 9)


def test_sft_of_a_reference_kl_policy_is_its_own_reference(target_data, tmp_path):
    root, dataset_id = target_data
    config = SFTConfig(epochs=2, chunk_size=2, progress_bar=False,
                       policy_kwargs=dict(n_bins=8, entropy_term="reference_kl"))  # fmt: skip
    train_sft([dataset_id], tmp_path / "kl.zip", root=root, config=config)
    state = PPO.load(tmp_path / "kl.zip").policy.state_dict()
    moved = [k for k in state if k.startswith("denoiser.")]
    assert moved and all(th.equal(state[k], state[f"reference.{k}"]) for k in moved)


def test_obs_noise_reaches_training_minibatches_only(target_data):
    root, dataset_id = target_data
    samples = load_chunk_samples([dataset_id], 2, root=root)
    model = PPO("DVLAPolicy", gym.make("sb3_dvla/TargetChunk-v0", chunk_size=2), policy_kwargs=dict(n_bins=8))
    policy = model.policy
    seen: list[th.Tensor] = []
    policy.denoiser.cond_proj.register_forward_pre_hook(lambda _m, args: seen.append(args[0].detach().clone()))
    index = np.arange(len(samples.chunks))
    clean = policy.extract_features(batch_obs(samples.observations, index, policy.device)).detach()  # (N, F)
    epochs = SFTEpochs(policy, samples, np.random.default_rng(0), batch_size=len(index), train_steps=(1, 2),
                       learning_rate=0.0, obs_noise=0.5)  # fmt: skip
    epochs.run(index, train=True)
    noise = seen[-1] - clean
    assert abs(noise.std().item() - 0.5) < 0.05 and abs(noise.mean().item()) < 0.05
    epochs.run(index, train=False)  # validation: the clean features
    assert th.equal(seen[-1], clean)
    SFTEpochs(policy, samples, np.random.default_rng(0), batch_size=len(index), train_steps=(1, 2),
              learning_rate=0.0).run(index, train=True)  # fmt: skip
    assert th.equal(seen[-1], clean)  # no noise by default


def test_ordinal_soft_targets_match_a_hand_computation(target_data):
    # q(v) ∝ exp(-(v - x0)² / 2σ²): bin 2 of 5 at σ = 1 gives weights e^-2, e^-0.5, 1, e^-0.5, e^-2 (normalised)
    q = ordinal_targets(th.tensor([[2, 0]]), 5, 1.0)  # (1, 2, 5)
    w = th.exp(-0.5 * th.tensor([4.0, 1.0, 0.0, 1.0, 4.0]))
    assert th.allclose(q[0, 0], w / w.sum()) and th.allclose(q.sum(-1), th.ones(1, 2))
    assert q[0, 1].argmax() == 0 and q[0, 1, 0] > q[0, 1, 1] > q[0, 1, 2]
    assert th.allclose(ordinal_targets(th.tensor([[3]]), 5, 1e-3)[0, 0], th.eye(5)[3])  # σ -> 0: one-hot
    # the loss is -Σ_v q(v) log p(v) on the masked valid positions; σ -> 0 gives the cross-entropy
    root, dataset_id = target_data
    samples = load_chunk_samples([dataset_id], 2, root=root)
    policy = PPO("DVLAPolicy", gym.make("sb3_dvla/TargetChunk-v0", chunk_size=2), policy_kwargs=dict(n_bins=8)).policy
    policy.set_training_mode(False)
    index = np.arange(len(samples.chunks))
    obs, tokens = batch_obs(samples.observations, index, policy.device), policy.tokenizer.encode(samples.chunks)
    tokens = th.as_tensor(tokens)
    valid, n = th.ones_like(tokens, dtype=th.bool), th.full((len(index),), tokens.shape[1])  # every position masked
    th.manual_seed(0)
    hard, _ = masked_token_loss(policy, obs, tokens, n, valid)
    th.manual_seed(0)
    near, _ = masked_token_loss(policy, obs, tokens, n, valid, target_sigma=1e-3)
    th.manual_seed(0)
    soft, _ = masked_token_loss(policy, obs, tokens, n, valid, target_sigma=1.5)
    x = th.where(valid, th.full_like(tokens, policy.denoiser.mask_id), tokens)
    logits, _ = policy.denoiser(policy.denoiser.condition(policy.extract_features(obs)), x)
    by_hand = -(ordinal_targets(tokens, 8, 1.5) * logits.log_softmax(-1)).sum(-1).mean()
    assert th.allclose(near, hard, atol=1e-5) and th.allclose(soft, by_hand, atol=1e-5)
    # validation (train=False) scores the one-hot loss whatever σ is
    kw = dict(batch_size=len(index), train_steps=(1,), learning_rate=0.0)
    plain = SFTEpochs(policy, samples, np.random.default_rng(0), **kw).run(index, train=False)
    smoothed = SFTEpochs(policy, samples, np.random.default_rng(0), target_sigma=1.5, **kw).run(index, train=False)
    assert plain == smoothed


def test_sft_cli_and_bad_input(target_data, tmp_path, capsys):
    root, dataset_id = target_data
    argv = [
        "sft",
        "--data",
        dataset_id,
        "--root",
        str(root),
        "--out",
        str(tmp_path / "m.zip"),
        "--epochs",
        "1",
        "--chunk-size",
        "2",
        "--policy-kwargs",
        "dict(n_bins=8)",
        "--no-progress-bar",
    ]
    assert main(argv) == 0
    assert "SFT sb3_dvla/TargetChunk-v0 on 1 dataset(s)" in capsys.readouterr().out
    with pytest.raises(FileNotFoundError, match="sb3-dvla collect"):
        train_sft(["sb3_dvla/nothing/expert-v0"], tmp_path / "x.zip", root=root)
    with pytest.raises(ValueError, match="chunks"):  # init model has chunk 2, the data is cut into chunks of 4
        train_sft(
            [dataset_id],
            tmp_path / "y.zip",
            root=root,
            init=tmp_path / "m.zip",
            config=SFTConfig(epochs=1, chunk_size=4, progress_bar=False),
        )


class PickyExpert:
    """A stateless expert that acts only when the goal's x is above ``x_min`` (else it stands still): it solves
    some task variations and fails others, so the order of per-episode outcomes can be checked."""

    stateless = True

    def __init__(self, env_id: str, x_min: float) -> None:
        self.inner, self.x_min, self.name = make_expert(env_id), x_min, "picky"

    def act(self, obs: np.ndarray) -> np.ndarray:
        action = self.inner.act(obs)
        return action if obs[-3] > self.x_min else np.zeros_like(action)


def test_harness_matches_an_independent_loop():
    """The harness's number and per-episode outcomes for a scripted agent equal a plain loop over the same seeds."""
    env_id, episodes, n_envs, seed = "sb3_dvla/MetaWorld-door-open-v3", 9, 3, 5
    expert = PickyExpert(env_id, x_min=-0.23)  # goal x ranges over about [-0.30, -0.20]
    agent = ExpertAgent(expert)  # type: ignore[arg-type]

    def harness(agent: ExpertAgent) -> EvalRow:
        kwargs = dict(modes=["deterministic"], n_envs=n_envs, seed=seed, chunk_size=1)
        return evaluate_units(lambda _k: agent, [TaskUnit(env_id)], [1], episodes, **kwargs)[0]  # type: ignore[arg-type]

    row = harness(agent)
    # independent loop: env i starts at seed + i and runs its share of episodes back to back
    successes = []
    for i in range(n_envs):
        env = gym.make(env_id, chunk_size=1, seed_pool="eval")
        obs, _ = env.reset(seed=seed + i)
        for _ in range((episodes + i) // n_envs):
            while True:
                obs, _, terminated, truncated, info = env.step(expert.act(obs)[None])
                if terminated or truncated:
                    successes.append(bool(info["is_success"]))
                    obs, _ = env.reset()
                    break
    assert row.episodes == episodes == len(successes)
    assert row.successes == sum(successes)
    assert 0 < sum(successes) < episodes  # both outcomes occur, so the order below is informative
    # ordered by (sub-env, episode), whatever order the episodes finished in: flag j is the same variation for
    # every agent, which is what paired_difference relies on
    assert row.outcomes == "".join("1" if s else "0" for s in successes)
    always = harness(ExpertAgent(make_expert(env_id)))
    # where the picky agent acted it *is* the expert, on the same variation: the same episode, the same success
    assert all(always.outcomes[j] == "1" for j, s in enumerate(successes) if s)
    assert always.successes > row.successes
    diff, se = paired_difference(row, always)
    assert diff == pytest.approx((always.successes - row.successes) / episodes)
    # a longer evaluation holds the shorter one: the first episodes of each sub-env are the same variations
    longer = evaluate_units(lambda _k: agent, [TaskUnit(env_id)], [1], 2 * episodes, modes=["deterministic"],
                            n_envs=n_envs, seed=seed, chunk_size=1)[0]  # type: ignore[arg-type]  # fmt: skip
    assert first_episodes(longer.outcomes, episodes, n_envs) == row.outcomes != longer.outcomes[:episodes]
    assert se > 0


def test_paired_difference_by_hand():
    def row(outcomes: str) -> EvalRow:
        n, k = len(outcomes), outcomes.count("1")
        return EvalRow("t", "e", None, 1, "deterministic", n, k, k / max(n, 1), 0.0, 1.0, outcomes)

    d = np.array([1, 0, 0, -1, 0, 0, 0, 1], dtype=float)  # after - before, episode by episode
    diff, se = paired_difference(row("00110010"), row("10100011"))
    assert diff == pytest.approx(d.mean()) and se == pytest.approx(np.sqrt(d.var(ddof=1) / len(d)))
    with pytest.raises(ValueError, match="same episodes"):
        paired_difference(row("0101"), row("01"))
    with pytest.raises(ValueError, match="per-episode outcomes"):
        paired_difference(row(""), row(""))


def test_harness_rows_files_and_untrained_task_warning(target_data, tmp_path):
    root, dataset_id = target_data
    config = SFTConfig(epochs=2, chunk_size=2, policy_kwargs=dict(n_bins=8), progress_bar=False)
    train_sft([dataset_id], tmp_path / "m.zip", root=root, config=config)
    model = PPO.load(tmp_path / "m.zip")
    rows = evaluate_model(model, ["sb3_dvla/TargetChunk-v0"], [1, 2], 8, n_envs=4)
    assert [(r.denoising_steps, r.mode) for r in rows] == [
        (1, "deterministic"),
        (1, "stochastic"),
        (2, "deterministic"),
        (2, "stochastic"),
    ]
    assert model.policy.steps.to_spec() == 2  # restored after the sweep
    files = write_results(rows, tmp_path / "eval")
    assert json.loads(Path(files["json"]).read_text())["rows"][0]["episodes"] == 8
    assert Path(files["csv"]).read_text().startswith("task,env_id,fixed_task,denoising_steps")
    assert Path(files["png"]).stat().st_size > 1000
    dict_model = PPO("DVLAPolicy", gym.make("sb3_dvla/TargetChunkDict-v0", chunk_size=2), policy_kwargs=dict(n_bins=8))
    dict_model.sft_info = model.sft_info  # trained on the Box task only
    with pytest.warns(UserWarning, match="not trained on TargetChunkDict-v0"):
        evaluate_model(dict_model, ["sb3_dvla/TargetChunkDict-v0"], [1], 2, modes=["deterministic"], n_envs=1)


def test_wilson_interval():
    low, high = wilson_interval(45, 50)
    assert 0.78 < low < 0.79 and 0.95 < high < 0.96  # 0.9 at n = 50
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


def rows_of(table):
    return [
        dict(task=t, env_id="sb3_dvla/MetaWorld-MT10-v3", fixed_task=i, denoising_steps=k, mode=m, success_rate=s)
        for i, (t, by_k) in enumerate(table.items())
        for k, s in by_k.items()
        for m in ("deterministic",)
    ]


def test_selection_rule_on_hand_made_inputs():
    table = {
        "easy": {1: 0.96, 2: 0.98, 4: 1.00},  # 1 is within 0.05 of the best
        "hard": {1: 0.40, 2: 0.70, 4: 0.90},  # only 4
        "tie": {1: 0.80, 2: 0.80, 4: 0.80},  # ties go to the smallest K
        "middle": {1: 0.50, 2: 0.86, 4: 0.90},  # 2 is within 0.05
        "non-monotone": {1: 0.30, 2: 0.90, 4: 0.85},  # the best is K = 2
    }
    rows = rows_of(table)
    assert select_steps(rows) == {"easy": 1, "hard": 4, "tie": 1, "middle": 2, "non-monotone": 2}
    assert select_steps(rows, tolerance=0.0) == {"easy": 4, "hard": 4, "tie": 1, "middle": 4, "non-monotone": 2}
    mapping = hybrid_mapping(rows)
    assert mapping["denoising_steps"] == {0: 1, 1: 4, 2: 1, 3: 2, 4: 2}
    assert mapping["policy_kwargs"] == "dict(denoising_steps={0: 1, 1: 4, 2: 1, 3: 2, 4: 2}, task_slice=(39, 49))"
    with pytest.raises(ValueError, match="tolerance"):
        select_steps(rows, tolerance=-0.1)


def test_mt10_expands_to_ten_task_units():
    units = task_units(["sb3_dvla/MetaWorld-MT10-v3", "sb3_dvla/FetchPush-v4"])
    assert len(units) == 11 and units[3].name == "MT10/door-open-v3" and units[-1].fixed_task is None
    assert asdict(units[0]) == {"env_id": "sb3_dvla/MetaWorld-MT10-v3", "fixed_task": 0}


def test_eval_and_select_k_cli(target_data, tmp_path, capsys):
    root, dataset_id = target_data
    model_path = tmp_path / "m.zip"
    config = SFTConfig(epochs=1, chunk_size=2, policy_kwargs=dict(n_bins=8), progress_bar=False)
    train_sft([dataset_id], model_path, root=root, config=config)
    argv = [
        "eval",
        "--model",
        str(model_path),
        "--env",
        "sb3_dvla/TargetChunk-v0",
        "--denoising-steps",
        "1,2",
        "--episodes",
        "4",
        "--n-envs",
        "2",
        "--out",
        str(tmp_path / "ev"),
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "TargetChunk-v0" in printed and "hybrid K (tolerance 0.05)" in printed
    mapping = json.loads((tmp_path / "ev" / "hybrid_steps.json").read_text())
    assert mapping["denoising_steps"] in (1, 2) and mapping["policy_kwargs"].startswith("dict(denoising_steps=")
    assert main(["select-k", "--eval", str(tmp_path / "ev" / "eval.json"), "--tolerance", "1.0"]) == 0
    assert json.loads((tmp_path / "ev" / "hybrid_steps.json").read_text())["denoising_steps"] == 1


def test_evaluate_model_with_its_own_per_task_steps():
    from sb3_dvla.diffusion.steps import DenoisingSteps

    steps = DenoisingSteps({0: 1, 3: 2, "default": 4}, n_tokens=8, schedule="cosine")
    assert [steps.for_task(t) for t in (0, 3, 7, None)] == [1, 2, 4, 4]
    with pytest.raises(ValueError, match="no entry"):
        DenoisingSteps({0: 1}, n_tokens=8, schedule="cosine").for_task(5)
    words = {"image": th.zeros(1, 3, 8, 8), "instruction": th.ones(1, 16)}  # no task id to key a K on
    with pytest.raises(ValueError, match=r"one K, e\.g\. --policy-kwargs"):
        steps.task_ids(words)
    with pytest.raises(ValueError, match="set task_key="):
        steps.task_ids({"state": th.zeros(1, 3)})
    env = gym.make("sb3_dvla/TargetChunkDict-v0", chunk_size=2)
    model = PPO("DVLAPolicy", env, seed=0, policy_kwargs=dict(n_bins=8, denoising_steps={0: 1, "default": 4}))
    rows = evaluate_model(model, ["sb3_dvla/TargetChunkDict-v0"], None, 4, modes=("deterministic",), n_envs=2)
    assert [(r.denoising_steps, r.episodes) for r in rows] == [(4, 4)]  # a single-task id decodes with the default
    assert model.policy.steps.to_spec() == {0: 1, "default": 4}  # untouched
    from sb3_dvla.evaluation import TaskUnit, task_units

    unit = TaskUnit("sb3_dvla/MetaWorld-MT10-v3", 3)
    assert task_units([unit, "sb3_dvla/TargetChunk-v0"]) == [unit, TaskUnit("sb3_dvla/TargetChunk-v0")]


def test_sft_defaults_standardise_observations_unless_told_otherwise():
    from sb3_dvla.sft import sft_policy_kwargs

    assert sft_policy_kwargs(SFTConfig()) == dict(
        normalize_observations=True, features_extractor_kwargs={"min_std": 0.05}
    )
    mine = sft_policy_kwargs(SFTConfig(policy_kwargs=dict(n_bins=8, features_extractor_kwargs=dict(clip=5.0))))
    assert mine == dict(normalize_observations=True, n_bins=8, features_extractor_kwargs={"min_std": 0.05, "clip": 5.0})
    assert sft_policy_kwargs(SFTConfig(policy_kwargs=dict(normalize_observations=False))) == dict(
        normalize_observations=False
    )
    assert sft_policy_kwargs(SFTConfig(normalize_observations=False, policy_kwargs=dict(n_bins=8))) == dict(n_bins=8)
    custom = dict(features_extractor_class=object)
    assert sft_policy_kwargs(SFTConfig(policy_kwargs=custom)) == custom


def test_sft_is_bit_reproducible_given_its_seed(target_data, tmp_path):
    """Two SFT runs with one seed give the same weights and history bit for bit (observation standardisation,
    soft targets and early stopping included); another seed does not."""
    root, dataset_id = target_data
    config = SFTConfig(epochs=6, batch_size=32, learning_rate=3e-3, chunk_size=2, train_steps=(1, 2), patience=2,
                       min_updates=0, policy_kwargs=dict(n_bins=8), progress_bar=False)  # fmt: skip
    runs = [train_sft([dataset_id], tmp_path / f"{name}.zip", root=root, config=replace(config, seed=seed))
            for name, seed in (("a", 0), ("b", 0), ("c", 1))]  # fmt: skip
    learned = [[{k: v for k, v in row.items() if "second" not in k} for row in r.history] for r in runs]  # no times
    assert learned[0] == learned[1] and learned[0] != learned[2]
    a, b, c = (PPO.load(tmp_path / f"{name}.zip").policy.state_dict() for name in "abc")
    for name in a:
        assert th.equal(a[name], b[name]), name
    assert any(not th.equal(a[name], c[name]) for name in a)


def test_average_last_keeps_the_mean_of_the_kept_epoch_and_those_before_it(target_data, tmp_path):
    """``average_last = n``: the saved weights are the mean of the checkpoints of epochs ``best − n + 1 .. best``
    (with and without early stopping); bad values say what to give."""
    root, dataset_id = target_data
    config = SFTConfig(epochs=8, batch_size=32, learning_rate=3e-3, chunk_size=2, train_steps=(1, 2), patience=2,
                       min_updates=0, average_last=3, policy_kwargs=dict(n_bins=8), progress_bar=False,
                       checkpoint_every=1, keep_checkpoints=8)  # fmt: skip
    for name, cfg in (("es", config), ("all", replace(config, patience=None))):
        result = train_sft([dataset_id], tmp_path / f"{name}.zip", root=root, config=cfg)
        best = result.best_epoch
        assert best >= 3
        folder = tmp_path / f"{name}.checkpoints"
        states = [PPO.load(folder / f"epoch_{e}.zip").policy.state_dict() for e in range(best - 2, best + 1)]
        saved = PPO.load(tmp_path / f"{name}.zip").policy.state_dict()
        for key, value in saved.items():
            if value.is_floating_point():
                assert th.allclose(value, sum(s[key] for s in states) / 3, atol=1e-6), key
        assert any(not th.equal(saved[k], states[-1][k]) for k in saved)  # not simply the kept epoch's own
    with pytest.raises(ValueError, match="average_last must be an integer >= 1"):
        train_sft([dataset_id], tmp_path / "x.zip", root=root, config=replace(config, average_last=0))
