"""``sb3-dvla`` command line."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

if TYPE_CHECKING:
    SubParsers = argparse._SubParsersAction[Any]

#: the errors a subcommand expects from bad input: printed as one line (``--debug``: the traceback)
EXPECTED_ERRORS = (ValueError, KeyError, FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)


class OneLineParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line on stderr (the usage stays in ``--help``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def expected(error: BaseException) -> bool:
    """Whether ``error`` comes from bad input: :data:`EXPECTED_ERRORS`, or gymnasium's own (an unknown env id)."""
    return isinstance(error, EXPECTED_ERRORS) or type(error).__module__.startswith("gymnasium.error")


def one_line(error: BaseException) -> str:
    """An exception's message on one line (a ``KeyError``'s without the quotes ``str`` adds)."""
    text = error.args[0] if isinstance(error, KeyError) and error.args else str(error)
    return " ".join(str(text).split()) or type(error).__name__


def _field_docs(cls: type) -> dict[str, str]:
    """The ``#:`` comments of a dataclass's fields (Sphinx attribute docs: on the lines above or at the end of the
    field's line), by field name."""
    import inspect
    import re

    docs: dict[str, str] = {}
    pending: list[str] = []
    for line in inspect.getsource(cls).splitlines():
        text = line.strip()
        if text.startswith("#:"):
            pending.append(text[2:].strip())
            continue
        field = re.match(r"(\w+)\s*:[^=]*=", text)
        if field:
            inline = text.split("#:", 1)[1].strip() if "#:" in text else ""
            docs[field.group(1)] = " ".join([*pending, inline]).strip()
        pending = []
    return docs


def _add_dataclass_args(parser: argparse.ArgumentParser, cls: type, skip: set[str] = frozenset()) -> None:  # type: ignore[assignment]
    """One ``--flag`` per dataclass field, its ``#:`` comment as the help text."""
    docs = _field_docs(cls)
    for field in dataclasses.fields(cls):
        if field.name in skip:
            continue
        flag = "--" + field.name.replace("_", "-")
        text = docs.get(field.name, "").replace("``", "").replace("%", "%%")
        help_text = f"{text} (default: %(default)s)" if text else "(default: %(default)s)"
        if field.type in (bool, "bool"):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=field.default, help=text or None)
        else:
            kinds = {"int": int, "int | None": int, "str": str, "float": float, "float | None": float}
            kind = kinds.get(str(field.type), str)
            parser.add_argument(flag, type=kind, default=field.default, help=help_text)


def _positive_int(text: str) -> int:
    """An integer >= 1 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {value}")
    return value


def _parse_seeds(text: str) -> list[int]:
    """``"0-99"`` or ``"3,5,8"`` (or a mix, ``"0-9,20"``)."""
    seeds: list[int] = []
    for part in text.split(","):
        first, _, last = part.partition("-")
        try:
            seeds.extend(range(int(first), int(last) + 1) if last else [int(first)])
        except ValueError:
            raise argparse.ArgumentTypeError(f"seeds are '0-99' or '3,5,8', got {text!r}") from None
    if not seeds:
        raise argparse.ArgumentTypeError("no seeds given")
    return seeds


def _collect(args: argparse.Namespace) -> None:
    from sb3_dvla.data.collect import collect_demos

    result = collect_demos(
        args.env,
        args.episodes,
        seeds=args.seeds,
        root=args.root,
        dataset_id=args.dataset_id,
        append=args.append,
        # only what was asked for: envs outside the suites (TargetChunk) take neither option
        env_kwargs={k: v for k, v in dict(reward=args.reward, seed_pool=args.seed_pool).items() if v is not None},
        progress_bar=not args.no_progress_bar,
        action_noise=args.action_noise,
    )
    print(
        f"{result.dataset_id}: kept {result.kept}/{result.attempted} episodes ({result.kept_rate:.1%}), "
        f"{result.total_steps} steps -> {result.path}"
    )


def _quickstart(args: argparse.Namespace) -> None:
    from sb3_dvla.quickstart import QuickstartArgs, run_quickstart

    fields = {f.name for f in dataclasses.fields(QuickstartArgs)}
    result = run_quickstart(QuickstartArgs(**{k: v for k, v in vars(args).items() if k in fields}))
    print(
        f"TargetChunk ({result['tokens']} tokens, K={result['args']['denoising_steps']}): success "
        f"{result['success_untrained']:.2f} untrained -> {result['success_greedy']:.2f} greedy / "
        f"{result['success_sampled']:.2f} sampled after {result['args']['timesteps']} decisions "
        f"({result['train_seconds']} s); saved to {result['args']['out']}/"
    )


def _parse_ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected whole numbers separated by commas (1,2,4), got {text!r}") from None


def _parse_dict(text: str) -> dict:
    """A ``dict(...)`` string (the form of rl-zoo's ``policy_kwargs``) as a dict of Python literals."""
    try:
        return eval(_dict_text(text), {"dict": dict, "__builtins__": {}})
    except argparse.ArgumentTypeError:
        raise
    except Exception as error:  # a name this parser cannot resolve, a bad call
        raise argparse.ArgumentTypeError(f"{text!r} does not evaluate ({one_line(error)}): write literal values, "
                                         "e.g. \"dict(n_bins=64, embed_dim=128)\"") from None  # fmt: skip


def _dict_text(text: str) -> str:
    """A ``dict(...)`` string, checked for syntax only (rl-zoo resolves its names, e.g. ``nn.ReLU``)."""
    from sb3_dvla.zoo import check_dict_text

    try:
        check_dict_text(text, "")
    except ValueError as error:
        raise argparse.ArgumentTypeError(one_line(error).strip()) from None
    return text


def _sft(args: argparse.Namespace) -> None:
    from sb3_dvla.sft import SFTConfig, train_sft

    fields = {f.name for f in dataclasses.fields(SFTConfig)}
    config = SFTConfig(**{k: v for k, v in vars(args).items() if k in fields})
    result = train_sft(
        args.data.split(","),
        args.out,
        root=args.root,
        config=config,
        init=args.init,
        tensorboard_log=args.tensorboard_log,
    )
    kept = result.kept
    print(
        f"SFT {result.env_id} on {len(result.datasets)} dataset(s), {result.n_train} train / {result.n_val} val "
        f"samples, epoch {result.best_epoch} of {len(result.history)} kept: loss {kept['train_loss']:.3f}, "
        f"val accuracy {kept.get('val_accuracy', float('nan')):.3f}, {kept['samples_per_second']:.0f} samples/s "
        f"-> {result.model_path}"
    )


def _bc(args: argparse.Namespace) -> None:
    from sb3_dvla.bc import BCConfig, train_bc
    from sb3_dvla.evaluation import evaluate_units, task_units, write_results
    from sb3_dvla.sft import dataset_env

    fields = {f.name for f in dataclasses.fields(BCConfig)}
    config = BCConfig(**{k: v for k, v in vars(args).items() if k in fields and k != "hidden"}, hidden=args.hidden)
    datasets = args.data.split(",")
    agent = train_bc(datasets, args.out, root=args.root, config=config)
    print(f"continuous BC anchor on {len(datasets)} dataset(s) -> {args.out}")
    if args.eval_episodes:
        env_id = dataset_env(datasets[0], args.root)[0]
        rows = evaluate_units(lambda _k: agent, task_units([env_id]), [0], args.eval_episodes,
                              modes=["deterministic"], n_envs=10, seed=0, chunk_size=config.chunk_size)  # fmt: skip
        for row in rows:
            print(f"{row.task}: success {row.success_rate:.2f} [{row.ci_low:.2f}, {row.ci_high:.2f}] ({row.episodes})")
        if args.eval_out:
            write_results(rows, args.eval_out, title=f"continuous BC anchor {args.out}")


def _eval(args: argparse.Namespace) -> None:
    from dataclasses import asdict

    from stable_baselines3 import PPO

    from sb3_dvla.evaluation import evaluate_model, write_results
    from sb3_dvla.protocol import TestLedger
    from sb3_dvla.select_k import DEFAULT_TOLERANCE, write_mapping

    if args.pool == "test" and args.ledger is None:
        raise ValueError("--pool test needs --ledger FILE, the record of models evaluated on the test pool (each "
                         "model is evaluated there once)")  # fmt: skip
    model = PPO.load(existing_zip(args.model))
    rows = evaluate_model(
        model,
        args.env.split(","),
        args.denoising_steps,
        args.episodes,
        modes=args.modes.split(","),
        n_envs=args.n_envs,
        seed=args.seed,
        pool=args.pool,
        ledger=TestLedger(args.ledger) if args.ledger else None,
        name=str(args.model),
        env_kwargs=args.env_kwargs,
    )
    files = write_results(rows, args.out, title=Path(args.model).stem)
    for r in rows:
        print(
            f"{r.task:<40} K={r.denoising_steps} {r.mode:<13} {r.success_rate:.2f} "
            f"[{r.ci_low:.2f}, {r.ci_high:.2f}] ({r.successes}/{r.episodes})"
        )
    if len(args.denoising_steps) > 1 and "deterministic" in args.modes and args.pool != "test":
        tolerance = DEFAULT_TOLERANCE if args.tolerance is None else args.tolerance
        try:
            mapping = write_mapping(
                [asdict(r) for r in rows], Path(args.out) / "hybrid_steps.json", tolerance=tolerance
            )
            print(f"hybrid K (tolerance {tolerance}): {mapping['by_task']}\npolicy_kwargs: {mapping['policy_kwargs']}")
        except ValueError as error:  # several single-task ids: no per-task id to key on
            print(f"no hybrid mapping written: {error}")
    print("wrote", ", ".join(files.values()))


def existing_zip(path: str) -> Path:
    """``path``, or ``path.zip`` as SB3's ``load`` would try it.

    :raises FileNotFoundError: naming ``path`` as the user gave it.
    """
    for candidate in (Path(path), Path(f"{path}.zip")):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no model zip at {path}: give the file that `sb3-dvla sft --out` or `sb3-dvla train` "
                            "wrote (rl-zoo: logs/ppo/<env>_<n>/<env>.zip)")  # fmt: skip


def _select(args: argparse.Namespace) -> None:
    from sb3_dvla.select_k import DEFAULT_TOLERANCE, write_mapping

    rows = json.loads(Path(args.eval).read_text())["rows"]
    out = Path(args.out) if args.out else Path(args.eval).with_name("hybrid_steps.json")
    tolerance = DEFAULT_TOLERANCE if args.tolerance is None else args.tolerance
    mapping = write_mapping(rows, out, tolerance=tolerance, mode=args.mode)
    print(f"hybrid K (tolerance {tolerance}, {args.mode}): {mapping['by_task']}")
    print(f"policy_kwargs: {mapping['policy_kwargs']}  -> {out}")


def _train(args: argparse.Namespace, zoo_args: Sequence[str]) -> None:
    from sb3_dvla.zoo import run_zoo_train, zoo_train_argv

    argv = zoo_train_argv(
        args.config,
        args.env,
        zoo_args,
        sft=args.sft,
        policy_kwargs=args.policy_kwargs,
        checkpoint=args.checkpoint,
        recipe=args.recipe,
        vec_env=args.vec_env,
        reference=args.reference,
        bc=args.bc,
    )
    run_zoo_train(argv)


def _record_video(args: argparse.Namespace, zoo_args: Sequence[str]) -> None:
    from sb3_dvla.zoo import run_zoo_module

    run_zoo_module("rl_zoo3.record_video", zoo_args)


def _plot(args: argparse.Namespace) -> None:
    from sb3_dvla.curves import plot_learning_curves

    figure = plot_learning_curves(args.runs, args.out, window=args.window, title=args.title)
    print("wrote", figure)


def _quickstart_parser(sub: SubParsers) -> None:
    from sb3_dvla.quickstart import QuickstartArgs

    quick = sub.add_parser("quickstart", help="train PPO('DVLAPolicy') on the embedded TargetChunk task")
    _add_dataclass_args(quick, QuickstartArgs)
    quick.set_defaults(handler=_quickstart)


def _collect_parser(sub: SubParsers) -> None:
    collect = sub.add_parser("collect", help="scripted-expert demonstrations -> Minari dataset")
    collect.add_argument("--env", required=True, help="a registered sb3_dvla/... id, e.g. sb3_dvla/MetaWorld-reach-v3")
    collect.add_argument("--episodes", type=_positive_int, required=True, help="episodes to attempt in this run")
    collect.add_argument("--seeds", type=_parse_seeds, default=None, help="reset seeds: '0-99' or '3,5,8'")
    collect.add_argument("--root", "--out", dest="root", default="datasets", help="Minari datasets root, as sft / bc "
                         "take it (default: ./datasets; --out is the old name)")  # fmt: skip
    collect.add_argument("--dataset-id", default=None, help="default: sb3_dvla/<env>/expert-v0")
    collect.add_argument("--append", action="store_true", help="extend an existing dataset")
    collect.add_argument("--reward", choices=("sparse", "dense"), default=None, help="suite envs: sparse (default)")
    collect.add_argument("--seed-pool", default=None, help="suite envs: 'train' (default) or 'eval'")
    collect.add_argument("--action-noise", type=float, default=0.0, help="DART: std of Gaussian noise on the executed "
                         "action, the stored labels staying the expert's (default 0: none)")  # fmt: skip
    collect.add_argument("--no-progress-bar", action="store_true")
    collect.set_defaults(handler=_collect)


def _sft_parser(sub: SubParsers) -> None:
    from sb3_dvla.sft import SFTConfig

    sft = sub.add_parser("sft", help="masked-diffusion SFT of DVLAPolicy on Minari datasets -> model zip")
    sft.add_argument("--data", required=True, help="dataset id(s), comma separated (multi-task joint training)")
    sft.add_argument("--out", required=True, help="model zip to write")
    sft.add_argument("--root", default="datasets", help="Minari datasets root")
    sft.add_argument("--init", default=None, help="continue from this model zip")
    sft.add_argument("--tensorboard-log", default=None)
    _add_dataclass_args(sft, SFTConfig, skip={"policy_kwargs", "betas", "train_steps"})
    sft.add_argument("--train-steps", type=_parse_ints, default=(1, 2, 4), help="K values the masks cover: 1,2,4")
    sft.add_argument("--policy-kwargs", type=_parse_dict, default={}, help='e.g. "dict(n_bins=64)"')
    sft.set_defaults(handler=_sft)


def _bc_parser(sub: SubParsers) -> None:
    from sb3_dvla.bc import BCConfig

    bc = sub.add_parser("bc", help="the continuous MSE behaviour-cloning anchor on Minari datasets (same chunks)")
    bc.add_argument("--data", required=True, help="dataset id(s), comma separated")
    bc.add_argument("--out", required=True, help="torch file to write (sb3_dvla.bc.load_bc reads it)")
    bc.add_argument("--root", default="datasets", help="Minari datasets root")
    _add_dataclass_args(bc, BCConfig, skip={"hidden"})
    bc.add_argument("--hidden", type=_parse_ints, default=(256, 256), help="MLP widths: 256,256")
    bc.add_argument("--eval-episodes", type=int, default=0, help="then evaluate greedy on the evaluation pool")
    bc.add_argument("--eval-out", default=None, help="folder for the evaluation's eval.json / csv / png")
    bc.set_defaults(handler=_bc)


def _eval_parser(sub: SubParsers) -> None:
    ev = sub.add_parser("eval", help="success per task, K and decoding mode on the evaluation seed pool")
    ev.add_argument("--model", required=True)
    ev.add_argument("--env", required=True, help="env id(s), comma separated; MT10/MT50 ids expand per task")
    ev.add_argument("--denoising-steps", type=_parse_ints, default=(1, 2, 4))
    ev.add_argument("--episodes", type=_positive_int, default=50)
    ev.add_argument("--n-envs", type=_positive_int, default=8)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--modes", default="deterministic,stochastic")
    ev.add_argument(
        "--pool",
        choices=("validation", "test"),
        default="validation",
        help="seed pool of the episodes: "
        "validation (choices such as select-k are made here) or test (reported figures; needs --ledger)",
    )
    ev.add_argument("--ledger", default=None, help="with --pool test: the JSON record of models evaluated on the test "
                    "pool; a second test evaluation of the same weights is refused")  # fmt: skip
    ev.add_argument(
        "--env-kwargs",
        type=_parse_dict,
        default={},
        help="more gym.make kwargs, e.g. "
        '"dict(paraphrase=0)" (a held-out instruction); the observation mode defaults to the model\'s',
    )
    ev.add_argument("--out", default="eval", help="folder for eval.json / eval.csv / eval.png / hybrid_steps.json")
    ev.add_argument("--tolerance", type=float, default=None, help="hybrid K tolerance (default 0.05)")
    ev.set_defaults(handler=_eval)
    select = sub.add_parser("select-k", help="hybrid K per task from an eval.json")
    select.add_argument("--eval", required=True, help="eval.json written by `sb3-dvla eval`")
    select.add_argument("--tolerance", type=float, default=None)
    select.add_argument("--mode", default="deterministic", choices=("deterministic", "stochastic"))
    select.add_argument("--out", default=None, help="where to write the mapping (default: beside eval.json)")
    select.set_defaults(handler=_select)


def _zoo_parsers(sub: SubParsers) -> None:
    """``train`` and ``record-video``: rl-zoo3's own scripts; the arguments this CLI does not know go to rl-zoo."""
    train = sub.add_parser(
        "train",
        help="PPO through rl-zoo3 (python -m rl_zoo3.train) with an SFT start; other arguments go to rl-zoo",
        allow_abbrev=False,
    )
    train.add_argument(
        "--config",
        default=None,
        help="rl-zoo YAML: a path, or the name of a shipped one (ppo.yml, "
        "ppo_gaussian.yml, ppo_gaussian_bc.yml; default: the package's zoo_configs/ppo.yml)",
    )
    train.add_argument("--env", required=True, help="env id with an entry in the YAML")
    train.add_argument("--sft", default=None, help="model zip whose policy weights start the run (sb3-dvla sft)")
    train.add_argument("--policy-kwargs", type=_dict_text, default=None,
                       help='merged over the YAML\'s, e.g. "dict(denoising_steps=1)"')  # fmt: skip
    train.add_argument("--reference", default=None, help="with --sft and entropy_term='reference_kl': the zip whose "
                       "actor is the KL reference (default: the --sft zip's)")  # fmt: skip
    train.add_argument("--bc", default=None, help="a BC anchor (sb3-dvla bc) that starts a SquashedGaussianPolicy run "
                       "(zoo_configs/ppo_gaussian_bc.yml)")  # fmt: skip
    train.add_argument(
        "--recipe",
        default=None,
        help="the YAML's recipe/NAME over the entry: paper, paper-group (the measured choice for long runs from SFT)",
    )
    train.add_argument(
        "--vec-env",
        choices=("dummy", "subproc", "sharded", "envpool", "ray", "ray-envpool"),
        default=None,
        help="sharded: sb3_dvla.ShardedVecEnv, the envs in 2 worker processes (SB3_DVLA_WORKERS); envpool: "
        "Meta-World ids on EnvPool's C++ simulator, batched (sb3_dvla.EnvPoolVecEnv; SB3_DVLA_ENVPOOL_THREADS); "
        "ray / ray-envpool: sb3_dvla.RayVecEnv, the envs in SB3_DVLA_WORKERS Ray actors (DummyVecEnv / EnvPool "
        "shards) on a local Ray or the cluster at SB3_DVLA_RAY_ADDRESS",
    )
    train.add_argument(
        "--checkpoint",
        default=None,
        help="checkpoint folder (sb3_dvla.Resumable): saved after every update; the same command again resumes",
    )
    train.set_defaults(handler=_train, zoo=True)
    video = sub.add_parser(
        "record-video",
        help="rl_zoo3.record_video with the sb3_dvla ids registered (it has no --gym-packages); args go to rl-zoo",
        add_help=False,
    )
    video.set_defaults(handler=_record_video, zoo=True)


def _export(args: argparse.Namespace) -> None:
    from sb3_dvla.export import export_policy

    metadata = export_policy(existing_zip(args.model), args.out, args.format, opset=args.opset)
    print(f"wrote {len(metadata.graphs)} {args.format} graphs (K = {metadata.ks()}, greedy and sampled) and "
          f"dvla_export.json to {args.out}")  # fmt: skip


def _export_parser(sub: SubParsers) -> None:
    export = sub.add_parser("export", help="a DVLAPolicy zip as ONNX or TorchScript graphs: raw observation -> chunk")
    export.add_argument("model", help="the model zip")
    export.add_argument("--format", choices=("onnx", "torchscript"), default="onnx")
    export.add_argument("--out", required=True, help="folder for the graphs and dvla_export.json")
    export.add_argument("--opset", type=_positive_int, default=18, help="ONNX opset")
    export.set_defaults(handler=_export)


def _package(args: argparse.Namespace) -> None:
    from sb3_dvla.export.hub import package_folder, push_folder

    folder = package_folder(existing_zip(args.model), args.env, args.out, args.repo_id, episodes=args.episodes,
                            video_length=args.video_length, onnx=args.onnx)  # fmt: skip
    print(f"wrote the Hub folder {folder}")
    if args.push:
        print("uploaded:", push_folder(folder, args.repo_id))


def _package_parser(sub: SubParsers) -> None:
    package = sub.add_parser("package", help="a Hugging Face Hub model folder (zip, config, results, card, video)")
    package.add_argument("model", help="the model zip")
    package.add_argument("--env", required=True, help="the env id it was trained on")
    package.add_argument("--repo-id", required=True, help="user/name on the Hub (the card's usage names it)")
    package.add_argument("--out", required=True, help="the folder to write")
    package.add_argument("--episodes", type=_positive_int, default=10, help="evaluation episodes (validation pool)")
    package.add_argument("--video-length", type=int, default=200, help="replay video chunk steps (0: none)")
    package.add_argument("--onnx", action="store_true", help="also write the ONNX export into onnx/")
    package.add_argument("--push", action="store_true", help="upload the folder (needs the network and a token)")
    package.set_defaults(handler=_package)


def _plot_parser(sub: SubParsers) -> None:
    plot = sub.add_parser("plot", help="success vs simulator steps, mean +- std over seeds, from monitor files")
    plot.add_argument(
        "runs", nargs="+", help="run folders with *.monitor.csv, or LABEL=GLOB[,GLOB] to average seeds in one curve"
    )
    plot.add_argument("--out", required=True, help="image to write (.png/.svg/.pdf); the points go beside as .json")
    plot.add_argument("--window", type=int, default=50, help="episodes in the rolling success average")
    plot.add_argument("--title", default=None)
    plot.set_defaults(handler=_plot)


def build_parser() -> argparse.ArgumentParser:
    """``sb3-dvla`` and its subcommands; each sets ``handler`` (and ``zoo=True`` when rl-zoo takes the rest)."""
    parser = OneLineParser(prog="sb3-dvla", description=__doc__)
    # for --help only: main() takes --debug out of argv first, so it may also follow the subcommand
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error (any subcommand)")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_quickstart_parser, _collect_parser, _sft_parser, _bc_parser, _eval_parser, _zoo_parsers,
                _plot_parser, _export_parser, _package_parser):  # fmt: skip
        add(sub)
    parser.set_defaults(zoo=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one subcommand. An error it expects from bad input (:data:`EXPECTED_ERRORS`) is one line on stderr
    and exit status 1; ``--debug`` (before or after the subcommand) raises it with its traceback instead."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if not args.zoo and extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        if args.zoo:  # the unknown arguments go to rl-zoo
            args.handler(args, extra)
        else:
            args.handler(args)
    except Exception as error:
        if debug or not expected(error):
            raise
        print(f"sb3-dvla {args.command}: error: {one_line(error)} (--debug shows the traceback)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
