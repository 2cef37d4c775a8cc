"""`tribo`: the console's command line (headless runs, tuning, the console server)."""

from __future__ import annotations

import argparse
import gc
import sys
from pathlib import Path

from controller.config import ControllerConfig, RigConfig
from controller.recipe import (
    MAX_SEED,
    Recipe,
    RecipeError,
    RigConfigError,
    load_rig,
    validate_recipe,
)
from server.control.pace import PACE_NAMES, parse_pace

EXIT_FAILED = 1
EXIT_INVALID = 2


class InputError(Exception):
    """Input refused: one line per problem, each prefixed with the file it came from."""

    def __init__(self, lines: list[str]) -> None:
        self.lines = lines
        super().__init__("\n".join(lines))


def _read(path: str, what: str) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError([f"{path}: cannot read the {what}: {exc.strerror}"]) from None
    except UnicodeDecodeError:
        raise InputError([f"{path}: the {what} is not UTF-8 text"]) from None


def _refused(path: str, exc: RecipeError | RigConfigError) -> InputError:
    lines = []
    for error in exc.errors:
        loc = ".".join(str(part) for part in error["loc"])
        lines.append(f"{path}: {loc}: {error['msg']}" if loc else f"{path}: {error['msg']}")
    return InputError(lines)


def _rig(path: str | None) -> RigConfig:
    """The rig file (validated, tuning included), or the reference rig."""
    if path is None:
        return load_rig(None)
    try:
        return load_rig(_read(path, "rig file"))
    except RigConfigError as exc:
        raise _refused(path, exc) from None


def _recipe(path: str, rig: RigConfig) -> Recipe:
    try:
        return validate_recipe(_read(path, "recipe"), rig)
    except RecipeError as exc:
        raise _refused(path, exc) from None


def cmd_tune(args: argparse.Namespace) -> int:
    import json

    from controller.model import RigModel
    from controller.tuning import TuningInfeasibleError, stable_tuning

    rig = _rig(args.rig)
    try:
        tuning = stable_tuning(RigModel.build(rig), ControllerConfig(tuning=args.tuning))
    except TuningInfeasibleError as exc:
        print(f"tribo: no {args.tuning} tuning for this rig: {exc}".replace("\n", " "),
              file=sys.stderr)
        return EXIT_FAILED
    print(json.dumps(tuning.as_dict(), indent=2))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from server.headless import write_run  # the engine is only loaded when a run is asked

    rig = _rig(args.rig)
    recipe = _recipe(args.recipe, rig)  # everything is checked before --out is touched
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError([f"{out}: --out must be a folder, and this is a file"])
    try:
        summary = write_run(recipe, rig, args.seed, out)
    except OSError as exc:
        raise InputError([f"{out}: cannot write the run there: {exc.strerror}"]) from None
    status = summary["status"]
    reason = f" ({summary['reason']})" if summary.get("reason") else ""
    print(f"run {status}{reason}: {summary['duration_s']:.3f} s simulated, "
          f"{summary['samples']} samples -> {args.out}")
    gc.freeze()  # the process ends here: its last collection need not walk numba and scipy
    return 0 if status == "completed" else EXIT_FAILED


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


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    from server.api.app import create_app
    from server.storage import Store

    rig = _rig(args.rig)
    url = args.db
    if url is None:
        data = Path(args.data_dir)
        try:
            data.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError([f"{data}: cannot make the data folder: {exc.strerror}"]) from None
        url = f"sqlite:///{(data / 'tribo.db').resolve()}"
    try:
        store = Store(url)
    except (ArgumentError, NoSuchModuleError, ValueError) as exc:
        raise InputError([f"--db {url}: not a database URL this console can use ({exc})"]
                         ) from None
    app = create_app(store, rig, args.pace)
    print(f"tribo console on http://{args.host}:{args.port}/ (API docs at /docs), database {url}")
    # frames are encoded once for every live client: no per-client compression
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning",
                ws_per_message_deflate=False)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tribo",
        description="Pin-on-disk tribometer console: run recipes on the simulated rig.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("tune", help="print the controller tuning as JSON (SI units)",
                       description="Compute the paper's tuning (eqs. 4-16) for a rig and print "
                       "omega0_rad_s, t_sigma_s, t_e_omega_s, k_rv, t_rv_s, k_e_omega, k_rf, "
                       "t_ef_s, k_rd, t_rd_s. Exit 1 with a reason when this tuning method "
                       "gives no stable loop, 2 for an invalid rig file (a rig the default "
                       "tuning cannot run is invalid).")
    t.add_argument("--rig", metavar="RIG.json", help="rig overrides (default: reference rig)")
    t.add_argument("--tuning", choices=["damping_optimum", "symmetrical_optimum"],
                   default="damping_optimum", help="vertical speed controller tuning")
    t.set_defaults(func=cmd_tune)

    r = sub.add_parser("run", help="run a recipe headless, as fast as the CPU allows",
                       description="Run RECIPE.json on the simulated rig and write trace.csv "
                       "(every sample), summary.json, and profile.csv / stribeck.csv when "
                       "recorded, into --out DIR. Exit 0 when the run completed, 1 when it "
                       "failed or was aborted, 2 for an invalid recipe or rig file (one line "
                       "per error, nothing written).")
    r.add_argument("recipe", metavar="RECIPE.json")
    r.add_argument("--rig", metavar="RIG.json", help="rig overrides (default: reference rig)")
    r.add_argument("--seed", type=_seed, default=0, help="noise seed, 0 to 2^31-1 (default 0)")
    r.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("serve", help="start the console server on the simulated rig",
                       description="Start the console: the control loop in its own process, "
                       "the REST API under /api (docs at /docs), the live stream and the "
                       "dashboard at /. The database is upgraded to the newest migration on "
                       "start.")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default loopback)")
    s.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    s.add_argument("--db", metavar="URL", help="SQLAlchemy URL (default: SQLite in --data-dir)")
    s.add_argument("--data-dir", default="data", help="folder of the default SQLite database "
                   "(created if missing; default ./data)")
    s.add_argument("--rig", metavar="RIG.json", help="rig overrides (default: reference rig)")
    s.add_argument("--pace", type=_pace, default="realtime", metavar="realtime|fast|FACTOR",
                   help="loop pace: real time, as fast as the CPU allows (the live view is "
                   "then decimated), or N times real time (0 < N <= 1000)")
    s.set_defaults(func=cmd_serve)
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
