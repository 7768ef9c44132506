"""``sb3-dvla train``: rl-zoo3's own trainer with the sb3_dvla defaults filled in.

It builds one ``python -m rl_zoo3.train`` command line, prints it, and runs rl-zoo3 in this process, so a
``sb3-dvla train`` run and the printed zoo command are the same run (same parser, same ExperimentManager, same
seeding). What it adds to the arguments it is given:

- ``--algo ppo --conf-file CONFIG --gym-packages sb3_dvla`` (unless given);
- ``--sft Z.zip``: appends ``sb3_dvla.InitFromModel: {path: Z.zip}`` to the YAML entry's ``callback`` list, so
  the YAML's hyperparameters, optimizer, ``K`` and log-prob mode train the SFT weights (rl-zoo's ``-i`` would
  keep the zip's own policy kwargs instead);
- ``--reference R.zip`` (with ``--sft``, for ``entropy_term="reference_kl"``): the KL reference is ``R.zip``'s
  actor (``InitFromModel(path, reference=R.zip)``), e.g. the SFT model while the run starts from a later one;
- ``--bc A.pt``: appends ``sb3_dvla.InitFromBC: {path: A.pt}`` instead, for ``SquashedGaussianPolicy`` (the Gaussian
  baseline started from the continuous BC anchor, ``zoo_configs/ppo_gaussian_bc.yml``);
- ``--recipe NAME``: the YAML's ``recipe/NAME`` overrides (e.g. ``paper``, ``paper-group``) over the entry;
- ``--policy-kwargs "dict(...)"``: merged over the entry's ``policy_kwargs`` (e.g. another ``denoising_steps`` or
  ``log_prob_mode``);
- ``--checkpoint DIR``: wraps the run's callbacks in ``sb3_dvla.Resumable(DIR, [...])``: a checkpoint after every
  update, and the same command run again resumes from it (same ``num_timesteps``, schedule, optimizer, callback
  state; fresh episodes). rl-zoo writes the resumed part into a new log folder (``..._2``).

Both become one ``-params`` override, merged with any ``-params`` passed through.
"""

from __future__ import annotations

import difflib
import shlex
import sys
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

PARAMS_FLAGS = ("-params", "--hyperparams")
#: the rl-zoo YAML files shipped inside the package (``sb3_dvla/zoo_configs/``; the repository's top-level
#: ``zoo_configs/`` points there), found through ``importlib.resources`` in any install
CONFIGS = Path(str(resources.files("sb3_dvla").joinpath("zoo_configs")))
DEFAULT_CONFIG = CONFIGS / "ppo.yml"  #: the DVLAPolicy recipes, ``sb3-dvla train``'s default ``--config``


def config_path(config: str | Path | None) -> Path:
    """The YAML file ``config`` names: ``None`` is :data:`DEFAULT_CONFIG`; a path that exists is itself; a bare
    name (``ppo_gaussian_bc.yml``) or a ``zoo_configs/<name>`` path that does not exist here is the shipped file
    of that name.

    :raises FileNotFoundError: naming the shipped files.
    """
    if config is None:
        return DEFAULT_CONFIG
    path = Path(config)
    if path.is_file():
        return path
    shipped = CONFIGS / path.name
    if shipped.is_file() and (len(path.parts) == 1 or path.parent.name == "zoo_configs"):
        return shipped
    names = ", ".join(sorted(p.name for p in CONFIGS.glob("*.yml")))
    raise FileNotFoundError(f"no rl-zoo YAML at {config}: give an existing file, or one of the shipped ones "
                            f"({names}; the default is ppo.yml)")  # fmt: skip


def ppo_kwargs(env_id: str, config: str | Path = DEFAULT_CONFIG) -> dict[str, Any]:
    """The ``PPO(...)`` constructor arguments of ``env_id``'s YAML entry (``n_steps``, ``learning_rate``, ...): what
    ``PPO("DVLAPolicy", env, **ppo_kwargs(env_id))`` needs to train as rl-zoo would, without the rl-zoo-only keys
    (``n_envs``, ``n_timesteps``, wrappers, callbacks) and without ``policy`` / ``policy_kwargs``.

    :raises FileNotFoundError: if ``config`` names no file (:func:`config_path`).
    """
    import inspect

    from stable_baselines3 import PPO

    config = config_path(config)
    accepted = set(inspect.signature(PPO.__init__).parameters) - {"self", "policy", "env", "policy_kwargs"}
    return {k: v for k, v in zoo_entry(config, env_id).items() if k in accepted}


def zoo_entry(config: str | Path, env_id: str) -> dict[str, Any]:
    """The hyperparameters of ``env_id`` in an rl-zoo YAML file (anchors and ``<<`` merges resolved).

    :raises KeyError: with the closest ids the file has (did you mean ...?).
    """
    entries = yaml.safe_load(config_path(config).read_text())
    if env_id not in entries:
        ids = [k for k in entries if k != "default" and not k.startswith(RECIPE_PREFIX)]
        raise KeyError(f"{env_id!r} has no entry in {config}{did_you_mean(env_id, ids)}")
    return dict(entries[env_id])


def did_you_mean(name: str, choices: Sequence[str], n: int = 3) -> str:
    """``"; did you mean 'a' or 'b'?"`` with the closest of ``choices`` (case-insensitive), or ``""``."""
    lowered = {c.lower(): c for c in choices}
    close = [lowered[c] for c in difflib.get_close_matches(name.lower(), list(lowered), n=n, cutoff=0.6)]
    return f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""


SUITE_BLOCK = ("# BEGIN suite defaults", "# END suite defaults")


def suite_default_block() -> str:
    """The YAML lines that give every registered Meta-World task and Fetch id its suite's entry (``*metaworld``,
    ``*fetch`` anchors), between the :data:`SUITE_BLOCK` markers. ``zoo_configs/ppo.yml`` holds exactly this block
    (a test checks), so any registered id trains from it without an entry written by hand."""
    from sb3_dvla.envs import fetch, metaworld

    lines = [SUITE_BLOCK[0] + " (generated by sb3_dvla.zoo.suite_default_block; do not edit by hand)"]
    lines += [f"sb3_dvla/MetaWorld-{task}: *metaworld" for task in (*metaworld.TASKS, "MT50-v3")]  # MT10: by hand
    lines += [f"sb3_dvla/{task}-v4: *fetch" for task in fetch.TASKS if task != "FetchReach"]  # FetchReach: the anchor
    return "\n".join([*lines, SUITE_BLOCK[1]]) + "\n"


RECIPE_PREFIX = "recipe/"


def recipe_params(config: str | Path, name: str) -> dict[str, str]:
    """The ``recipe/<name>`` overrides of an rl-zoo YAML as rl-zoo ``-params`` values (Python literals as text,
    strings such as ``policy_kwargs`` as they are).

    :raises KeyError: naming the recipes the file has.
    """
    entries = yaml.safe_load(config_path(config).read_text())
    key = RECIPE_PREFIX + name
    if key not in entries:
        known = ", ".join(k.removeprefix(RECIPE_PREFIX) for k in entries if k.startswith(RECIPE_PREFIX))
        raise KeyError(f"{config} has no recipe {name!r}; it has: {known or 'none'}")
    return {k: v if isinstance(v, str) else repr(v) for k, v in entries[key].items()}


def check_env_id(env_id: str) -> None:
    """Raise a ``ValueError`` with the closest registered ids when gymnasium does not know ``env_id``."""
    import gymnasium as gym

    import sb3_dvla  # noqa: F401  (registers the sb3_dvla/... ids)

    if env_id not in gym.registry:
        hint = did_you_mean(env_id, list(gym.registry)) or "; see sb3_dvla.envs for the sb3_dvla/... ids"
        raise ValueError(f"unknown env id {env_id!r}{hint}")


def check_dict_text(text: str, flag: str) -> None:
    """Raise a ``ValueError`` unless ``text`` parses as one ``dict(...)`` call or ``{...}`` literal (the string
    form of rl-zoo's ``policy_kwargs``; its names are only resolved by rl-zoo)."""
    import ast

    try:
        tree = ast.parse(text.strip(), mode="eval").body
    except SyntaxError as error:
        raise ValueError(f"{flag} {text!r} is not valid Python ({error.msg}, column {error.offset}): write it as "
                         "dict(key=value, ...), e.g. \"dict(denoising_steps=1)\"") from None  # fmt: skip
    is_dict_call = isinstance(tree, ast.Call) and isinstance(tree.func, ast.Name) and tree.func.id == "dict"
    if not (is_dict_call or isinstance(tree, ast.Dict)):
        raise ValueError(f"{flag} {text!r} is not a dict: write it as dict(key=value, ...), e.g. "
                         "\"dict(denoising_steps=1)\"")  # fmt: skip


def _split_params(args: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """Take ``-params k:v ...`` out of ``args``: the other arguments and the ``{k: "v"}`` overrides (unevaluated).

    Not rl-zoo's ``StoreDict``: that one evaluates each value, while these must stay the user's strings, to be
    merged with the YAML's and handed back to rl-zoo, which then evaluates them once.
    """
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


def zip_architecture(path: str | Path) -> dict[str, Any]:
    """The architecture kwargs (:data:`sb3_dvla.policy.ARCH_KWARGS`) a model zip was built with (only those it
    set): a run started from the zip (``--sft``) takes them, so its weights fit."""
    from stable_baselines3.common.save_util import load_from_zip_file

    from sb3_dvla.policy import ARCH_KWARGS

    data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
    return {k: v for k, v in ((data or {}).get("policy_kwargs") or {}).items() if k in ARCH_KWARGS}


def zip_view(path: str | Path) -> dict[str, Any]:
    """The observation-mode env kwargs (:data:`sb3_dvla.data.views.VIEW_KEYS`) a model zip was SFT-trained with
    (its ``sft_info``; ``{}`` for a state model)."""
    from stable_baselines3.common.save_util import load_from_zip_file

    from sb3_dvla.data.views import sft_view

    data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
    return sft_view((data or {}).get("sft_info"))


def with_view(rest: Sequence[str], view: dict[str, Any]) -> list[str]:
    """rl-zoo arguments whose ``--env-kwargs`` also hold ``view``'s entries that they do not name (the start zip's
    observation mode, as ``key:repr(value)``; an entry they name stays theirs, and ``InitFromModel`` refuses one
    that differs from the zip's)."""
    args = list(rest)
    if not view:
        return args
    if "--env-kwargs" not in args:
        return [*args, "--env-kwargs", *(f"{k}:{v!r}" for k, v in view.items())]
    start = args.index("--env-kwargs") + 1
    end = next((i for i in range(start, len(args)) if args[i].startswith("-")), len(args))
    named = {a.split(":", 1)[0] for a in args[start:end]}
    added = [f"{k}:{v!r}" for k, v in view.items() if k not in named]
    return [*args[:end], *added, *args[end:]]


def zoo_train_argv(
    config: str | Path | None,
    env_id: str,
    zoo_args: Sequence[str] = (),
    sft: str | None = None,
    policy_kwargs: str | None = None,
    checkpoint: str | None = None,
    recipe: str | None = None,
    vec_env: str | None = None,
    reference: str | None = None,
    bc: str | None = None,
) -> list[str]:
    """The ``rl_zoo3.train`` arguments of one ``sb3-dvla train`` call.

    :param config: the rl-zoo YAML (:func:`config_path`: None is the shipped ``zoo_configs/ppo.yml``).
    :param env_id: the entry / env id to train (a registered gymnasium id).
    :param zoo_args: further rl-zoo arguments, passed through (``-n``, ``--seed``, ``-f``, ``--save-freq``, ...).
    :param sft: a model zip whose policy weights start the run; its architecture kwargs (:func:`zip_architecture`, e.g.
        ``normalize_observations`` of the SFT defaults) are merged over the entry's ``policy_kwargs``, so the
        weights fit, and ``policy_kwargs`` can still override them; its observation mode (:func:`zip_view`: a pixel
        zip's ``obs_mode``, ``instruction``, ``camera``, ``image_size``) joins ``--env-kwargs`` (:func:`with_view`).
    :param policy_kwargs: a ``dict(...)`` string merged over the entry's ``policy_kwargs``.
    :param reference: with ``sft``: the zip whose actor is the KL reference of ``entropy_term="reference_kl"``.
    :param bc: a continuous BC anchor (``sb3-dvla bc``) that starts a ``SquashedGaussianPolicy`` run.
    :param recipe: a ``recipe/<name>`` of the YAML (:func:`recipe_params`) applied over the env's entry; explicit
        ``-params`` override it.
    :param vec_env: ``"sharded"``: rl-zoo builds the envs as ``sb3_dvla.ShardedVecEnv`` (the module
        ``sb3_dvla.envs.zoo_sharded`` joins ``--gym-packages``); ``"envpool"``: as one batched
        ``sb3_dvla.EnvPoolVecEnv`` (``sb3_dvla.envs.zoo_envpool``; Meta-World ids only); ``"ray"`` /
        ``"ray-envpool"``: as ``sb3_dvla.RayVecEnv`` of ``DummyVecEnv`` / EnvPool shards (``sb3_dvla.envs.zoo_ray``,
        ``zoo_ray_envpool``); ``"dummy"`` / ``"subproc"`` go to rl-zoo's ``--vec-env``.
    :param checkpoint: a folder: the run's callbacks are wrapped in ``sb3_dvla.Resumable(checkpoint, ...)``, which
        checkpoints after every update and, when the same command runs again, resumes from the checkpoint.

    With rl-zoo's ``-optimize`` in ``zoo_args`` the search samples DVLA settings (``sb3_dvla.zoo_optimize`` joins
    ``--gym-packages``; :mod:`sb3_dvla.tuning`).
    :raises ValueError: if ``policy_kwargs`` is given both ways or is not a ``dict(...)``, for both ``sft`` and
        ``bc``, or for an env id gymnasium does not know (with the closest registered ids).
    """
    config = config_path(config)
    check_env_id(env_id)
    if policy_kwargs is not None:
        check_dict_text(policy_kwargs, "--policy-kwargs")
    rest, params = _split_params(zoo_args)
    if sft is not None and bc is not None:
        raise ValueError("--sft starts a DVLAPolicy from an SFT zip, --bc a SquashedGaussianPolicy from a BC anchor: "
                         "give one of them")  # fmt: skip
    if reference is not None and sft is None:
        raise ValueError("--reference sets InitFromModel's KL reference: give the start model with --sft as well")
    entry = zoo_entry(config, env_id)
    if recipe is not None:
        params = {**recipe_params(config, recipe), **params}
    arch = zip_architecture(sft) if sft is not None and Path(sft).is_file() else {}
    if policy_kwargs is not None and "policy_kwargs" in params:
        raise ValueError("give policy_kwargs either as --policy-kwargs or inside -params, not both")
    if policy_kwargs is not None or (arch and "policy_kwargs" not in params):  # -params policy_kwargs: as given
        base = entry.get("policy_kwargs") or "dict()"
        merged = f"**{base}" + (f", **{arch!r}" if arch else "") + (f", **{policy_kwargs}" if policy_kwargs else "")
        params["policy_kwargs"] = repr(f"{{{merged}}}")
    if sft is not None or bc is not None or checkpoint is not None:
        # the callbacks this run would have: a -params override (evaluated as rl-zoo's StoreDict does), else the YAML's
        callbacks = eval(params["callback"]) if "callback" in params else (entry.get("callback") or [])
        callbacks = [callbacks] if isinstance(callbacks, str | dict) else list(callbacks)
        if sft is not None:
            if not Path(sft).is_file():
                raise FileNotFoundError(f"no SFT model at {sft}: make one with `sb3-dvla sft --data ... --out {sft}`")
            init = {"path": str(sft), **({"reference": str(reference)} if reference is not None else {})}
            callbacks.append({"sb3_dvla.InitFromModel": init})
        if bc is not None:
            if not Path(bc).is_file():
                raise FileNotFoundError(f"no BC anchor at {bc}: make one with `sb3-dvla bc --data ... --out {bc}`")
            callbacks.append({"sb3_dvla.InitFromBC": {"path": str(bc)}})
        if checkpoint is not None:
            callbacks = [{"sb3_dvla.Resumable": {"path": str(checkpoint), "callbacks": callbacks}}]
        params["callback"] = repr(callbacks)
    argv = []
    if not _has(rest, "--algo"):
        argv += ["--algo", "ppo"]
    argv += ["--env", env_id, "--conf-file", str(config)]
    hook = ZOO_VEC_ENV_MODULES.get(vec_env or "")
    from sb3_dvla.envs import suite_of

    if vec_env in ("envpool", "ray-envpool") and suite_of(env_id)[0] != "metaworld":
        raise ValueError(f"--vec-env {vec_env} runs Meta-World ids only (EnvPool's C++ Meta-World), not {env_id}")
    optimizing = _has(rest, *OPTIMIZE_FLAGS)
    if optimizing and checkpoint is not None:
        raise ValueError("--optimize runs many short trials: drop --checkpoint (a trial is not resumed)")
    hooks = [*([hook] if hook else []), *(["sb3_dvla.zoo_optimize"] if optimizing else [])]
    if not _has(rest, "--gym-packages"):
        argv += ["--gym-packages", "sb3_dvla", *hooks]
    elif hooks:
        raise ValueError(f"{' and '.join(hooks)} must join --gym-packages: give all packages there, or none")
    if vec_env in ("dummy", "subproc"):
        argv += ["--vec-env", vec_env]
    argv += with_view(rest, zip_view(sft)) if sft is not None and Path(sft).is_file() else rest
    if params:
        argv += ["-params", *(f"{k}:{v}" for k, v in params.items())]
    return argv


#: rl-zoo's flag of a hyperparameter search (and the abbreviation argparse accepts); its hook module
#: ``sb3_dvla.zoo_optimize`` joins ``--gym-packages`` (:mod:`sb3_dvla.tuning`)
OPTIMIZE_FLAGS = ("-optimize", "--optimize-hyperparameters", "--optimize")
#: ``--vec-env`` choices that rl-zoo gets as a hook module in ``--gym-packages``
ZOO_VEC_ENV_MODULES = {
    "sharded": "sb3_dvla.envs.zoo_sharded",
    "envpool": "sb3_dvla.envs.zoo_envpool",
    "ray": "sb3_dvla.envs.zoo_ray",
    "ray-envpool": "sb3_dvla.envs.zoo_ray_envpool",
}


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
