"""Runs side by side: what a tribologist compares between friction pairs (their test
metadata, their figures, their Stribeck curves, friction against sliding distance and the
temperatures), each run's trace decimated on the server (`server.results.series`)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query
from pydantic import BaseModel, Field

from tribo.controller.lifecycle import TERMINAL_STATUSES, RunStatus
from tribo.server.api.errors import invalid, responses
from tribo.server.api.models import MAX_ID
from tribo.server.api.routes import ConsoleDep
from tribo.server.auth.guard import VIEWER
from tribo.server.console.records import Records
from tribo.server.results.series import COMPARISON_POINTS

router = APIRouter(tags=["results"])

MAX_RUNS = 10
"""The most runs one comparison takes: ten curves are about what one chart can still tell
apart (and what the dashboard has colours for)."""
MAX_POINTS = COMPARISON_POINTS
_IDS_LENGTH = MAX_RUNS * (len(str(MAX_ID)) + 1)
_ID_DIGITS = len(str(MAX_ID))
IDS_PATTERN = rf"^[0-9]{{1,{_ID_DIGITS}}}(,[0-9]{{1,{_ID_DIGITS}}}){{0,{MAX_RUNS - 1}}}$"
"""What `ids` looks like (documented; parse_ids refuses the rest with its own message)."""


class MuVsDistance(BaseModel):
    """The friction coefficient against the sliding distance since the run started."""

    sliding_distance_m: list[float | None]
    friction_coefficient: list[float | None] = Field(
        description="null where the bin had no contact (the coefficient is empty below 5 N)")


class Temperatures(BaseModel):
    """The thermocouples' readings against the run's time."""

    t_s: list[float]
    specimen_temp_c: list[float | None] | None = Field(
        description="null: the run's trace has no such column (stored before it existed)")
    disk_temp_c: list[float | None] | None
    load_cell_temp_c: list[float | None] | None


class CompareSeries(BaseModel):
    """A run's trace decimated: each point the mean over a bin of consecutive rows (the
    rows where the column is a number)."""

    rows: int = Field(description="trace rows stored (the bins cover them)")
    rows_per_bin: int = Field(description="rows averaged into one point (0: no rows)")
    mu_vs_distance: MuVsDistance | None = Field(
        description="null: no rows, or a run stored before the sliding distance was recorded")
    temperatures: Temperatures | None = Field(
        description="null: no rows, or no thermocouple column at all")
    sliding_distance_m: float | None = Field(
        description="the total: the trace's last sliding distance (null: none recorded)")
    max_temp_c: dict[str, float | None] = Field(
        description="per thermocouple column, its highest reading (null: none)")


class CompareRun(BaseModel):
    """One run of the comparison."""

    id: int
    rig_name: str
    recipe_name: str
    status: RunStatus
    seed: int
    created_at: str
    started_at: str | None
    ended_at: str | None
    reason: str | None
    duration_s: float | None = Field(description="rig time it ran (null: it did not run)")
    test: dict[str, Any] | None = Field(description="its test metadata (null: none given)")
    recipe: dict[str, Any] = Field(description="the recipe it ran (its snapshot)")
    steps: list[dict[str, Any]] = Field(
        description="per step: index (zero-based; people read index + 1), type, start_s, "
        "end_s, figures, error (the steps' plots are left out)")
    stribeck_points: dict[str, Any] | None = Field(
        description="sliding_speed_m_s and friction_coefficient (the mean of the two "
        "branches per speed bin), accelerating_mu and decelerating_mu (each branch)")
    stribeck_fit: dict[str, Any] | None
    series: CompareSeries


class Comparison(BaseModel):
    max_points: int = Field(description="the most points a series of one run has")
    runs: list[CompareRun] = Field(description="in the order asked for")


def parse_ids(text: str) -> list[int]:
    """`1,2,3` as run ids, or a 422 naming `ids` and the rule broken."""
    loc: list[str | int] = ["query", "ids"]
    parts = text.split(",")
    if not text or len(parts) > MAX_RUNS:
        raise invalid(loc, f"must list 1 to {MAX_RUNS} run ids separated by commas, got "
                      f"{len(parts) if text else 0}")
    ids: list[int] = []
    for part in parts:
        if not part.isascii() or not part.isdigit() or not 1 <= int(part) <= MAX_ID:
            raise invalid(loc, f"each run id must be an integer from 1 to {MAX_ID} (digits "
                          f"only), got {part[:40]!r}")
        if int(part) in ids:
            raise invalid(loc, f"run {int(part)} is listed twice")
        ids.append(int(part))
    return ids


def _steps(results: dict[str, Any] | None, summary: dict[str, Any] | None
           ) -> list[dict[str, Any]]:
    """The step records (the results', else the summary's) without their plot series."""
    steps = (results or {}).get("figures") or (summary or {}).get("steps") or []
    keep = ("index", "type", "start_s", "end_s", "figures", "error")
    return [{k: s.get(k) for k in keep} for s in steps if isinstance(s, dict)]


def compare_run(records: Records, run: dict[str, Any]) -> dict[str, Any]:
    """One run as the comparison shows it (never raises on an odd stored snapshot)."""
    snap = run["recipe_snapshot"] if isinstance(run["recipe_snapshot"], dict) else {}
    summary = run.get("summary") if isinstance(run.get("summary"), dict) else None
    results = records.results(run["id"])
    duration = summary.get("duration_s") if summary else None
    return {"id": run["id"], "rig_name": run["rig_name"], "recipe_name": str(snap.get("name", "")),
            "status": str(run["status"]), "seed": run["seed"], "created_at": run["created_at"],
            "started_at": run["started_at"], "ended_at": run["ended_at"],
            "reason": run.get("reason"),
            "duration_s": duration if run["started_at"] else None,
            "test": run["test"] if isinstance(run.get("test"), dict) else None,
            "recipe": snap, "steps": _steps(results, summary),
            "stribeck_points": (results or {}).get("stribeck_points"),
            "stribeck_fit": (results or {}).get("stribeck_fit"),
            "series": records.series(run["id"], ended=run["status"] in TERMINAL_STATUSES)}


@router.get("/api/compare", dependencies=[VIEWER], response_model=Comparison,
            responses=responses(404, 422),
            summary="Runs side by side: test metadata, step figures, Stribeck curves, μ "
            "against sliding distance and temperatures (decimated on the server)",
            description=f"ids: 1 to {MAX_RUNS} run ids separated by commas (the console "
            "refuses a query parameter given twice). Each run's series has at most "
            f"{MAX_POINTS} points, each the mean over a bin of consecutive trace rows. A "
            "run stored before the sliding distance and temperature columns has null "
            "series for them.")
def compare(console: ConsoleDep,
            ids: Annotated[str, Query(max_length=_IDS_LENGTH, description=f"1 to {MAX_RUNS} "
                                      "run ids separated by commas, e.g. 3,7,12",
                                      json_schema_extra={"pattern": IDS_PATTERN})],
            ) -> dict[str, Any]:
    records = console.records
    runs = []
    for run_id in parse_ids(ids):
        run = records.run(run_id)
        if run is None:
            raise HTTPException(404, f"no run {run_id}")
        runs.append(run)
    return {"max_points": MAX_POINTS, "runs": [compare_run(records, r) for r in runs]}
