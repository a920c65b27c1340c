"""The ``sonographer`` console command.

Each module in this package that defines ``register(subparsers)`` adds its own sub-command(s); a module
that defines ``register_bench(bench_subparsers)`` adds a ``sonographer bench <name>`` benchmark.  A
sub-command stores its handler with ``parser.set_defaults(func=handler)``; the handler takes the
parsed ``argparse.Namespace`` and returns an exit code (0 on success).

Heavy imports (pydrake, torch) belong inside handlers so that ``sonographer --help`` stays fast.
Errors a user can fix are raised as :class:`sonographer.errors.SonographerError` and printed as one
line with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import Sequence

from sonographer import __version__
from sonographer.cli._args import one_line_errors
from sonographer.errors import SonographerError


def _command_modules():
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        yield importlib.import_module(f"{__name__}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    """Returns the argument parser with every registered sub-command."""
    parser = argparse.ArgumentParser(
        prog="sonographer",
        description="Intelligent robotic sonographer: simulate, learn the reward, find the standard plane.",
    )
    parser.add_argument("--version", action="version", version=f"sonographer {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    bench = subparsers.add_parser("bench", help="benchmarks that print and save measured figures")
    bench_subparsers = bench.add_subparsers(dest="bench", metavar="BENCH")
    bench.set_defaults(func=lambda args: _print_help(bench))
    for module in _command_modules():
        if hasattr(module, "register"):
            module.register(subparsers)
        if hasattr(module, "register_bench"):
            module.register_bench(bench_subparsers)
    _one_line_errors_everywhere(parser)
    return parser


def _one_line_errors_everywhere(parser: argparse.ArgumentParser) -> None:
    """Every parser of the command tree reports a usage error as one line with exit code 2."""
    one_line_errors(parser)
    for action in parser._actions:  # argparse keeps sub-parsers only here
        if isinstance(action, argparse._SubParsersAction):
            for sub in set(action.choices.values()):
                _one_line_errors_everywhere(sub)


def _print_help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console command; returns the process exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, --version, or a usage error already printed as one line
        return int(stop.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except SonographerError as error:
        print(f"sonographer: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sonographer: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (e.g. `sonographer ... | head -1`): files are already written
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's final flush does not fail again
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
