"""Strict input: the base model of every rig file, recipe and model field, strict JSON
parsing, and the wording of a refusal.

Whatever an operator or a client hands the console (a recipe, a rig file, a request body)
is read by the same rules: no unknown field, no NaN or infinity, no value of the wrong type,
no key given twice; and what is refused is said so that it can be acted on (the field's
path as the operator wrote it, the limit with its unit). One home for those rules, under
every module that reads input, so that none words a refusal its own way.
"""

from __future__ import annotations

import json
import types
import typing
from typing import Annotated, Any, Union

from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic.fields import FieldInfo

from tribo.controller.units import unit_of

__all__ = ["FormatError", "StrictModel", "fmt", "loads_strict", "parse_json",
           "readable_errors", "refused"]


class StrictModel(BaseModel):
    """Refuses unknown fields, NaN and infinity, and values of the wrong type (a boolean or
    a string for a number): a typo must never silently fall back or be coerced."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True,
                              strict=True)


def fmt(value: float) -> str:
    """A number as a refusal states it (shortest form: 200, 0.5, 1e-07)."""
    return f"{value:g}"


class FormatError(ValueError):
    """Input refused; `errors` lists every problem, each a dict with `loc` (list path),
    `msg` and `type`."""

    def __init__(self, errors: list[dict[str, Any]]):
        self.errors = errors
        super().__init__(self.__str__())

    def __str__(self) -> str:
        lines = []
        for error in self.errors:
            loc = ".".join(str(part) for part in error["loc"])
            lines.append(f"{loc}: {error['msg']}" if loc else error["msg"])
        return "\n".join(lines)


# --------------------------------------------------------------------------- JSON


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key, value in pairs:
        if key in result:
            raise ValueError(f"duplicate key {key!r}")
        result[key] = value
    return result


def loads_strict(text: str | bytes | bytearray) -> Any:
    """JSON text, refusing an object with a key twice (which json.loads would silently
    resolve to the last one): ValueError naming the key, JSONDecodeError for bad JSON."""
    return json.loads(text, object_pairs_hook=_no_duplicate_keys)


def parse_json(text: str | bytes | bytearray, error: type[FormatError], what: str) -> Any:
    """`loads_strict(text)`, or `error` saying what is wrong with the JSON `what` (e.g.
    "recipe", "rig file") and where."""
    try:
        return loads_strict(text)
    except json.JSONDecodeError as exc:
        message = f"invalid JSON {what}: {exc.msg} at line {exc.lineno} column {exc.colno}"
        raise error([{"loc": [], "msg": message, "type": "json_invalid"}]) from None
    except (ValueError, UnicodeDecodeError) as exc:  # duplicate key, bad encoding
        message = f"invalid JSON {what}: {exc}"
        raise error([{"loc": [], "msg": message, "type": "json_invalid"}]) from None


# --------------------------------------------------------------------------- refusals


def _resolve(annotation: Any) -> Any:
    """Drop Annotated and Optional wrappers."""
    while typing.get_origin(annotation) is Annotated:
        annotation = typing.get_args(annotation)[0]
    if typing.get_origin(annotation) in (Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return _resolve(args[0])
    return annotation


def _tagged_members(annotation: Any) -> dict[str, type[BaseModel]] | None:
    """The members by tag of a tagged union (``Annotated[A | B, Field(discriminator=...)]``,
    as a recipe's steps and a rig's faults are), or None for any other annotation."""
    discriminator = None
    while typing.get_origin(annotation) is Annotated:
        annotation, *meta = typing.get_args(annotation)
        discriminator = discriminator or next(
            (m.discriminator for m in meta
             if isinstance(m, FieldInfo) and isinstance(m.discriminator, str)), None)
    if discriminator is None or typing.get_origin(annotation) not in (Union, types.UnionType):
        return None
    members: dict[str, type[BaseModel]] = {}
    for member in typing.get_args(annotation):
        if isinstance(member, type) and issubclass(member, BaseModel):
            tag_field = member.model_fields.get(discriminator)
            for tag in typing.get_args(tag_field.annotation) if tag_field else ():
                members[tag] = member
    return members or None


class _Path:
    """pydantic's raw `loc` followed from the model validated: where the union tags are
    (pydantic puts a tagged list item's tag in the location: ``steps, 2, force, force_n``),
    the tagged lists it passes through, and the model it ends in."""

    def __init__(self, root: type[BaseModel] | None, loc: tuple[Any, ...]) -> None:
        self.tags: set[int] = set()  # positions in loc that are a union's tag
        self.lists: list[tuple[str, dict[str, type[BaseModel]]]] = []  # (item word, members)
        self.at_item = False  # loc ends at a tagged list's item
        self.model: type[BaseModel] | None = None  # the model at the end of loc
        if root is None:
            return
        current: Any = root
        name = ""
        for pos, part in enumerate(loc):
            members = _tagged_members(current)
            if members is not None:
                if not (isinstance(part, str) and part in members):
                    return
                self.tags.add(pos)
                current = members[part]
                continue
            current = _resolve(current)
            if isinstance(current, type) and issubclass(current, BaseModel):
                field = current.model_fields.get(part) if isinstance(part, str) else None
                if field is None:
                    return
                name, current = part, field.annotation
            elif typing.get_origin(current) in (list, tuple) and isinstance(part, int):
                current = typing.get_args(current)[0]
                members = _tagged_members(current)
                if members is not None:  # a list's items are named by the list, singular
                    self.lists.append((name[:-1] if name.endswith("s") else name, members))
                    self.at_item = pos == len(loc) - 1
            else:
                return
        current = _resolve(current)
        if isinstance(current, type) and issubclass(current, BaseModel):
            self.model = current


_RANGE_WORDS = {"greater_than": ("more than", "gt"), "greater_than_equal": ("at least", "ge"),
                "less_than": ("less than", "lt"), "less_than_equal": ("at most", "le")}


def _range_message(kind: str, ctx: dict[str, Any], value: Any, loc: tuple[Any, ...]) -> str:
    """'must be at least 1e-07 kg m^2, got -1': the limit with the field's unit."""
    words, key = _RANGE_WORDS[kind]
    name = next((part for part in reversed(loc) if isinstance(part, str)), "")
    unit = unit_of(name)
    limit = ctx.get(key)
    def text(v: Any) -> str:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return repr(v)
        return str(v) if isinstance(v, int) else fmt(v)

    shown, limit_text = text(value), text(limit)
    return f"must be {words} {limit_text}{' ' + unit if unit else ''}, got {shown}"


def readable_errors(errors: list[dict[str, Any]],
                    root: type[BaseModel] | None = None) -> list[dict[str, Any]]:
    """pydantic's errors as ``{loc, msg, type}`` an operator can act on: the union tags of
    tagged lists (a recipe's steps, a rig's faults) dropped from the locations
    (``steps.2.force_n``, ``faults.0.at_s``) and an unknown or missing tag answered with
    the tags allowed, ranges stated with the field's unit ("must be at least 1 N, got
    -5"), unknown fields with the allowed ones. The tagged lists and the models are found
    from `root`, the model validated (without it, only the ranges are reworded). Nothing
    else of the input is echoed (it may hold NaN)."""
    out: list[dict[str, Any]] = []
    for error in errors:
        raw = tuple(error["loc"])
        kind, msg = error["type"], error["msg"]
        path = _Path(root, raw)
        loc = [part for pos, part in enumerate(raw) if pos not in path.tags]
        what, members = path.lists[-1] if path.lists else ("", {})
        expected = ", ".join(members)
        if kind == "union_tag_invalid" and members:
            loc.append("type")
            tag = (error.get("ctx") or {}).get("tag", "")
            msg = f"unknown {what} type {tag!r}; expected one of: {expected}"
        elif kind == "union_tag_not_found" and members:
            loc.append("type")
            msg = f"missing {what} type; expected one of: {expected}"
        elif kind == "model_attributes_type" and path.at_item:
            msg = f"a {what} must be an object with a 'type' field (one of: {expected})"
        elif kind in _RANGE_WORDS and isinstance(error.get("ctx"), dict):
            msg = _range_message(kind, error["ctx"], error.get("input"), raw)
        elif kind == "extra_forbidden":
            model = _Path(root, raw[:-1]).model
            allowed = ", ".join(model.model_fields) if model is not None else ""
            msg = f"unknown field {raw[-1]!r}" + (f"; allowed: {allowed}" if allowed else "")
        out.append({"loc": loc, "msg": msg, "type": kind})
    return out


def refused(exc: ValidationError, root: type[BaseModel]) -> list[dict[str, Any]]:
    """The readable errors of `root`'s validation error `exc`."""
    return readable_errors(exc.errors(include_url=False), root)
