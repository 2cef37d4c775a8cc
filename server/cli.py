"""`tribo`: the console's command line (headless runs, tuning, the console server)."""

from __future__ import annotations

import argparse
import contextlib
import gc
import sys
from collections.abc import Iterator
from pathlib import Path

from tribo.controller.config import ControllerConfig
from tribo.controller.recipe import MAX_SEED, Recipe, RecipeError, RigConfigError, validate_recipe
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.server import cli_report
from tribo.server import connection_limits as limits
from tribo.server.cli_accounts import add_account_parsers, database_url, open_store
from tribo.server.cli_input import EXIT_FAILED, EXIT_INVALID, InputError
from tribo.server.control.pace import PACE_NAMES, parse_pace
from tribo.server.run_folder import RUN_FILES, run_files

RIG_HELP = ("rig overrides (default: reference rig); its interlocks section sets the trip "
            "limits, its faults list makes the simulated rig fail (docs/safety.md)")
MODEL_HELP = ("tune from this model.json (`tribo identify`) instead of the rig's nominal "
              "model; the plant stays what --rig says (exit 2 when the model was measured "
              "with the suspension otherwise fitted)")
IO_HELP = ("rig I/O: sim (default: the simulated rig in process) or udp://HOST:PORT, the rig "
           "behind a UDP bridge (docs/udp-protocol.md), e.g. `tribo plant`; add "
           "?max_missed=N to fail a run after N missing replies in a row (default 25 "
           "periods, 50 ms at 2 ms).")


def _read(path: str, what: str) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError([f"{path}: cannot read the {what}: {exc.strerror}"]) from None
    except UnicodeDecodeError:
        raise InputError([f"{path}: the {what} is not UTF-8 text"]) from None


def _refused(path: str, exc: RecipeError | RigConfigError) -> InputError:
    return _error_lines(path, exc.errors)


def _error_lines(path: str, errors: list[dict]) -> InputError:
    """One line per `{loc, msg}` error: the file, the field's path, what is wrong."""
    lines = []
    for error in errors:
        loc = ".".join(str(part) for part in error["loc"])
        lines.append(f"{path}: {loc}: {error['msg']}" if loc else f"{path}: {error['msg']}")
    return InputError(lines)


def _test(path: str | None) -> dict | None:
    """`--test TEST.json`: the run's test section, validated as the API's `test` (None
    without --test)."""
    if path is None:
        return None
    import json

    from pydantic import ValidationError

    from tribo.controller.recipe import loads_strict, readable_errors
    from tribo.server.api.test_metadata import TestMetadata

    text = _read(path, "test file")
    try:
        data = loads_strict(text)
    except json.JSONDecodeError as exc:
        raise InputError([f"{path}: invalid JSON test file: {exc.msg} at line {exc.lineno} "
                          f"column {exc.colno}"]) from None
    except ValueError as exc:  # a duplicate key
        raise InputError([f"{path}: invalid JSON test file: {exc}"]) from None
    try:
        return TestMetadata.model_validate(data).stored()
    except ValidationError as exc:
        raise _error_lines(path, readable_errors(exc.errors(include_url=False),
                                                 TestMetadata)) from None


def _rig(path: str | None) -> RigConfig:
    """The rig file (validated, tuning included), or the reference rig."""
    if path is None:
        return load_rig(None)
    try:
        return load_rig(_read(path, "rig file"))
    except RigConfigError as exc:
        raise _refused(path, exc) from None


def _recipe(path: str, rig: RigConfig, model=None) -> Recipe:
    try:
        return validate_recipe(_read(path, "recipe"), rig, model=model)
    except RecipeError as exc:
        raise _refused(path, exc) from None


def _model(path: str | None, rig: RigConfig):
    """`--model MODEL.json`: the rig model of `rig`'s facts with the measured parameters of
    a `tribo identify` model.json (None without --model: the rig's nominal model)."""
    if path is None:
        return None
    from tribo.controller.model import RigModel
    from tribo.server.commissioning import ModelFileError, read_model

    try:
        return RigModel.build(rig, read_model(path, _read(path, "model file"), rig))
    except ModelFileError as exc:
        raise InputError(exc.lines) from None


def cmd_tune(args: argparse.Namespace) -> int:
    import json

    from tribo.controller.model import RigModel
    from tribo.controller.tuning import TuningInfeasibleError, stable_tuning

    rig = _rig(args.rig)
    model = _model(args.model, rig)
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


def cmd_run(args: argparse.Namespace) -> int:
    from tribo.server.headless import write_run  # the engine is only loaded when a run is asked

    rig = _rig(args.rig)
    model = _model(args.model, rig)
    recipe = _recipe(args.recipe, rig, model)  # everything is checked before --out is touched
    test = _test(args.test)
    stale = run_files(Path(args.out))
    if stale and not args.force:
        raise InputError([f"{args.out}: --out already holds a run ("
                          + ", ".join(p.name for p in stale) + "): give another folder, or "
                          "--force to delete those files first"])
    with _headless(args, rig, "the run") as (out, io, pace):
        for path in stale:  # --force, once every input is accepted
            try:
                path.unlink()
            except OSError as exc:
                raise InputError([f"{path}: --force cannot delete it: {exc.strerror}"]) from None
        summary = write_run(recipe, rig, args.seed, out, model=model, io=io, pace=pace,
                            test=test)
    if io is not None:
        link = summary["io"]
        print(f"bridge {link['address']}: {link['replies']} replies, "
              f"{link['missed_replies']} missed, {link['late_replies']} late")
    status = summary["status"]
    reason = f" ({summary['reason']})" if summary.get("reason") else ""
    print(f"run {status}{reason}: {summary['duration_s']:.3f} s simulated, "
          f"{summary['samples']} samples -> {args.out}")
    tuned = f"{args.model} ({summary['model_source']})" if args.model else "nominal model"
    print(f"tuned from {tuned}: " + ", ".join(f"{k} {v:.6g}"
                                             for k, v in summary["tuning"].items()))
    gc.freeze()  # the process ends here: its last collection need not walk numba and scipy
    return 0 if status == "completed" else EXIT_FAILED


def _io(text: str) -> str:
    """`--io`: "sim" or a bridge's udp:// URL, checked here (exit 2 naming the form)."""
    from tribo.server.bridge.address import parse_io

    try:
        parse_io(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _bridge(io: str, rig: RigConfig, seed: int | None, pace: str | float | None):
    """The rig behind the bridge of `--io` (None for "sim"), connected, its simulated rig
    restarted with `seed` (None: as it is) when it can be; refused (exit 2) when it does
    not answer, does not match the rig file, or is a real rig asked to run off real time."""
    from tribo.server.bridge import BridgeError, connect, parse_io

    address = parse_io(io)
    if address is None:
        return None
    try:
        bridge = connect(address, rig, seed)
    except BridgeError as exc:
        raise InputError([f"--io {io}: {exc}"]) from None
    if not bridge.can_reset and pace is not None and parse_pace(pace) != 1.0:
        bridge.close()
        raise InputError([f"--pace {pace}: the bridge at {address.url} is a real rig (it "
                          "cannot reset): it runs at real time only"])
    return bridge


@contextlib.contextmanager
def _headless(args: argparse.Namespace, rig: RigConfig, what: str) -> Iterator[tuple]:
    """(--out, the bridge of --io or None, the pace) of a headless run (`run`, `identify`):
    --out refused (exit 2) when it is a file, the bridge closed after the block, an OSError
    writing `what` into --out refused (exit 2)."""
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError([f"{out}: --out must be a folder, and this is a file"])
    io = _bridge(args.io, rig, args.seed, args.pace)
    pace = parse_pace(args.pace or ("realtime" if io is not None else "fast"))
    try:
        yield out, io, pace
    except OSError as exc:
        raise InputError([f"{out}: cannot write {what} there: {exc.strerror}"]) from None
    finally:
        if io is not None:
            io.close()


def cmd_identify(args: argparse.Namespace) -> int:
    from tribo.server.commissioning import identify

    rig = _rig(args.rig)
    with _headless(args, rig, "the identification") as (out, io, pace):
        try:
            result = identify(rig, args.seed, out, io=io, pace=pace)
        except RecipeError as exc:  # a rig the commissioning recipe cannot run on
            raise _refused("commissioning recipe", exc) from None
    summary = result.summary
    reason = f" ({summary['reason']})" if summary.get("reason") else ""
    print(f"commissioning {summary['status']}{reason}: {summary['duration_s']:.3f} s "
          f"simulated -> {args.out}")
    m = result.measured
    if m is None:
        why = f" ({result.refusal})" if result.refusal else ""
        print(f"tribo: nothing identified{why}: no model.json written", file=sys.stderr)
        return EXIT_FAILED
    v, d, lc = m.vertical, m.disk, m.load_cell
    print(f"vertical: J {v.inertia_kgm2:.4g} kg m^2, T_m {v.torque_lag_s * 1e3:.3f} ms, "
          f"M_c {v.coulomb_torque_nm:.4g} N m, c {v.effective_stiffness_n_per_m:.4g} N/m "
          f"(suspension {'fitted' if m.suspension.fitted else 'not fitted'})")
    print(f"disk: J {d.inertia_kgm2:.4g} kg m^2, T_m {d.torque_lag_s * 1e3:.3f} ms, "
          f"M_c {d.coulomb_torque_nm:.4g} N m; load cell offsets {lc.normal_offset_n:+.3f} N "
          f"normal, {lc.tangential_offset_n:+.3f} N tangential -> {out / 'model.json'}")
    gc.freeze()  # the process ends here (as cmd_run)
    return 0 if summary["status"] == "completed" else EXIT_FAILED


def _pace(text: str) -> str | float:
    try:
        parse_pace(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text if text in PACE_NAMES else float(text)


def _seed(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed is an integer, got {text!r}") from None
    if not 0 <= seed <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed is 0 to {MAX_SEED}, got {seed}")
    return seed


def _count(low: int, high: int):
    """An argparse type: an integer from `low` to `high`."""
    def parse(text: str) -> int:
        if not text.strip().isdigit() or not low <= int(text) <= high:
            raise argparse.ArgumentTypeError(f"an integer from {low} to {high}, got {text!r}")
        return int(text)
    return parse


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from tribo.server.api.app import create_app
    from tribo.server.auth.config import AuthConfig, is_loopback, machine_names
    from tribo.server.storage.accounts import Accounts

    rig = _rig(args.rig)
    ssl = _ssl_files(args.ssl_certfile, args.ssl_keyfile)
    probe = _bridge(args.io, rig, None, args.pace)  # the control process connects again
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
    from tribo.server.connection_limits import limited_protocol

    trusted = args.forwarded_allow_ips
    return {"proxy_headers": bool(trusted), "forwarded_allow_ips": trusted or [],
            "timeout_keep_alive": args.timeout_keep_alive,
            "h11_max_incomplete_event_size": args.max_header_bytes,
            "http": limited_protocol(header_timeout_s=args.timeout_headers,
                                     max_header_bytes=args.max_header_bytes)}


def _proxies(text: str) -> list[str]:
    """`--forwarded-allow-ips`: comma-separated addresses or networks (or `*`)."""
    import ipaddress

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


def _listen(text: str) -> tuple[str, int]:
    """HOST:PORT ([HOST]:PORT for IPv6) of `tribo plant --listen`; port 0 takes a free one."""
    host, sep, port = text.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"--listen is HOST:PORT (port 0 to 65535), got {text!r}")
    return host, int(port)


def cmd_plant(args: argparse.Namespace) -> int:
    from tribo.server.bridge.plant import PlantBridge, bind, run

    rig = _rig(args.rig)
    host, port = args.listen
    try:
        sock = bind(host, port)
    except OSError as exc:
        raise InputError([f"--listen {host}:{port}: cannot listen there: "
                          f"{exc.strerror or exc}"]) from None
    return run(sock, PlantBridge(rig, args.seed), args.rig or "reference rig")


def _add_plant_parser(sub: argparse._SubParsersAction) -> None:
    pl = sub.add_parser("plant", help="run the simulated rig behind the UDP bridge protocol",
                        description="Serve the simulated rig over UDP (docs/udp-protocol.md): "
                        "one request, one reply per period; the plant steps once per request "
                        "and never paces itself (the console's loop is the clock). Drive it "
                        "with --io udp://HOST:PORT. Runs until SIGTERM or Ctrl-C; exit 2 for "
                        "an invalid rig file or an address it cannot listen on.")
    pl.add_argument("--listen", type=_listen, default=("127.0.0.1", 9000), metavar="HOST:PORT",
                    help="address to listen on (default 127.0.0.1:9000; port 0: a free one)")
    pl.add_argument("--rig", metavar="RIG.json", help=RIG_HELP)
    pl.add_argument("--seed", type=_seed, default=0, help="noise seed, 0 to 2^31-1 (default 0; "
                    "a console may restart the rig with its own)")
    pl.set_defaults(func=cmd_plant)


def cmd_robustness(args: argparse.Namespace) -> int:
    from tribo.server.robustness_report import run_robustness, write

    rig = _rig(args.rig)
    lines, ok, text = run_robustness(rig, args.tuning, args.check, args.out,
                                     _model(args.model, rig))
    if text is not None:
        try:
            write(args.out, text)
        except OSError as exc:
            raise InputError([f"{args.out}: cannot write the analysis: {exc.strerror}"]) from None
    print("\n".join(lines))
    return 0 if ok else EXIT_FAILED


def _add_robustness_parser(sub: argparse._SubParsersAction) -> None:
    rb = sub.add_parser("robustness", help="the force loop's root loci and limits (Figs. 6-7)",
                        description="Print the stability limits of the full-order force loop "
                        "(16), the DO/SO crossover, Fig. 7's stable range and the warnings for "
                        "the rig file's nominal model, or --model's (docs/robustness.md). --check "
                        "adds a force "
                        "step simulated with the plant's stiffness x 0.5 and x 2 of the model's. "
                        "Exit 1 when the tuning is refused or the check disagrees with the "
                        "loci, 2 for an invalid rig file or an unwritable --out.")
    _add_tuning_args(rb)
    rb.add_argument("--check", action="store_true", help="run the time-domain check too")
    rb.add_argument("--out", metavar="FILE", help="also write the whole analysis as JSON")
    rb.set_defaults(func=cmd_robustness)


def _add_tuning_args(p: argparse.ArgumentParser) -> None:
    """--rig, --tuning and --model: what a tuning is computed from."""
    p.add_argument("--rig", metavar="RIG.json", help=RIG_HELP)
    p.add_argument("--tuning", choices=["damping_optimum", "symmetrical_optimum"],
                   default="damping_optimum", help="vertical speed controller tuning")
    p.add_argument("--model", metavar="MODEL.json", help=MODEL_HELP)


def _add_headless_args(p: argparse.ArgumentParser) -> None:
    """--rig, --seed, --out, --io and --pace of a headless run (`run`, `identify`)."""
    p.add_argument("--rig", metavar="RIG.json", help=RIG_HELP)
    p.add_argument("--seed", type=_seed, default=0, help="noise seed, 0 to 2^31-1 (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--io", type=_io, default="sim", metavar="sim|udp://HOST:PORT", help=IO_HELP
                   + " A simulated bridge's rig is restarted with --seed.")
    p.add_argument("--pace", type=_pace, default=None, metavar="realtime|fast|FACTOR",
                   help="loop pace (default: fast, as fast as the CPU allows, on the "
                   "simulated rig; realtime over a bridge; a real rig runs at real time only)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tribo",
        description="Pin-on-disk tribometer console: commission a rig and run recipes on "
        "the simulated rig or a rig behind a UDP bridge.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("tune", help="print the controller tuning as JSON (SI units)",
                       description="Compute the paper's tuning (eqs. 4-16) for a rig and print "
                       "omega0_rad_s, t_sigma_s, t_e_omega_s, k_rv, t_rv_s, k_e_omega, k_rf, "
                       "t_ef_s, k_rd, t_rd_s, from the rig's nominal model or, with --model, "
                       "from an identified one. Exit 1 with a reason when this tuning method "
                       "gives no stable loop, 2 for an invalid rig or model file (a rig the "
                       "default tuning cannot run is invalid).")
    _add_tuning_args(t)
    t.set_defaults(func=cmd_tune)

    r = sub.add_parser("run", help="run a recipe headless, as fast as the CPU allows",
                       description="Run RECIPE.json on the simulated rig (or, with --io "
                       "udp://HOST:PORT, on the rig behind a bridge such as `tribo plant`) and "
                       "write trace.csv (every sample), summary.json (with the --test "
                       "section), and profile.csv / stribeck.csv when recorded, into --out "
                       "DIR. Exit 0 when the run completed, 1 when it failed or was aborted "
                       "(a lost bridge fails it), 2 for an invalid recipe, rig file, model "
                       "file, test file or --io, a bridge that does not answer, or an --out "
                       "that already holds a run without --force (one line per error, "
                       "nothing written).")
    r.add_argument("recipe", metavar="RECIPE.json")
    _add_headless_args(r)
    r.add_argument("--model", metavar="MODEL.json", help=MODEL_HELP)
    r.add_argument("--test", metavar="TEST.json", help="the run's test section, kept in "
                   "summary.json: specimen and counterface {material, id}, lubricant (dry: "
                   "none), ambient {temperature_c, humidity_pct}, operator, notes, tags; all "
                   "optional, unknown fields refused (the API's `test`)")
    r.add_argument("--force", action="store_true", help="when --out already holds a run "
                   "(any of " + ", ".join(RUN_FILES) + "), delete those files first "
                   "(no other file); without it such a folder is refused")
    r.set_defaults(func=cmd_run)

    i = sub.add_parser("identify", help="commission a rig: write its model.json",
                       description="Run the commissioning recipe (examples/commissioning.json: "
                       "tare, disk and vertical drive identification, touchdown, loading "
                       "curve, lift-off) on the simulated rig, or the rig behind --io, and "
                       "write into --out DIR: "
                       "model.json (the measured parameters, the rig file's names; for "
                       "--model), one CSV per experiment (its trace rows), plots.json (each "
                       "experiment's curves and fits), trace.csv and summary.json. Exit 0 when "
                       "it completed, 1 when it failed (no model.json), 2 for an invalid rig "
                       "file or --io, a bridge that does not answer, or a rig the "
                       "commissioning recipe cannot be fitted to (one line per error).")
    _add_headless_args(i)
    i.set_defaults(func=cmd_identify)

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
    s.add_argument("--pace", type=_pace, default="realtime", metavar="realtime|fast|FACTOR",
                   help="loop pace: real time, as fast as the CPU allows (the live view is "
                   "then decimated), or N times real time (0 < N <= 1000)")
    s.add_argument("--io", type=_io, default="sim", metavar="sim|udp://HOST:PORT",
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
    add_account_parsers(sub)
    _add_plant_parser(sub)
    _add_robustness_parser(sub)
    cli_report.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:
        for line in exc.lines:
            print(f"tribo: {line}", file=sys.stderr)
        return EXIT_INVALID


if __name__ == "__main__":
    sys.exit(main())
