"""`tribo tune`: the paper's tuning of a rig, printed as JSON (SI units)."""

from __future__ import annotations

import argparse
import json
import sys

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.server.cli.arguments import add_tuning_args
from tribo.server.cli.input import EXIT_FAILED
from tribo.server.cli.rig import model_file, rig_file


def cmd_tune(args: argparse.Namespace) -> int:
    """Print the tuning; exit 1 when the chosen method gives no stable loop on the rig."""
    # lazy: the tuning's numerics (numpy) only when tribo tune runs
    from tribo.controller.tuning import TuningInfeasibleError, stable_tuning

    rig = rig_file(args.rig)
    model = model_file(args.model, rig)
    if model is None:
        model = RigModel.build(rig)
    try:
        tuning = stable_tuning(model, ControllerConfig(tuning=args.tuning))
    except TuningInfeasibleError as exc:
        print(f"tribo: no {args.tuning} tuning for this rig: {exc}".replace("\n", " "),
              file=sys.stderr)
        return EXIT_FAILED
    print(json.dumps(tuning.as_dict(), indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add `tribo tune` to the command line's subcommands."""
    t = sub.add_parser("tune", help="print the controller tuning as JSON (SI units)",
                       description="Compute the paper's tuning (eqs. 4-16) for a rig and print "
                       "omega0_rad_s, t_sigma_s, t_e_omega_s, k_rv, t_rv_s, k_e_omega, k_rf, "
                       "t_ef_s, k_rd, t_rd_s, from the rig's nominal model or, with --model, "
                       "from an identified one. Exit 1 with a reason when this tuning method "
                       "gives no stable loop, 2 for an invalid rig or model file (a rig the "
                       "default tuning cannot run is invalid).")
    add_tuning_args(t)
    t.set_defaults(func=cmd_tune)
