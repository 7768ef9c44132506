"""``sb3-dvla`` command line."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence


def _add_dataclass_args(parser: argparse.ArgumentParser, cls: type) -> None:
    for field in dataclasses.fields(cls):
        flag = "--" + field.name.replace("_", "-")
        if field.type in (bool, "bool"):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=field.default)
        else:
            kind = {"int": int, "str": str, "float": float}.get(str(field.type), str)
            parser.add_argument(flag, type=kind, default=field.default)


def _parse_seeds(text: str) -> list[int]:
    """``"0-99"`` or ``"3,5,8"`` (or a mix, ``"0-9,20"``)."""
    seeds: list[int] = []
    for part in text.split(","):
        first, _, last = part.partition("-")
        seeds.extend(range(int(first), int(last) + 1) if last else [int(first)])
    if not seeds:
        raise argparse.ArgumentTypeError("no seeds given")
    return seeds


def _collect(args: argparse.Namespace) -> None:
    from sb3_dvla.data.collect import collect_demos

    result = collect_demos(
        args.env,
        args.episodes,
        seeds=args.seeds,
        root=args.out,
        dataset_id=args.dataset_id,
        append=args.append,
        env_kwargs=dict(reward=args.reward, seed_pool=args.seed_pool),
        progress_bar=not args.no_progress_bar,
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


def main(argv: Sequence[str] | None = None) -> int:
    from sb3_dvla.quickstart import QuickstartArgs

    parser = argparse.ArgumentParser(prog="sb3-dvla", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    quick = sub.add_parser("quickstart", help="train PPO('DVLAPolicy') on the embedded TargetChunk task")
    _add_dataclass_args(quick, QuickstartArgs)
    collect = sub.add_parser("collect", help="scripted-expert demonstrations -> Minari dataset")
    collect.add_argument("--env", required=True, help="a registered sb3_dvla/... id, e.g. sb3_dvla/MetaWorld-reach-v3")
    collect.add_argument("--episodes", type=int, required=True, help="episodes to attempt in this run")
    collect.add_argument("--seeds", type=_parse_seeds, default=None, help="reset seeds: '0-99' or '3,5,8'")
    collect.add_argument("--out", default="datasets", help="Minari datasets root (default: ./datasets)")
    collect.add_argument("--dataset-id", default=None, help="default: sb3_dvla/<env>/expert-v0")
    collect.add_argument("--append", action="store_true", help="extend an existing dataset")
    collect.add_argument("--reward", choices=("sparse", "dense"), default="sparse")
    collect.add_argument("--seed-pool", default="train", help="'train' (default) or 'eval'")
    collect.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args(argv)
    {"collect": _collect, "quickstart": _quickstart}[args.command](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
