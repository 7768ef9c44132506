"""rl-zoo's Optuna search with the DVLA sampler (:mod:`sb3_dvla.tuning`).

The sampler's wiring is checked here; the shared studies (two workers, a killed worker) on a journal file and on a
PostgreSQL server run in ``tests/optuna_cases.py``, in a private network namespace as every test with a server
(DESIGN.md §7).
"""

from __future__ import annotations

import optuna
import pytest
from test_ray import run_cases

from sb3_dvla.tuning import GROUP_SIZES, sample_dvla_params
from sb3_dvla.zoo import zoo_train_argv


def test_sampler_space_and_group_size_only_with_groups():
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    grouped = sample_dvla_params(study.ask(), grouped=True)
    plain = sample_dvla_params(study.ask(), grouped=False)
    assert grouped["group_size"] in GROUP_SIZES and plain["group_size"] is None
    assert set(grouped["model"]) == {"learning_rate", "clip_range"}
    assert set(grouped["policy_kwargs"]) == {"denoising_steps", "temperature"}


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
