"""The rig file field by field, for the dashboard's Rig form: each leaf with its value, its
default, unit, range and kind (a hardware fact the controllers are told, or the simulated
plant's truth they never see), and a dry run of PUT /api/rig/config that stores nothing,
so the form can show the server's own refusal at each field as the operator types."""

from __future__ import annotations

import functools
import typing
from typing import Annotated, Any, Literal

from annotated_types import Ge, Gt, Le, Lt, MaxLen
from fastapi import APIRouter, Depends, HTTPException
from pydantic import BaseModel, Field
from pydantic.fields import FieldInfo

from tribo.controller.config import ControllerConfig
from tribo.controller.rig_facts import rig_file_facts
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.units import unit_of
from tribo.server.api.errors import json_body, responses, unprocessable, validated
from tribo.server.api.routes import ConsoleDep
from tribo.server.auth.guard import ADMIN, VIEWER

router = APIRouter(tags=["state"])

FieldType = Literal["number", "integer", "boolean", "choice", "list"]
_TYPES: dict[Any, FieldType] = {float: "number", int: "integer", bool: "boolean"}

SHAPE_ERRORS = frozenset({"extra_forbidden", "model_type", "model_attributes_type"})
"""Refusals of a body that is not a rig file at all (not an object, an unknown key, a
section that is not an object; the top-level faults not a list): the dry run answers them
422, as the document declares,
and reports the rest (values out of range, of the wrong type, an untunable rig)."""


class RigFieldSpec(BaseModel):
    """What a field of the rig file takes, from its pydantic definition."""

    name: str = Field(description="the field's own name (its unit as the suffix)")
    type: FieldType
    unit: str = Field(description="from the name's suffix; '' when it has none")
    description: str = Field(description="the definition's description (its source)")
    required: bool = Field(description="no default (a profile harmonic's order)")
    default: Any = Field(None, description="the reference rig's value")
    minimum: float | None = None
    minimum_exclusive: bool = Field(False, description="true: the minimum itself is refused")
    maximum: float | None = None
    maximum_exclusive: bool = Field(False, description="true: the maximum itself is refused")
    max_items: int | None = Field(None, description="a list's longest length")
    choices: list[str] | None = Field(
        None, description="a choice's values (friction_pair.dynamics.model); null otherwise")


class RigField(RigFieldSpec):
    """A leaf of the rig file with its value on the console's rig."""

    path: str = Field(description="dotted path in the rig file, e.g. vertical.inertia_kgm2 "
                      "or friction_pair.dynamics.model (a group within a section); a field "
                      "of the file's top level has no section (faults)")
    kind: Literal["fact", "simulation"] = Field(
        description="fact: a hardware fact the rig model takes from the rig file; "
        "simulation: the simulated plant's truth, unknown to the controllers")
    value: Any = Field(description="on the console's rig now")
    differs_from_default: bool
    items: list[RigFieldSpec] | None = Field(
        None, description="a list's entries' fields (the disk profile's harmonics); null "
        "for a list of entries of several kinds (the faults: see POST /api/sim/faults)")


class RigFieldError(BaseModel):
    field: str = Field(description="dotted path of the field refused ('' for the whole rig)")
    message: str = Field(description="what PUT /api/rig/config would answer, with the limit")


class RigValidation(BaseModel):
    valid: bool
    errors: list[RigFieldError]


def _spec(name: str, info: FieldInfo, default: Any) -> dict[str, Any]:
    """The field's type, unit and range as its definition states them: the form's tooltip
    and the server's refusal then say the same limit."""
    annotation = info.annotation
    origin = typing.get_origin(annotation)
    spec: dict[str, Any] = {
        "name": name, "unit": unit_of(name), "description": info.description or "",
        "required": info.is_required(), "default": default}
    if origin is Literal:
        spec["type"], spec["choices"] = "choice", list(typing.get_args(annotation))
    else:
        spec["type"] = "list" if origin is list else _TYPES[annotation]
    for meta in info.metadata:
        if isinstance(meta, (Ge, Gt)):
            spec["minimum"] = meta.ge if isinstance(meta, Ge) else meta.gt
            spec["minimum_exclusive"] = isinstance(meta, Gt)
        elif isinstance(meta, (Le, Lt)):
            spec["maximum"] = meta.le if isinstance(meta, Le) else meta.lt
            spec["maximum_exclusive"] = isinstance(meta, Lt)
        elif isinstance(meta, MaxLen):
            spec["max_items"] = meta.max_length
    return spec


def _item_specs(model: type[BaseModel]) -> list[RigFieldSpec]:
    """The fields of a list's entries (a profile harmonic), for a form to add one."""
    return [RigFieldSpec(**_spec(name, info, None if info.is_required() else info.get_default(
        call_default_factory=True))) for name, info in model.model_fields.items()]


@functools.cache
def _defaults() -> RigConfig:
    """The reference rig: what a rig file overrides."""
    return RigConfig()


def rig_fields(rig: RigConfig) -> list[RigField]:
    """Every leaf of the rig file, in the file's order: each section's fields, and the
    top-level `faults` list (simulation only) as one field of its own, its entries as JSON
    (they are of several types: no `items`)."""
    facts = rig_file_facts()
    default_rig = _defaults()
    out: list[RigField] = []
    for section, section_info in RigConfig.model_fields.items():
        part, default_part = getattr(rig, section), getattr(default_rig, section)
        if not isinstance(part, BaseModel):  # a list of the file's top level: the faults
            value, default = _plain(part), _plain(default_part)
            out.append(RigField(**_spec(section, section_info, default), path=section,
                                value=value, kind="simulation",
                                differs_from_default=value != default, items=None))
            continue
        out.extend(_leaves(section, part, default_part, facts))
    return out


def _leaves(prefix: str, part: BaseModel, default_part: BaseModel,
            facts: frozenset[str]) -> list[RigField]:
    """The leaves of a section, and of the groups within it (a friction pair's dynamics),
    by their dotted paths."""
    out: list[RigField] = []
    for name, info in type(part).model_fields.items():
        path = f"{prefix}.{name}"
        value, default = getattr(part, name), getattr(default_part, name)
        if isinstance(value, BaseModel):
            out.extend(_leaves(path, value, default, facts))
            continue
        value, default = _plain(value), _plain(default)
        spec = _spec(name, info, default)
        items = None
        if spec["type"] == "list":
            items = _item_specs(typing.get_args(info.annotation)[0])
        out.append(RigField(**spec, path=path, value=value,
                            kind="fact" if path in facts else "simulation",
                            differs_from_default=value != default, items=items))
    return out


def _plain(value: Any) -> Any:
    """A leaf's value as JSON has it (a list of harmonics as a list of objects)."""
    if isinstance(value, list):
        return [v.model_dump(mode="json") if isinstance(v, BaseModel) else v for v in value]
    return value


IDLE_NOISE_SIGMAS = 6.0
"""How many standard deviations of the load cell's noise the idle rig's reading must keep
below a limit (chosen: a Gaussian reading passes 6 sigma once in about 10^9 periods, some
23 days at 2 ms, so an idle rig does not flicker between safe and unsafe)."""


def idle_refusals(rig: RigConfig) -> list[dict[str, Any]]:
    """The `{loc, msg, type}` refusals of a rig whose idle readings would look unsafe: the
    specimen lifted and the disk at rest, its load cell reads its zero offset and its noise
    (the idle console's nominal model removes no offset: a tare measures it), and that
    reading must stay under the contact threshold the reset and a rig change judge the
    specimen lifted by, and under the load-cell interlocks' limits a run's first period
    checks. A rig that broke this would hold every reset and every later rig change
    refused ("the specimen is not lifted") until a restart."""
    lc, lim = rig.load_cell, rig.interlocks
    threshold = ControllerConfig().contact_threshold_n
    margin = IDLE_NOISE_SIGMAS * lc.noise_n
    channels = (
        ("normal", lc.normal_offset_n, lc.normal_range_n, [
            (threshold, f"the contact threshold {threshold:g} N (the specimen would read "
             "pressed: no reset and no rig change would be accepted)"),
            (lim.normal_force_limit_pct / 100 * lc.normal_range_n,
             f"the normal_force interlock's limit ({lim.normal_force_limit_pct:g} % of the "
             "range)")]),
        ("tangential", lc.tangential_offset_n, lc.tangential_range_n, [
            (lim.tangential_force_limit_pct / 100 * lc.tangential_range_n,
             f"the tangential_force interlock's limit ({lim.tangential_force_limit_pct:g} % "
             "of the range)")]))
    out: list[dict[str, Any]] = []
    for channel, offset, range_n, limits in channels:
        limits.append((lim.saturation_pct / 100 * range_n, "the load_cell_saturated "
                       f"interlock's level ({lim.saturation_pct:g} % of the range)"))
        reading = abs(offset) + margin
        limit, what = min(limits, key=lambda x: x[0])
        if reading < limit:
            continue
        field = f"{channel}_offset_n" if abs(offset) >= margin else "noise_n"
        out.append({"loc": ["load_cell", field], "type": "idle_unsafe", "msg": (
            f"the idle rig's {channel} channel would read up to {reading:.4g} N (|"
            f"{channel}_offset_n| {abs(offset):g} N + {IDLE_NOISE_SIGMAS:g} x noise_n "
            f"{lc.noise_n:g} N), not under {limit:.4g} N, {what}: it must stay below")})
    return out


def rig_errors(body: Any) -> list[dict[str, Any]]:
    """The `{loc, msg, type}` refusals PUT /api/rig/config gives `body` ([] if it takes it):
    the same validation, never stored."""
    try:
        checked_rig(body)
    except HTTPException as exc:
        if exc.status_code != 422:
            raise
        return list(exc.detail)
    return []


def checked_rig(body: Any) -> RigConfig:
    """The rig of a PUT /api/rig/config body, or a 422 naming every field: its own
    validation (ranges, types, the simulation's limits, the tunability), then the idle
    rig's readings (`idle_refusals`)."""
    rig = validated(RigConfig, body)
    refusals = idle_refusals(rig)
    if refusals:
        raise unprocessable(refusals)
    return rig


@router.get("/api/rig/fields", dependencies=[VIEWER], response_model=list[RigField],
            summary="Every leaf of the rig file: value, default, unit, range, kind",
            description="`kind` fact: a hardware fact the rig model takes from the rig file "
            "(the controllers are told it); simulation: the simulated plant's truth "
            "(friction pair, surface, damping, noise, the true values of what "
            "commissioning measures), which the controllers never see. Values are the "
            "console's rig now; `default` the reference rig's.")
def get_rig_fields(console: ConsoleDep) -> list[RigField]:
    return rig_fields(console.rig_setup.rig)


_BODY_SHAPE = {
    "type": "object", "additionalProperties": False,
    "description": "the body PUT /api/rig/config takes (RigConfig: each section a partial "
    "override). Only its shape is declared here: its values are what this route checks.",
    "properties": {name: {"type": "array" if typing.get_origin(info.annotation) is list
                          else "object", "description": info.description or name}
                   for name, info in RigConfig.model_fields.items()}}


@router.post("/api/rig/config/validate", dependencies=[ADMIN], response_model=RigValidation,
             summary="Dry run of PUT /api/rig/config: would the rig be taken?",
             description="The same validation as PUT /api/rig/config (ranges, types, the "
             "simulation's limits, the controllers' tunability, the idle rig's load-cell "
             "reading against the contact threshold and the load-cell interlocks), nothing "
             "stored, whatever "
             "the console's state: 200 with `valid` and each refusal's field and message "
             "(naming the limit). A body that is not a rig file (not JSON, a key twice, an "
             "unknown key, a section that is not an object, faults that are not a list) is "
             "refused with 422.",
             openapi_extra={"requestBody": {"required": True, "content": {
                 "application/json": {"schema": _BODY_SHAPE}}}},
             responses=responses(408, 413, 415, 422))
def validate_rig_config(body: Annotated[Any, Depends(json_body)]) -> RigValidation:
    errors = rig_errors(body)
    shape = [e for e in errors if e["type"] in SHAPE_ERRORS
             or (e["type"] == "list_type" and len(e["loc"]) == 1)]  # faults not a list
    if shape:
        raise unprocessable(shape)
    return RigValidation(valid=not errors, errors=[
        RigFieldError(field=".".join(str(p) for p in e["loc"]), message=e["msg"])
        for e in errors])
