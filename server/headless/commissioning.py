"""`tribo identify` and `--model`: commissioning a rig headless, and reading its model.json.

`identify` runs the commissioning recipe (`controller.commissioning_recipe`) on the
simulated rig and writes, besides the run's trace.csv and summary.json, the identified
`MeasuredParameters` as model.json (the rig file's names and nesting), one CSV per
experiment (the trace rows of each identification step) and plots.json (each experiment's
curves and fits). `read_model` loads a model.json for a rig, refusing one measured with the
suspension otherwise fitted.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from tribo.controller.commissioning_recipe import commissioning_recipe
from tribo.controller.identification import IDENTIFICATION_STEP_TYPES, measured_from_steps
from tribo.controller.model import MeasuredParameters, RigModel
from tribo.controller.recipe import validate_recipe
from tribo.controller.rig_io import RigIO
from tribo.controller.run_summary import RunSummary
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.strict import loads_strict, readable_errors
from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.results.csv_writer import HEADER
from tribo.server.values.json_ready import json_ready

STEP_COLUMN = TRACE_COLUMNS.index("step")


class ModelFileError(ValueError):
    """A model.json refused: one line per problem, each naming the field."""

    def __init__(self, lines: list[str]) -> None:
        self.lines = lines
        super().__init__("\n".join(lines))


def read_model(path: str, text: str, rig: RigConfig) -> MeasuredParameters:
    """The measured parameters of model.json `text` (read from `path`) for `rig`."""
    try:
        data = loads_strict(text)
    except ValueError as exc:  # JSONDecodeError is one
        raise ModelFileError([f"{path}: invalid JSON model: {exc}"]) from None
    try:
        measured = MeasuredParameters.model_validate(data)
    except ValidationError as exc:
        lines = []
        for error in readable_errors(exc.errors(include_url=False), MeasuredParameters):
            loc = ".".join(str(part) for part in error["loc"])
            lines.append(f"{path}: {loc}: {error['msg']}" if loc else f"{path}: {error['msg']}")
        raise ModelFileError(lines) from None
    if measured.suspension.fitted != rig.suspension.fitted:
        model_state = "fitted" if measured.suspension.fitted else "not fitted"
        rig_state = "fitted" if rig.suspension.fitted else "not fitted"
        raise ModelFileError([
            f"{path}: suspension.fitted: the model was measured with the suspension "
            f"{model_state}, the rig has it {rig_state}: its stiffness is not this rig's "
            "(commission the rig as it is: tribo identify)"])
    return measured


@dataclass
class Identification:
    """What `identify` ran and wrote."""

    summary: RunSummary
    measured: MeasuredParameters | None
    files: list[Path] = field(default_factory=list)
    refusal: str | None = None  # why a completed run gave no model.json


def _experiment_name(step: dict[str, Any]) -> str:
    axis = step.get("figures", {}).get("axis")
    return f"{step['index']:02d}-{step['type']}" + (f"-{axis}" if axis else "")


def _split_trace(trace: Path, out: Path, names: dict[int, str]) -> list[Path]:
    """One CSV per identification step: the trace's rows of that step, with the header."""
    files = {index: open(out / f"{name}.csv", "w") for index, name in names.items()}  # noqa: SIM115
    try:
        for f in files.values():
            f.write(HEADER)
        with open(trace) as src:
            next(src)
            for line in src:
                index = int(float(line.split(",", STEP_COLUMN + 1)[STEP_COLUMN]))
                f = files.get(index)
                if f is not None:
                    f.write(line)
    finally:
        for f in files.values():
            f.close()
    return [out / f"{name}.csv" for name in names.values()]


def identify(rig: RigConfig, seed: int, out: Path, io: RigIO | None = None,
             pace: float | None = None) -> Identification:
    """Commission the simulated `rig` (noise seed `seed`), or the rig behind `io` (e.g. a
    connected bridge), paced at `pace` times real time (None: unpaced), and write the
    results into `out`; model.json only when the run completed and identified something.
    RecipeError (nothing written) when the rig cannot run the commissioning recipe."""
    # lazy: the engine is loaded only when a run is asked (read_model, for --model, needs none)
    from tribo.server.headless.run import write_run

    model = RigModel.build(rig)  # nominal: the rig is not commissioned yet
    recipe = validate_recipe(commissioning_recipe(model), rig, model=model)  # RecipeError
    summary = write_run(recipe, rig, seed, out, io=io, pace=pace)
    steps = summary["steps"]
    experiments = {s["index"]: _experiment_name(s) for s in steps
                   if s["type"] in IDENTIFICATION_STEP_TYPES}
    files = [out / "trace.csv", out / "summary.json"]
    files += _split_trace(out / "trace.csv", out, experiments)
    plots = {experiments[s["index"]]: s["plot"] for s in steps
             if s.get("plot") and s["index"] in experiments}  # identification plots only
    (out / "plots.json").write_text(json.dumps(json_ready(plots), indent=1) + "\n")
    files.append(out / "plots.json")
    measured = refusal = None
    if summary["status"] == "completed":
        try:
            measured = measured_from_steps(steps,
                                           MeasuredParameters.nominal(rig.suspension.fitted))
        except ValueError as exc:  # a value outside the model's ranges: a failed experiment
            refusal = f"the measured values are no rig model: {_first_error(exc)}"
    if measured is not None:
        (out / "model.json").write_text(measured.model_dump_json(indent=2) + "\n")
        files.append(out / "model.json")
    return Identification(summary, measured, files, refusal)


def _first_error(exc: ValueError) -> str:
    """A refusal's first problem, naming the field (a ValidationError's first error)."""
    if isinstance(exc, ValidationError):
        error = exc.errors(include_url=False)[0]
        loc = ".".join(str(part) for part in error["loc"])
        return f"{loc}: {error['msg']}" if loc else error["msg"]
    return str(exc)
