"""``sb3-dvla train``: rl-zoo3's own trainer with the sb3_dvla defaults filled in.

It builds one ``python -m rl_zoo3.train`` command line, prints it, and runs rl-zoo3 in this process, so a
``sb3-dvla train`` run and the printed zoo command are the same run (same parser, same ExperimentManager, same
seeding). What it adds to the arguments it is given:

- ``--algo ppo --conf-file CONFIG --gym-packages sb3_dvla`` (unless given);
- ``--sft Z.zip``: appends ``sb3_dvla.InitFromModel: {path: Z.zip}`` to the YAML entry's ``callback`` list, so
  the YAML's hyperparameters, optimizer, ``K`` and log-prob mode train the SFT weights (rl-zoo's ``-i`` would
  keep the zip's own policy kwargs instead);
- ``--policy-kwargs "dict(...)"``: merged over the entry's ``policy_kwargs`` (e.g. another ``denoising_steps`` or
  ``log_prob_mode``).

Both become one ``-params`` override, merged with any ``-params`` passed through.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

PARAMS_FLAGS = ("-params", "--hyperparams")


def zoo_entry(config: str | Path, env_id: str) -> dict[str, Any]:
    """The hyperparameters of ``env_id`` in an rl-zoo YAML file (anchors and ``<<`` merges resolved).

    :raises KeyError: naming the ids the file has.
    """
    entries = yaml.safe_load(Path(config).read_text())
    if env_id not in entries:
        known = ", ".join(k for k in entries if k != "default")
        raise KeyError(f"{env_id!r} has no entry in {config}; it has: {known}")
    return dict(entries[env_id])


def _split_params(args: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """Take ``-params k:v ...`` out of ``args``: the other arguments and the ``{k: "v"}`` overrides (unevaluated)."""
    rest: list[str] = []
    params: dict[str, str] = {}
    taking = False
    for arg in args:
        if arg in PARAMS_FLAGS:
            taking = True
        elif taking and ":" in arg and not arg.startswith("--"):
            key, _, value = arg.partition(":")
            params[key] = value
        else:
            taking = False
            rest.append(arg)
    return rest, params


def _has(args: Sequence[str], *flags: str) -> bool:
    return any(a in flags or a.split("=")[0] in flags for a in args)


def zoo_train_argv(
    config: str | Path,
    env_id: str,
    zoo_args: Sequence[str] = (),
    sft: str | None = None,
    policy_kwargs: str | None = None,
) -> list[str]:
    """The ``rl_zoo3.train`` arguments of one ``sb3-dvla train`` call.

    :param config: the rl-zoo YAML (``zoo_configs/ppo.yml``).
    :param env_id: the entry / env id to train.
    :param zoo_args: further rl-zoo arguments, passed through (``-n``, ``--seed``, ``-f``, ``--save-freq``, ...).
    :param sft: a model zip whose policy weights start the run.
    :param policy_kwargs: a ``dict(...)`` string merged over the entry's ``policy_kwargs``.
    :raises ValueError: if ``policy_kwargs`` is given both ways.
    """
    rest, params = _split_params(zoo_args)
    entry = zoo_entry(config, env_id)
    if policy_kwargs is not None:
        if "policy_kwargs" in params:
            raise ValueError("give policy_kwargs either as --policy-kwargs or inside -params, not both")
        base = entry.get("policy_kwargs") or "dict()"
        params["policy_kwargs"] = repr(f"{{**{base}, **{policy_kwargs}}}")
    if sft is not None:
        if not Path(sft).is_file():
            raise FileNotFoundError(f"no SFT model at {sft}: make one with `sb3-dvla sft --data ... --out {sft}`")
        # the callbacks this run would have: a -params override (evaluated as rl-zoo's StoreDict does), else the YAML's
        callbacks = eval(params["callback"]) if "callback" in params else (entry.get("callback") or [])
        callbacks = [callbacks] if isinstance(callbacks, str | dict) else list(callbacks)
        params["callback"] = repr([*callbacks, {"sb3_dvla.InitFromModel": {"path": str(sft)}}])
    argv = []
    if not _has(rest, "--algo"):
        argv += ["--algo", "ppo"]
    argv += ["--env", env_id, "--conf-file", str(config)]
    if not _has(rest, "--gym-packages"):
        argv += ["--gym-packages", "sb3_dvla"]
    argv += rest
    if params:
        argv += ["-params", *(f"{k}:{v}" for k, v in params.items())]
    return argv


def run_zoo_train(argv: Sequence[str]) -> None:
    """Run ``python -m rl_zoo3.train *argv`` in this process (prints the command first)."""
    print("rl-zoo command:", shlex.join(["python", "-m", "rl_zoo3.train", *argv]), flush=True)
    run_zoo_module("rl_zoo3.train", argv)


def run_zoo_module(module: str, argv: Sequence[str]) -> None:
    """Run ``python -m <module> *argv`` in this process, with sb3_dvla imported first (rl-zoo scripts without
    ``--gym-packages``, such as ``rl_zoo3.record_video``, look the sb3_dvla/... ids up before importing anything)."""
    import runpy

    import sb3_dvla  # noqa: F401  (registers the sb3_dvla/... ids and "DVLAPolicy")

    saved = sys.argv
    sys.argv = [module, *argv]
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    finally:
        sys.argv = saved
