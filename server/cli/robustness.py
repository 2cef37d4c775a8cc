"""`tribo robustness`: the force loop's root loci and stability limits of a rig (Figs. 6-7),
optionally checked by simulated force steps; the figures are `robustness_report`'s."""

from __future__ import annotations

import argparse

from tribo.server.cli.arguments import add_tuning_args
from tribo.server.cli.input import EXIT_FAILED, InputError
from tribo.server.cli.rig import model_file, rig_file


def cmd_robustness(args: argparse.Namespace) -> int:
    """Print the analysis; exit 1 when the tuning is refused or the check disagrees."""
    # lazy: the root loci's numerics (numpy, scipy) only when tribo robustness runs
    from tribo.server.cli.robustness_report import run_robustness, write

    rig = rig_file(args.rig)
    lines, ok, text = run_robustness(rig, args.tuning, args.check, args.out,
                                     model_file(args.model, rig))
    if text is not None:
        try:
            write(args.out, text)
        except OSError as exc:
            raise InputError([f"{args.out}: cannot write the analysis: {exc.strerror}"]) from None
    print("\n".join(lines))
    return 0 if ok else EXIT_FAILED


def register(sub: argparse._SubParsersAction) -> None:
    """Add `tribo robustness` to the command line's subcommands."""
    rb = sub.add_parser("robustness", help="the force loop's root loci and limits (Figs. 6-7)",
                        description="Print the stability limits of the full-order force loop "
                        "(16), the DO/SO crossover, Fig. 7's stable range and the warnings for "
                        "the rig file's nominal model, or --model's (docs/robustness.md). --check "
                        "adds a force "
                        "step simulated with the plant's stiffness x 0.5 and x 2 of the model's. "
                        "Exit 1 when the tuning is refused or the check disagrees with the "
                        "loci, 2 for an invalid rig file or an unwritable --out.")
    add_tuning_args(rb)
    rb.add_argument("--check", action="store_true", help="run the time-domain check too")
    rb.add_argument("--out", metavar="FILE", help="also write the whole analysis as JSON")
    rb.set_defaults(func=cmd_robustness)
