"""`tribo serve`: the console server (the control process, the API, the live stream, the
dashboard) on uvicorn, with the connection limits uvicorn lacks."""

from __future__ import annotations

import argparse
import ipaddress
from pathlib import Path

from tribo.server.api import connection_limits as limits
from tribo.server.cli.accounts import database_url, open_store
from tribo.server.cli.arguments import IO_HELP, RIG_HELP, io_url, pace
from tribo.server.cli.input import InputError
from tribo.server.cli.rig import bridge, rig_file


def cmd_serve(args: argparse.Namespace) -> int:
    """Serve until stopped; exit 2 when an input is refused (nothing is served then)."""
    # lazy: the server's stack (uvicorn, FastAPI, SQLAlchemy) only when tribo serve runs
    import uvicorn

    from tribo.server.api.app import create_app
    from tribo.server.auth.config import AuthConfig, is_loopback, machine_names
    from tribo.server.storage.accounts import Accounts

    rig = rig_file(args.rig)
    ssl = _ssl_files(args.ssl_certfile, args.ssl_keyfile)
    probe = bridge(args.io, rig, None, args.pace)  # the control process connects again
    if probe is not None:
        probe.close()
    url = database_url(args.db, args.data_dir)
    store = open_store(url, args.rig_name)
    accounts = Accounts(store.engine)
    local = is_loopback(args.host)
    if not local and accounts.count_admins() == 0:
        store.close()
        db = (f" --db {args.db}" if args.db is not None
              else f" --data-dir {args.data_dir}" if args.data_dir != "data" else "")
        raise InputError([f"--host {args.host}: no admin account exists, and a console open "
                          "to the network needs one: add it first with `tribo user add NAME "
                          f"--role admin{db}`"])
    auth = AuthConfig(local_mode=local, allowed_hosts=machine_names() | set(args.allowed_host),
                      secure_cookies=ssl is not None)
    app = create_app(store, rig, args.pace, io=args.io, auth=auth,
                     report_workers=args.report_workers,
                     api_concurrency=args.api_concurrency)
    scheme = "https" if ssl else "http"
    print(f"tribo console of rig {store.rig_name} on {scheme}://{args.host}:{args.port}/ (API "
          f"docs at /docs), database {url}"
          + (f", rig I/O {args.io}" if args.io != "sim" else ""))
    if local and not accounts.has_users():
        print("local mode: no account exists, so requests from this machine act as an admin "
              "(add accounts with `tribo user add NAME --role ROLE`; then everyone logs in)")
    # frames are encoded once for every live client: no per-client compression
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning",
                ws_per_message_deflate=False, **_connection_options(args), **(ssl or {}))
    return 0


def _connection_options(args: argparse.Namespace) -> dict:
    """uvicorn's options for forwarded headers and connection limits (`tribo serve`)."""
    trusted = args.forwarded_allow_ips
    return {"proxy_headers": bool(trusted), "forwarded_allow_ips": trusted or [],
            "timeout_keep_alive": args.timeout_keep_alive,
            "h11_max_incomplete_event_size": args.max_header_bytes,
            "http": limits.limited_protocol(header_timeout_s=args.timeout_headers,
                                            max_header_bytes=args.max_header_bytes)}


def _proxies(text: str) -> list[str]:
    """`--forwarded-allow-ips`: comma-separated addresses or networks (or `*`)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    for item in items:
        if item == "*":
            continue
        try:
            ipaddress.ip_network(item, strict=False)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--forwarded-allow-ips is a comma-separated list of IP addresses or "
                f"networks (or *), got {item!r}") from None
    if not items:
        raise argparse.ArgumentTypeError("--forwarded-allow-ips needs at least one address")
    return items


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a duration in seconds, got {text!r}") from None
    if not 0.1 <= value <= 3600:
        raise argparse.ArgumentTypeError(f"a duration is 0.1 to 3600 s, got {text}")
    return value


def _header_bytes(text: str) -> int:
    if not text.isdigit() or not 1024 <= int(text) <= 1024 * 1024:
        raise argparse.ArgumentTypeError(f"--max-header-bytes is 1024 to 1048576, got {text!r}")
    return int(text)


def _ssl_files(certfile: str | None, keyfile: str | None) -> dict[str, str] | None:
    """uvicorn's TLS options, or None; both files or neither, each readable."""
    if certfile is None and keyfile is None:
        return None
    if certfile is None or keyfile is None:
        raise InputError(["--ssl-certfile and --ssl-keyfile go together: give both"])
    for flag, path in (("--ssl-certfile", certfile), ("--ssl-keyfile", keyfile)):
        if not Path(path).is_file():
            raise InputError([f"{flag} {path}: no such file"])
    return {"ssl_certfile": certfile, "ssl_keyfile": keyfile}


def _host_name(text: str) -> str:
    name = text.strip().lower().rstrip(".")
    if not name or len(name) > 253 or any(c in name for c in " /:@[]"):
        raise argparse.ArgumentTypeError(f"--allowed-host is a DNS name (no port), got {text!r}")
    return name


def _count(low: int, high: int):
    """An argparse type: an integer from `low` to `high`."""
    def parse(text: str) -> int:
        if not text.strip().isdigit() or not low <= int(text) <= high:
            raise argparse.ArgumentTypeError(f"an integer from {low} to {high}, got {text!r}")
        return int(text)
    return parse


def register(sub: argparse._SubParsersAction) -> None:
    """Add `tribo serve` to the command line's subcommands."""
    s = sub.add_parser("serve", help="start the console server on the simulated rig",
                       description="Start the console: the control loop in its own process, "
                       "the REST API under /api (docs at /docs), the live stream and the "
                       "dashboard at /. The database is upgraded to the newest migration on "
                       "start. On loopback (the default) with no account defined, requests "
                       "from this machine act as an admin (the local mode); on any other "
                       "address an admin account must exist (`tribo user add`).")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default loopback)")
    s.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    s.add_argument("--db", metavar="URL", help="SQLAlchemy URL (default: SQLite in --data-dir)")
    s.add_argument("--data-dir", default="data", help="folder of the default SQLite database "
                   "(created if missing; default ./data)")
    s.add_argument("--rig", metavar="RIG.json", help=RIG_HELP)
    s.add_argument("--pace", type=pace, default="realtime", metavar="realtime|fast|FACTOR",
                   help="loop pace: real time, as fast as the CPU allows (the live view is "
                   "then decimated), or N times real time (0 < N <= 1000)")
    s.add_argument("--io", type=io_url, default="sim", metavar="sim|udp://HOST:PORT",
                   help=IO_HELP + " Each run restarts a simulated bridge's rig with the run's "
                   "seed; a bridge that is down refuses runs until it answers again.")
    s.add_argument("--rig-name", metavar="NAME", help="the rig this console serves, when "
                   "several share one database (each its own queue, models and audit trail; "
                   "1 to 64 letters, digits, . _ -; default: default)")
    s.add_argument("--allowed-host", action="append", default=[], type=_host_name,
                   metavar="NAME", help="a DNS name the console is reached by (repeatable); "
                   "besides it, the Host header may name this machine (localhost, its host "
                   "name) or any IP address; other names are refused (DNS rebinding)")
    s.add_argument("--ssl-certfile", metavar="FILE", help="serve HTTPS with this certificate "
                   "(PEM; with --ssl-keyfile); or run behind a TLS reverse proxy (README)")
    s.add_argument("--ssl-keyfile", metavar="FILE", help="the certificate's private key (PEM)")
    s.add_argument("--report-workers", type=_count(1, 16), default=2, metavar="N",
                   help="reports and bundles built at once, each in a worker process (1 to "
                   "16, default 2: one per core beside the control loop's); 8 more wait, "
                   "beyond that 429")
    s.add_argument("--api-concurrency", type=_count(1, 64), default=4, metavar="N",
                   help="requests handled at once, the others wait their turn (1 to 64, "
                   "default 4; the emergency stop never waits): fewer keep its turn short "
                   "under a storm of requests")
    s.add_argument("--forwarded-allow-ips", type=_proxies, metavar="IPS", default=None,
                   help="comma-separated addresses or networks of reverse proxies whose "
                   "X-Forwarded-For and X-Forwarded-Proto the console believes (e.g. "
                   "127.0.0.1 for a TLS proxy on this machine). Default: none, the headers "
                   "are ignored and a request comes from its connection's address (else "
                   "anyone could name another source to the login throttle and the audit "
                   "trail)")
    s.add_argument("--timeout-headers", type=_seconds, metavar="S",
                   default=limits.HEADER_TIMEOUT_S, help="seconds a client has to send a "
                   "request's headers, from connecting or from the request's first byte, "
                   "before the connection is closed (default %(default)g: clients send them "
                   "in milliseconds; a connection that does not is holding a socket)")
    s.add_argument("--timeout-keep-alive", type=_seconds, metavar="S",
                   default=limits.KEEP_ALIVE_S, help="seconds an idle connection stays open "
                   "after an answer (default %(default)g, uvicorn's)")
    s.add_argument("--max-header-bytes", type=_header_bytes, metavar="N",
                   default=limits.MAX_HEADER_BYTES, help="a request's headers at most, its "
                   "request line included, else 431 (or 400) and the connection closed "
                   "(default %(default)d, h11's own; the console's largest headers, a "
                   "cookie or token, are under 1 KiB)")
    s.set_defaults(func=cmd_serve)
