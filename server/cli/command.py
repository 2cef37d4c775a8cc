"""`tribo`: the console's command line (headless runs, tuning, the console server).

Each subcommand is a module of this package with a `register(sub)` that adds its parser;
here they are put together, in the order --help lists them, and `main` runs the one asked,
turning a refused input into one line per problem on stderr and exit code 2. A command
loads what only it needs (the engine, the store, the server) when it runs: --help and the
refusals stay quick.
"""

from __future__ import annotations

import argparse
import sys

from tribo.server.cli import accounts, plant, report, robustness, run, serve, tune
from tribo.server.cli.input import EXIT_INVALID, InputError


def build_parser() -> argparse.ArgumentParser:
    """The whole command line: every subcommand with its options and help."""
    p = argparse.ArgumentParser(
        prog="tribo",
        description="Pin-on-disk tribometer console: commission a rig and run recipes on "
        "the simulated rig or a rig behind a UDP bridge.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    for command in (tune, run, serve, accounts, plant, robustness, report):
        command.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command of `argv` (None: the process's arguments); its exit code."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:
        for line in exc.lines:
            print(f"tribo: {line}", file=sys.stderr)
        return EXIT_INVALID
