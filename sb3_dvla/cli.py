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


def main(argv: Sequence[str] | None = None) -> int:
    from sb3_dvla.quickstart import QuickstartArgs, run_quickstart

    parser = argparse.ArgumentParser(prog="sb3-dvla", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    quick = sub.add_parser("quickstart", help="train PPO('DVLAPolicy') on the embedded TargetChunk task")
    _add_dataclass_args(quick, QuickstartArgs)
    args = parser.parse_args(argv)
    if args.command == "quickstart":
        fields = {f.name for f in dataclasses.fields(QuickstartArgs)}
        result = run_quickstart(QuickstartArgs(**{k: v for k, v in vars(args).items() if k in fields}))
        print(
            f"TargetChunk ({result['tokens']} tokens, K={result['args']['denoising_steps']}): success "
            f"{result['success_untrained']:.2f} untrained -> {result['success_greedy']:.2f} greedy / "
            f"{result['success_sampled']:.2f} sampled after {result['args']['timesteps']} decisions "
            f"({result['train_seconds']} s); saved to {result['args']['out']}/"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
