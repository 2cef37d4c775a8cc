"""`tribo`: the console's command line (headless runs and tuning on the simulated rig)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from controller.config import ControllerConfig
from controller.recipe import RecipeError, RigConfigError, load_rig, validate_recipe
from controller.tuning import TuningInfeasibleError, tune

EXIT_INVALID = 2


class InputFileError(Exception):
    """A recipe or rig file that cannot be read or parsed."""


def _read_json(path: str, what: str):
    try:
        return json.loads(Path(path).read_text())
    except OSError as exc:
        raise InputFileError(f"{what} {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise InputFileError(
            f"{what} {path}: not valid JSON ({exc.msg} at line {exc.lineno})"
        ) from None


def _fail(message: str) -> int:
    print(f"tribo: {message}", file=sys.stderr)
    return EXIT_INVALID


def _rig(path: str | None):
    return load_rig(_read_json(path, "rig file") if path else None)


def cmd_tune(args: argparse.Namespace) -> int:
    rig = _rig(args.rig)
    try:
        tuning = tune(rig, ControllerConfig(tuning=args.tuning))
    except TuningInfeasibleError as exc:
        print(f"tribo: no {args.tuning} tuning for this rig: {exc}".replace("\n", " "),
              file=sys.stderr)
        return 1
    print(json.dumps(tuning.as_dict(), indent=2))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from server.headless import write_run  # the engine is only loaded when a run is asked

    rig = _rig(args.rig)
    recipe = validate_recipe(_read_json(args.recipe, "recipe"), rig)
    summary = write_run(recipe, rig, args.seed, Path(args.out))
    status = summary["status"]
    reason = f" ({summary['reason']})" if summary.get("reason") else ""
    print(f"run {status}{reason}: {summary['duration_s']:.3f} s simulated, "
          f"{summary['samples']} samples -> {args.out}")
    return 0 if status == "completed" else 1


def _pace(text: str) -> str | float:
    if text in ("realtime", "fast"):
        return text
    try:
        factor = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"pace must be realtime, fast or a positive number, got {text!r}") from None
    if not factor > 0 or factor == float("inf"):
        raise argparse.ArgumentTypeError(f"pace factor must be positive and finite, got {text}")
    return factor


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.app import create_app
    from server.storage import Store

    rig = _rig(args.rig)
    url = args.db
    if url is None:
        data = Path(args.data_dir)
        data.mkdir(parents=True, exist_ok=True)
        url = f"sqlite:///{(data / 'tribo.db').resolve()}"
    app = create_app(Store(url), rig, args.pace)
    print(f"tribo console on http://{args.host}:{args.port}/ (API docs at /docs), database {url}")
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tribo",
        description="Pin-on-disk tribometer console: run recipes on the simulated rig.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("tune", help="print the controller tuning as JSON (SI units)",
                       description="Compute the paper's tuning (eqs. 5-15) for a rig and print "
                       "omega0_rad_s, t_sigma_s, t_e_omega_s, k_rv, t_rv_s, k_e_omega, k_rf, "
                       "t_ef_s, k_rd, t_rd_s. Exit 1 with a reason when the tuning has no "
                       "solution, 2 for an invalid rig file.")
    t.add_argument("--rig", metavar="RIG.json", help="rig overrides (default: reference rig)")
    t.add_argument("--tuning", choices=["damping_optimum", "symmetrical_optimum"],
                   default="damping_optimum", help="vertical speed controller tuning")
    t.set_defaults(func=cmd_tune)

    r = sub.add_parser("run", help="run a recipe headless, as fast as the CPU allows",
                       description="Run RECIPE.json on the simulated rig and write trace.csv "
                       "(every 2 ms sample), summary.json, and profile.csv / stribeck.csv when "
                       "recorded, into --out DIR. Exit 0 when the run completed, 1 when it "
                       "failed or was aborted, 2 for an invalid recipe or rig file.")
    r.add_argument("recipe", metavar="RECIPE.json")
    r.add_argument("--rig", metavar="RIG.json", help="rig overrides (default: reference rig)")
    r.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    r.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("serve", help="start the console server on the simulated rig",
                       description="Start the console: the control loop in its own process, "
                       "the REST API under /api (docs at /docs) and the live stream. The "
                       "database is upgraded to the newest migration on start.")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default loopback)")
    s.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    s.add_argument("--db", metavar="URL", help="SQLAlchemy URL (default: SQLite in --data-dir)")
    s.add_argument("--data-dir", default="data", help="folder of the default SQLite database "
                   "(created if missing; default ./data)")
    s.add_argument("--rig", metavar="RIG.json", help="rig overrides (default: reference rig)")
    s.add_argument("--pace", type=_pace, default="realtime", metavar="realtime|fast|FACTOR",
                   help="loop pace: real time, as fast as the CPU allows, or N times real time")
    s.set_defaults(func=cmd_serve)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (RecipeError, RigConfigError, InputFileError) as exc:
        return _fail(str(exc).replace("\n", "; "))


if __name__ == "__main__":
    sys.exit(main())
