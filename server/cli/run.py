"""`tribo run` and `tribo identify`: a recipe, or the commissioning recipe, run headless
into a folder (`server.headless`), every input checked before the folder is touched."""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import sys
from collections.abc import Iterator
from pathlib import Path

from pydantic import ValidationError

from tribo.controller.model import RigModel
from tribo.controller.recipe import Recipe, RecipeError, validate_recipe
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.strict import loads_strict, readable_errors
from tribo.server.api.run_metadata import TestMetadata
from tribo.server.cli.arguments import IO_HELP, MODEL_HELP, RIG_HELP, io_url, pace, seed
from tribo.server.cli.input import EXIT_FAILED, InputError, error_lines, read_text, refused
from tribo.server.cli.rig import bridge, model_file, rig_file
from tribo.server.control.pace import parse_pace
from tribo.server.headless.folder import RUN_FILES, run_files


def _test(path: str | None) -> dict | None:
    """`--test TEST.json`: the run's test section, validated as the API's `test` (None
    without --test)."""
    if path is None:
        return None
    text = read_text(path, "test file")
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
        raise error_lines(path, readable_errors(exc.errors(include_url=False),
                                                TestMetadata)) from None


def _recipe(path: str, rig: RigConfig, model: RigModel | None = None) -> Recipe:
    try:
        return validate_recipe(read_text(path, "recipe"), rig, model=model)
    except RecipeError as exc:
        raise refused(path, exc) from None


def cmd_run(args: argparse.Namespace) -> int:
    """Run the recipe; exit 0 when it completed, 1 when it failed or was aborted."""
    # lazy: the engine is only loaded when a run is asked
    from tribo.server.headless.run import write_run

    rig = rig_file(args.rig)
    model = model_file(args.model, rig)
    recipe = _recipe(args.recipe, rig, model)  # everything is checked before --out is touched
    test = _test(args.test)
    stale = run_files(Path(args.out))
    if stale and not args.force:
        raise InputError([f"{args.out}: --out already holds a run ("
                          + ", ".join(p.name for p in stale) + "): give another folder, or "
                          "--force to delete those files first"])
    with _headless(args, rig, "the run") as (out, io, pace_factor):
        for path in stale:  # --force, once every input is accepted
            try:
                path.unlink()
            except OSError as exc:
                raise InputError([f"{path}: --force cannot delete it: {exc.strerror}"]) from None
        summary = write_run(recipe, rig, args.seed, out, model=model, io=io, pace=pace_factor,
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


@contextlib.contextmanager
def _headless(args: argparse.Namespace, rig: RigConfig, what: str) -> Iterator[tuple]:
    """(--out, the bridge of --io or None, the pace) of a headless run (`run`, `identify`):
    --out refused (exit 2) when it is a file, the bridge closed after the block, an OSError
    writing `what` into --out refused (exit 2)."""
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError([f"{out}: --out must be a folder, and this is a file"])
    io = bridge(args.io, rig, args.seed, args.pace)
    pace_factor = parse_pace(args.pace or ("realtime" if io is not None else "fast"))
    try:
        yield out, io, pace_factor
    except OSError as exc:
        raise InputError([f"{out}: cannot write {what} there: {exc.strerror}"]) from None
    finally:
        if io is not None:
            io.close()


def cmd_identify(args: argparse.Namespace) -> int:
    """Commission the rig; exit 0 with a model.json, 1 when nothing was identified."""
    # lazy: the engine and the identification's fits only when commissioning is asked
    from tribo.server.headless.commissioning import identify

    rig = rig_file(args.rig)
    with _headless(args, rig, "the identification") as (out, io, pace_factor):
        try:
            result = identify(rig, args.seed, out, io=io, pace=pace_factor)
        except RecipeError as exc:  # a rig the commissioning recipe cannot run on
            raise refused("commissioning recipe", exc) from None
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


def _add_headless_args(p: argparse.ArgumentParser) -> None:
    """--rig, --seed, --out, --io and --pace of a headless run (`run`, `identify`)."""
    p.add_argument("--rig", metavar="RIG.json", help=RIG_HELP)
    p.add_argument("--seed", type=seed, default=0, help="noise seed, 0 to 2^31-1 (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--io", type=io_url, default="sim", metavar="sim|udp://HOST:PORT",
                   help=IO_HELP + " A simulated bridge's rig is restarted with --seed.")
    p.add_argument("--pace", type=pace, default=None, metavar="realtime|fast|FACTOR",
                   help="loop pace (default: fast, as fast as the CPU allows, on the "
                   "simulated rig; realtime over a bridge; a real rig runs at real time only)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add `tribo run` and `tribo identify` to the command line's subcommands."""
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
