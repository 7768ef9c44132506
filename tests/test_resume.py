"""Resumable: N steps straight == N/2, interrupted, then resumed to N (bit-identical weights on CPU)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv
from test_groups import scripted_env

from sb3_dvla import CriticWarmup, DVLAMetrics, GroupAdvantage, Resumable, RunningObsStatistics, VariationGroups
from sb3_dvla.callbacks.resume import read_starts

TOTAL = 160  # 5 updates of 2 envs x 16 decisions


class StopAt(BaseCallback):
    """Interrupt learn() once ``num_timesteps`` reaches ``at`` (as a killed session would, mid-rollout)."""

    def __init__(self, at: int | None) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        return self.at is None or self.num_timesteps < self.at


def train(
    make_env,
    path: Path,
    stop_at: int | None = None,
    env_state: str = "pickle",
    grouped: bool = False,
    running_obs: bool = False,
):
    env = VariationGroups(DummyVecEnv([scripted_env] * 2), group_size=2) if grouped else make_env(n_envs=2)
    model = PPO(
        "DVLAPolicy",
        env,
        n_steps=16,
        batch_size=16,
        n_epochs=2,
        seed=0,
        learning_rate=lambda progress: 1e-3 * progress,  # a schedule: progress must continue, not restart
        normalize_advantage=not grouped,
        policy_kwargs=dict(n_bins=8, normalize_observations=running_obs),
    )
    children = [CriticWarmup(n_updates=2), DVLAMetrics(), *([GroupAdvantage()] if grouped else [])]
    children += [RunningObsStatistics()] if running_obs else []
    resumable = Resumable(path, children, env_state=env_state)
    model.learn(TOTAL, callback=[resumable, StopAt(stop_at)])
    return model, resumable


@pytest.mark.parametrize("case", ["target-chunk", "groups", "running-obs"])
def test_resume_is_bit_identical(make_target_env, tmp_path, case):
    kw = dict(grouped=case == "groups", running_obs=case == "running-obs")
    straight, _ = train(make_target_env, tmp_path / "straight", **kw)
    cut, first = train(make_target_env, tmp_path / "cut", stop_at=80, **kw)
    assert first.resumed_from is None and cut.num_timesteps < TOTAL
    resumed, second = train(make_target_env, tmp_path / "cut", **kw)
    assert second.resumed_from == 64  # the last checkpoint before the cut: after the second update
    assert resumed.num_timesteps == straight.num_timesteps == TOTAL
    a, b = straight.policy.state_dict(), resumed.policy.state_dict()
    assert all(th.equal(a[k], b[k]) for k in a)  # with running-obs: the standardisation's μ, σ too
    if case == "running-obs":  # the statistics really moved during the run
        std = resumed.policy.features_extractor.std
        assert bool(resumed.policy.features_extractor.fitted) and not th.equal(std, th.ones_like(std))
    assert (
        straight.policy.optimizer.state_dict()["state"][0]["step"]
        == resumed.policy.optimizer.state_dict()["state"][0]["step"]
    )
    warmups = [cb for cb in second.callbacks if isinstance(cb, CriticWarmup)]
    assert warmups[0].updates_seen == 5  # counted across the restart, not from zero
    # a fresh model that never saw the checkpoint differs: the comparison above can fail
    other, _ = train(make_target_env, tmp_path / "other", stop_at=None, **kw)
    with th.no_grad():
        next(other.policy.parameters()).add_(1e-3)
    assert not all(th.equal(a[k], other.policy.state_dict()[k]) for k in a)


def test_resume_with_fresh_episodes_continues_the_run(make_target_env, tmp_path):
    train(make_target_env, tmp_path / "run", stop_at=80, env_state="reset")
    resumed, second = train(make_target_env, tmp_path / "run", env_state="reset")
    assert second.resumed_from == 64 and resumed.num_timesteps == TOTAL
    (fresh, started), (saved_at, resumed_at) = read_starts(tmp_path / "run")  # a fresh start, then a resume
    assert fresh == 0.0 and saved_at is not None and started < saved_at < resumed_at
    with pytest.raises(ValueError, match="env_state"):
        train(make_target_env, tmp_path / "run", env_state="pickle")  # a checkpoint of the other kind


def test_resumable_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="every"):
        Resumable(tmp_path, every=0)
    with pytest.raises(ValueError, match="env_state"):
        Resumable(tmp_path, env_state="snapshot")
    with pytest.raises(ValueError, match="ClassName"):
        Resumable(tmp_path, callbacks=["sb3_dvla.CriticWarmup"])
