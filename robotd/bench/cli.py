"""robotd-bench: benchmarks that print figures (never timed unit tests).

Each subcommand lives in its own module exposing `register(subparsers)`, which adds its parser
and sets `func` to a callable taking the parsed arguments and returning an exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from robotd import __version__

SUBCOMMANDS = ("optimizer", "timing", "nav", "perception_accuracy", "faults", "ablation", "reaction", "mpa_budget", "fuzz")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="robotd-bench", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"robotd-bench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"robotd.bench.{name}")
        except ImportError as exc:  # matplotlib, tqdm: the 'bench' extra, not on the robot
            missing = exc.name or str(exc)
            stub = sub.add_parser(name, help=f"needs the 'bench' extra ({missing} is missing)")
            stub.set_defaults(func=lambda _a, m=missing, n=name: _needs_extra(n, m))
            continue
        module.register(sub)
    return parser


def _needs_extra(command: str, missing: str) -> int:
    print(f"robotd-bench {command} needs {missing}: pip install 'robotd[bench]'", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
