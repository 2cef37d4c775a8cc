"""The options several commands share, and their argparse types: one wording of each in
every command's --help, one check of each (exit 2 naming the form)."""

from __future__ import annotations

import argparse

from tribo.controller.recipe import MAX_SEED
from tribo.server.control.pace import PACE_NAMES, parse_pace

RIG_HELP = ("rig overrides (default: reference rig); its interlocks section sets the trip "
            "limits, its faults list makes the simulated rig fail (docs/safety.md)")
MODEL_HELP = ("tune from this model.json (`tribo identify`) instead of the rig's nominal "
              "model; the plant stays what --rig says (exit 2 when the model was measured "
              "with the suspension otherwise fitted)")
IO_HELP = ("rig I/O: sim (default: the simulated rig in process) or udp://HOST:PORT, the rig "
           "behind a UDP bridge (docs/udp-protocol.md), e.g. `tribo plant`; add "
           "?max_missed=N to fail a run after N missing replies in a row (default 25 "
           "periods, 50 ms at 2 ms).")


def io_url(text: str) -> str:
    """`--io`: "sim" or a bridge's udp:// URL, checked here (exit 2 naming the form)."""
    # lazy: the bridge (numpy, the engine's kernels) is loaded by the commands running a rig
    from tribo.server.bridge.address import parse_io

    try:
        parse_io(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def pace(text: str) -> str | float:
    """`--pace`: realtime, fast or a speed-up factor."""
    try:
        parse_pace(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text if text in PACE_NAMES else float(text)


def seed(text: str) -> int:
    """`--seed`: the simulated rig's noise seed, 0 to MAX_SEED."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed is an integer, got {text!r}") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed is 0 to {MAX_SEED}, got {value}")
    return value


def add_tuning_args(p: argparse.ArgumentParser) -> None:
    """--rig, --tuning and --model: what a tuning is computed from (`tune`, `robustness`)."""
    p.add_argument("--rig", metavar="RIG.json", help=RIG_HELP)
    p.add_argument("--tuning", choices=["damping_optimum", "symmetrical_optimum"],
                   default="damping_optimum", help="vertical speed controller tuning")
    p.add_argument("--model", metavar="MODEL.json", help=MODEL_HELP)
