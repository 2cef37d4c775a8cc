"""`tribo plant`: the simulated rig served over the UDP bridge protocol, for a console or a
headless run to drive with --io udp://HOST:PORT."""

from __future__ import annotations

import argparse

from tribo.server.cli.arguments import RIG_HELP, seed
from tribo.server.cli.input import InputError
from tribo.server.cli.rig import rig_file


def _listen(text: str) -> tuple[str, int]:
    """HOST:PORT ([HOST]:PORT for IPv6) of `tribo plant --listen`; port 0 takes a free one."""
    host, sep, port = text.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"--listen is HOST:PORT (port 0 to 65535), got {text!r}")
    return host, int(port)


def cmd_plant(args: argparse.Namespace) -> int:
    """Serve the simulated rig until SIGTERM or Ctrl-C."""
    # lazy: the simulated rig (numpy, the engine's kernels) only when tribo plant runs
    from tribo.server.bridge.plant import PlantBridge, bind, run

    rig = rig_file(args.rig)
    host, port = args.listen
    try:
        sock = bind(host, port)
    except OSError as exc:
        raise InputError([f"--listen {host}:{port}: cannot listen there: "
                          f"{exc.strerror or exc}"]) from None
    return run(sock, PlantBridge(rig, args.seed), args.rig or "reference rig")


def register(sub: argparse._SubParsersAction) -> None:
    """Add `tribo plant` to the command line's subcommands."""
    pl = sub.add_parser("plant", help="run the simulated rig behind the UDP bridge protocol",
                        description="Serve the simulated rig over UDP (docs/udp-protocol.md): "
                        "one request, one reply per period; the plant steps once per request "
                        "and never paces itself (the console's loop is the clock). Drive it "
                        "with --io udp://HOST:PORT. Runs until SIGTERM or Ctrl-C; exit 2 for "
                        "an invalid rig file or an address it cannot listen on.")
    pl.add_argument("--listen", type=_listen, default=("127.0.0.1", 9000), metavar="HOST:PORT",
                    help="address to listen on (default 127.0.0.1:9000; port 0: a free one)")
    pl.add_argument("--rig", metavar="RIG.json", help=RIG_HELP)
    pl.add_argument("--seed", type=seed, default=0, help="noise seed, 0 to 2^31-1 (default 0; "
                    "a console may restart the rig with its own)")
    pl.set_defaults(func=cmd_plant)
