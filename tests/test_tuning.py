"""rl-zoo's Optuna search with the DVLA sampler (:mod:`sb3_dvla.tuning`).

The sampler's wiring is checked here; the shared studies (two workers, a killed worker) on a journal file and on a
PostgreSQL server run in ``tests/optuna_cases.py``, in a private network namespace as every test with a server
(DESIGN.md §7).
"""

from __future__ import annotations

import optuna
import pytest
from test_ray import run_cases

from sb3_dvla.tuning import GROUP_SIZES, sample_dvla_params, without_groups
from sb3_dvla.zoo import zoo_train_argv


def test_sampler_space_and_group_size_only_with_groups():
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    grouped = sample_dvla_params(study.ask(), grouped=True)
    plain = sample_dvla_params(study.ask(), grouped=False)
    assert grouped["group_size"] in GROUP_SIZES and plain["group_size"] is None
    assert set(grouped["model"]) == {"learning_rate", "clip_range"}
    assert set(grouped["policy_kwargs"]) == {"denoising_steps", "temperature"}


def test_eval_and_setup_envs_of_a_search_drop_only_the_groups():
    """A trial's eval env (and rl-zoo's one-env set-up env) get the YAML's vec_env_wrapper without VariationGroups."""
    from rl_zoo3.utils import get_wrapper_class
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack
    from test_groups import scripted_env

    from sb3_dvla import VariationGroups

    groups = {"sb3_dvla.VariationGroups": {"group_size": 2}}
    both = get_wrapper_class({"w": [groups, {"stable_baselines3.common.vec_env.VecFrameStack": {"n_stack": 2}}]}, "w")
    venv = DummyVecEnv([scripted_env] * 2)
    assert isinstance(both(venv), VecFrameStack) and isinstance(both(venv).venv, VariationGroups)
    kept = without_groups(both)
    assert kept is not None
    one = DummyVecEnv([scripted_env])
    assert isinstance(kept(one), VecFrameStack) and kept(one).venv is one  # groups of 2 would refuse one env
    assert without_groups(get_wrapper_class({"w": [groups]}, "w")) is None and without_groups(None) is None
    with pytest.raises(TypeError, match="cannot read the wrappers"):
        without_groups(lambda env: env)


def test_optimize_adds_the_hook_and_refuses_a_checkpoint(tmp_path):
    argv = zoo_train_argv(None, "sb3_dvla/MetaWorld-reach-v3", ["-optimize", "--n-trials", "2"])
    assert argv[argv.index("--gym-packages") + 1 : argv.index("--gym-packages") + 3] == [
        "sb3_dvla",
        "sb3_dvla.zoo_optimize",
    ]
    with pytest.raises(ValueError, match="drop --checkpoint"):
        zoo_train_argv(None, "sb3_dvla/MetaWorld-reach-v3", ["-optimize"], checkpoint=str(tmp_path))


def test_shared_studies_on_a_journal_file_and_postgres():
    run_cases("optuna_cases.py", needs=("optuna",))
