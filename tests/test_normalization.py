"""ObsStandardizer: standardisation inside the policy, fitted on demos, saved in the zip, exact in replay."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from test_exactness import collect, max_replay_error

from sb3_dvla import DVLAPolicy, InitFromModel, ObsStandardizer, RunningObsStatistics
from sb3_dvla.data import collect_demos
from sb3_dvla.sft import SFTConfig, train_sft


def test_standardised_features_by_hand():
    space = spaces.Dict({"a": spaces.Box(-5, 5, (2,)), "b": spaces.Box(-5, 5, (1,))})
    extractor = ObsStandardizer(space, clip=3.0)
    data = {"a": np.array([[1.0, 2.0], [3.0, 2.0], [5.0, 2.0]]), "b": np.array([[0.0], [1.0], [2.0]])}
    obs = {k: th.as_tensor(v, dtype=th.float32) for k, v in data.items()}
    assert th.equal(extractor(obs), th.cat([obs["a"], obs["b"]], dim=1).clamp(-3, 3))  # unfitted: the identity
    extractor.fit(data)
    expected = np.array([[-1.0, 0.0, -1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 1.0]])  # a[:, 1] is constant: σ = 1
    np.testing.assert_allclose(extractor(obs).numpy(), expected, atol=1e-6)
    assert extractor(obs | {"a": obs["a"] * 100}).max() == 3.0  # clipped
    with pytest.raises(ValueError, match="at least 2"):
        extractor.fit({k: v[:1] for k, v in data.items()})
    with pytest.raises(ValueError, match="flat Box"):
        ObsStandardizer(spaces.Box(0, 255, (3, 8, 8), dtype=np.uint8))


def test_min_std_floors_features_that_barely_move():
    space = spaces.Box(-5, 5, (3,))
    data = np.array([[0.0, 1.0, 2.0], [0.002, 3.0, 2.0], [0.004, 5.0, 2.0]])  # σ = 0.002, 2, 0
    plain, floored = ObsStandardizer(space), ObsStandardizer(space, min_std=0.05, clip=100.0)
    plain.fit(data)
    floored.fit(data)
    np.testing.assert_allclose(plain.std.numpy(), [0.002, 2.0, 1.0], rtol=1e-5)
    np.testing.assert_allclose(floored.std.numpy(), [0.05, 2.0, 1.0], rtol=1e-5)  # constant: still σ = 1
    probe = th.tensor([[0.102, 3.0, 2.0]])  # 0.1 off the demos' mean in the first feature
    assert plain(probe)[0, 0] == 10.0  # 50 σ: clipped
    assert abs(float(floored(probe)[0, 0]) - 2.0) < 1e-5  # 0.1 / 0.05
    with pytest.raises(ValueError, match="min_std"):
        ObsStandardizer(space, min_std=-1.0)


def test_min_std_reaches_the_extractor_through_policy_kwargs(make_target_env):
    env = make_target_env(n_envs=1, horizon=4, n_bins=8)
    kwargs = dict(n_bins=8, normalize_observations=True, features_extractor_kwargs=dict(min_std=0.5))
    model = PPO("DVLAPolicy", env, n_steps=8, batch_size=8, policy_kwargs=kwargs)
    assert model.policy.features_extractor.min_std == 0.5


def test_hidden_mlp_encodes_the_standardised_features_and_sft_trains_it(tmp_path):
    space = spaces.Box(-5, 5, (3,))
    extractor = ObsStandardizer(space, hidden=(16, 8))
    assert extractor.features_dim == 8 and len(extractor.encoder) == 4  # Linear, ReLU, Linear, ReLU
    x = th.randn(5, 3)
    by_hand = th.relu(extractor.encoder[2](th.relu(extractor.encoder[0](x.clamp(-10, 10)))))
    assert th.equal(extractor(x), by_hand)
    assert ObsStandardizer(space).features_dim == 3 and len(ObsStandardizer(space).encoder) == 0
    # through SFT: the encoder is an actor parameter (trained), and the zip keeps it
    root = tmp_path / "datasets"
    dataset_id = collect_demos("sb3_dvla/TargetChunk-v0", 12, root=root, progress_bar=False).dataset_id
    kwargs = dict(n_bins=8, features_extractor_kwargs=dict(hidden=(16,)))
    config = SFTConfig(epochs=2, chunk_size=2, val_fraction=0.25, progress_bar=False, policy_kwargs=kwargs)
    train_sft([dataset_id], tmp_path / "sft.zip", root=root, config=config)
    model = PPO.load(tmp_path / "sft.zip")
    encoder = model.policy.features_extractor.encoder
    assert encoder[0].out_features == 16 and model.policy.denoiser.cond_proj.in_features == 16
    assert any(p is encoder[0].weight for p in model.policy.actor_parameters())  # what SFT's optimizer steps
    obs = th.eye(4)[:2]
    x = th.full((2, model.policy.tokenizer.n_tokens), model.policy.denoiser.mask_id)
    logits, _ = model.policy.denoiser(model.policy._condition(obs), x)
    logits.sum().backward()
    assert encoder[0].weight.grad is not None and encoder[0].weight.grad.abs().sum() > 0  # the loss reaches it
    again = PPO.load(tmp_path / "sft.zip").policy.features_extractor.encoder
    assert th.equal(again[0].weight, encoder[0].weight)  # the zip keeps it


@pytest.mark.parametrize("hidden", [(), (32,)], ids=["linear", "mlp"])
@pytest.mark.parametrize("dict_obs", [False, True], ids=["box", "dict"])
def test_replay_is_exact_with_fitted_statistics(make_target_env, dict_obs, hidden):
    env = make_target_env(n_envs=2, dict_obs=dict_obs, horizon=4, n_bins=16)
    kwargs = dict(n_bins=16, normalize_observations=True, features_extractor_kwargs=dict(hidden=hidden))
    model = PPO("DVLAPolicy", env, n_steps=16, seed=0, policy_kwargs=kwargs)
    extractor = model.policy.features_extractor
    assert isinstance(extractor, ObsStandardizer)
    rng = np.random.default_rng(0)
    sample = [env.observation_space.sample() for _ in range(64)]
    fake = {k: np.stack([s[k] for s in sample]) + rng.normal(size=(64, 1)) for k in sample[0]} if dict_obs else (
        np.stack(sample) * 3 + 1
    )  # fmt: skip
    extractor.fit(fake)
    assert bool(extractor.fitted) and not th.allclose(extractor.std, th.ones_like(extractor.std))
    collect(model)
    assert max_replay_error(model) < 1e-5


def test_task_dims_adds_the_per_task_copy_of_the_standardised_observation():
    space = spaces.Box(-5, 5, (4,))  # 2 state features, then a 2-task one-hot
    extractor = ObsStandardizer(space, task_dims=2)
    assert extractor.features_dim == 4 * 3 and ObsStandardizer(space, task_dims=2, hidden=(8,)).features_dim == 8
    data = np.array([[1.0, 0.0, 1.0, 0.0], [3.0, 2.0, 0.0, 1.0], [5.0, 4.0, 1.0, 0.0], [7.0, 6.0, 0.0, 1.0]])
    extractor.fit(data)
    obs = th.as_tensor(data, dtype=th.float32)
    z = (obs - obs.mean(0)) / obs.std(0)
    by_hand = th.cat([z, z * obs[:, 2:3], z * obs[:, 3:4]], dim=1)  # [z ; z·e_0 ; z·e_1]
    th.testing.assert_close(extractor(obs), by_hand)
    assert th.equal(extractor(obs)[0, 8:], th.zeros(4))  # task 0's row: the task-1 block is zero
    # the conditioning map W·features is then W_0 z + W_t z: a per-task map of the observation
    cond = th.nn.Linear(12, 3, bias=False)
    w0, w_task = cond.weight[:, :4], (cond.weight[:, 4:8], cond.weight[:, 8:])
    th.testing.assert_close(cond(extractor(obs))[1], (w0 + w_task[1]) @ z[1])
    with pytest.raises(ValueError, match="not a one-hot"):
        extractor.fit(data + np.array([0, 0, 0.5, 0]))
    with pytest.raises(ValueError, match="not a one-hot"):  # unfitted (RL without demos): its first batch is checked
        ObsStandardizer(space, task_dims=2)(th.randn(3, 4))
    for bad in (-1, 4):
        with pytest.raises(ValueError, match="task_dims"):
            ObsStandardizer(space, task_dims=bad)


def test_replay_is_exact_and_save_load_keeps_actions_with_task_dims(make_target_env, tmp_path):
    env = make_target_env(n_envs=2, dict_obs=True, horizon=4, n_bins=16)  # Dict keys noise, task_id (one-hot, last)
    n_tasks = env.observation_space["task_id"].shape[0]
    kwargs = dict(n_bins=16, normalize_observations=True, features_extractor_kwargs=dict(task_dims=n_tasks))
    model = PPO("DVLAPolicy", env, n_steps=16, seed=0, policy_kwargs=kwargs)
    extractor = model.policy.features_extractor
    assert isinstance(extractor, ObsStandardizer) and extractor.task_dims == n_tasks
    sample = [env.observation_space.sample() for _ in range(64)]
    one_hot = np.eye(n_tasks, dtype=np.float32)[np.arange(64) % n_tasks]
    extractor.fit({"noise": np.stack([s["noise"] for s in sample]) * 3 + 1, "task_id": one_hot})
    collect(model)
    assert max_replay_error(model) < 1e-5
    model.save(tmp_path / "task.zip")
    again = PPO.load(tmp_path / "task.zip")
    assert again.policy.features_extractor.task_dims == n_tasks
    obs = {"noise": np.array([0.3, -0.2, 0.9], dtype=np.float32), "task_id": one_hot[1]}
    assert np.array_equal(model.predict(obs, deterministic=True)[0], again.predict(obs, deterministic=True)[0])


def test_sft_fits_the_demos_statistics_and_the_zip_keeps_them(tmp_path):
    root = tmp_path / "datasets"
    dataset_id = collect_demos("sb3_dvla/TargetChunk-v0", 12, root=root, progress_bar=False).dataset_id
    config = SFTConfig(epochs=2, chunk_size=2, val_fraction=0.25, progress_bar=False,
                       policy_kwargs=dict(n_bins=8, normalize_observations=True))  # fmt: skip
    train_sft([dataset_id], tmp_path / "sft.zip", root=root, config=config)
    model = PPO.load(tmp_path / "sft.zip")
    assert isinstance(model.policy, DVLAPolicy) and model.policy.normalize_observations
    extractor = model.policy.features_extractor
    assert isinstance(extractor, ObsStandardizer) and bool(extractor.fitted)
    # TargetChunk observations are one-hot task ids: the fitted mean is each task's share of the training samples
    assert float(extractor.mean.min()) > 0 and float(extractor.mean.sum()) == pytest.approx(1.0, abs=1e-5)
    obs = np.eye(4, dtype=np.float32)[1]
    again = PPO.load(tmp_path / "sft.zip")
    assert np.array_equal(model.predict(obs, deterministic=True)[0], again.predict(obs, deterministic=True)[0])


def test_double_standardisation_is_refused(tmp_path):
    make = lambda: gym.make("sb3_dvla/TargetChunk-v0", chunk_size=2)  # noqa: E731
    sft = PPO("DVLAPolicy", DummyVecEnv([make]), policy_kwargs=dict(n_bins=8, normalize_observations=True))
    sft.save(tmp_path / "sft.zip")
    env = VecNormalize(DummyVecEnv([make]), norm_obs=True, norm_reward=False)
    model = PPO("DVLAPolicy", env, n_steps=8, batch_size=8, policy_kwargs=dict(n_bins=8, normalize_observations=True))
    with pytest.raises(ValueError, match="standardised twice"):
        model.learn(8, callback=InitFromModel(str(tmp_path / "sft.zip")))
    with pytest.raises(ValueError, match="normalize_observations"):
        other = dict(normalize_observations=True, features_extractor_class=ObsStandardizer.__base__)
        PPO("DVLAPolicy", DummyVecEnv([make]), policy_kwargs=other)


class RolloutProbe(BaseCallback):
    """Records, for every rollout, the standardisation in force, every observation the run has seen before it,
    the replay error of the collected rollout and PPO's logged first-minibatch approx_kl of the update before."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[np.ndarray] = []
        self.before: list[np.ndarray] = []  #: all observations seen before each rollout
        self.stats: list[tuple[np.ndarray, np.ndarray]] = []
        self.replay_errors: list[float] = []
        self.approx_kl: list[float] = []

    def _on_rollout_start(self) -> None:
        if not self.seen:
            self.seen.append(self.model.policy.features_extractor.flat_features(self.model._last_obs))
        self.before.append(np.concatenate(self.seen))
        extractor = self.model.policy.features_extractor
        self.stats.append((extractor.mean.numpy().copy(), extractor.std.numpy().copy()))
        if "train/approx_kl" in self.model.logger.name_to_value:
            self.approx_kl.append(self.model.logger.name_to_value["train/approx_kl"])

    def _on_step(self) -> bool:
        self.seen.append(self.model.policy.features_extractor.flat_features(self.locals["new_obs"]))
        return True

    def _on_rollout_end(self) -> None:
        self.replay_errors.append(max_replay_error(self.model))


@pytest.mark.parametrize("dict_obs", [False, True], ids=["box", "dict"])
def test_running_statistics_are_those_of_every_earlier_observation_and_replay_stays_exact(make_target_env, dict_obs):
    env = make_target_env(n_envs=2, dict_obs=dict_obs, horizon=4, n_bins=16)
    kwargs = dict(n_bins=16, normalize_observations=True, features_extractor_kwargs=dict(min_std=0.01))
    model = PPO("DVLAPolicy", env, n_steps=16, batch_size=32, n_epochs=1, seed=0, policy_kwargs=kwargs)
    probe = RolloutProbe()
    model.learn(4 * 32, callback=[RunningObsStatistics(), probe])
    assert len(probe.stats) == 4 and len(probe.approx_kl) == 3
    for (mean, std), before in zip(probe.stats, probe.before, strict=True):
        expected = before.std(0, ddof=1)
        expected = np.where(expected < 1e-6, 1.0, np.maximum(expected, 0.01))
        np.testing.assert_allclose(mean, before.mean(0), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(std, expected, rtol=1e-5, atol=1e-6)
    assert len(probe.before[0]) == 2 and len(probe.before[-1]) == 2 + 3 * 32  # the initial observations, then more
    assert not np.allclose(probe.stats[0][1], probe.stats[-1][1])  # the estimate moved between rollouts
    assert max(probe.replay_errors) < 1e-5  # each rollout replays under the statistics it was sampled with
    assert max(abs(k) for k in [*probe.approx_kl, model.logger.name_to_value["train/approx_kl"]]) < 1e-9


def test_running_statistics_refuse_a_policy_without_standardiser_or_with_fitted_statistics(make_target_env, tmp_path):
    env = make_target_env(n_envs=2, horizon=4, n_bins=8)
    plain = PPO("DVLAPolicy", env, n_steps=8, batch_size=16, policy_kwargs=dict(n_bins=8))
    with pytest.raises(ValueError, match="normalize_observations=True"):
        plain.learn(16, callback=RunningObsStatistics())
    kwargs = dict(n_bins=8, normalize_observations=True)
    sft = PPO("DVLAPolicy", env, n_steps=8, batch_size=16, policy_kwargs=kwargs)
    sft.policy.features_extractor.fit(np.random.default_rng(0).normal(size=(8, env.observation_space.shape[0])))
    sft.save(tmp_path / "sft.zip")
    model = PPO("DVLAPolicy", env, n_steps=8, batch_size=16, policy_kwargs=kwargs)
    with pytest.raises(ValueError, match="already fitted"):
        model.learn(16, callback=[InitFromModel(str(tmp_path / "sft.zip")), RunningObsStatistics()])
    normalized = VecNormalize(make_target_env(n_envs=2, horizon=4, n_bins=8), norm_obs=True, norm_reward=False)
    model = PPO("DVLAPolicy", normalized, n_steps=8, batch_size=16, policy_kwargs=kwargs)
    with pytest.raises(ValueError, match="standardised twice"):
        model.learn(16, callback=RunningObsStatistics())
