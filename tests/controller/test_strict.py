"""Strict input: duplicate keys refused, and refusals worded from the model validated, for
any model with tagged lists (not only a recipe's steps and a rig's faults)."""

from __future__ import annotations

import json
from typing import Annotated, Literal

import pytest
from pydantic import Field, ValidationError

from tribo.controller.strict import (
    FormatError,
    StrictModel,
    loads_strict,
    parse_json,
    readable_errors,
    refused,
)


class Gear(StrictModel):
    type: Literal["gear"]
    teeth: int = Field(..., ge=6)


class Belt(StrictModel):
    type: Literal["belt"]
    length_mm: float = Field(..., gt=0)


class Drive(StrictModel):
    parts: list[Annotated[Gear | Belt, Field(discriminator="type")]]
    ratio: float | None = Field(None, ge=1)


def errors_of(body: object, root: type[StrictModel] | None = Drive) -> list[dict]:
    with pytest.raises(ValidationError) as info:
        Drive.model_validate(body)
    return readable_errors(info.value.errors(include_url=False), root)


def test_a_tagged_lists_tag_leaves_the_location_and_its_unit_is_said():
    (error,) = errors_of({"parts": [{"type": "gear", "teeth": 12},
                                    {"type": "belt", "length_mm": -3}]})
    assert error == {"loc": ["parts", 1, "length_mm"], "type": "greater_than",
                     "msg": "must be more than 0 mm, got -3"}


def test_an_unknown_or_missing_tag_is_answered_with_the_lists_tags():
    unknown, missing, not_object = errors_of({"parts": [{"type": "chain"}, {}, 7]})
    assert unknown["loc"] == ["parts", 0, "type"]
    assert unknown["msg"] == "unknown part type 'chain'; expected one of: gear, belt"
    assert missing["loc"] == ["parts", 1, "type"]
    assert missing["msg"] == "missing part type; expected one of: gear, belt"
    assert not_object["loc"] == ["parts", 2]
    assert not_object["msg"] == "a part must be an object with a 'type' field (one of: gear, belt)"


def test_an_unknown_field_is_answered_with_its_models_fields():
    (error,) = errors_of({"parts": [{"type": "gear", "teeth": 8, "pitch": 2}]})
    assert error["loc"] == ["parts", 0, "pitch"]
    assert error["msg"] == "unknown field 'pitch'; allowed: type, teeth"
    (error,) = errors_of({"parts": [], "gears": 1})
    assert error["msg"] == "unknown field 'gears'; allowed: parts, ratio"


def test_without_the_model_only_ranges_are_reworded():
    tag, bound = errors_of({"parts": [{"type": "chain"}], "ratio": 0.5}, root=None)
    assert tag["loc"] == ["parts", 0] and tag["type"] == "union_tag_invalid"
    assert bound == {"loc": ["ratio"], "msg": "must be at least 1, got 0.5",
                     "type": "greater_than_equal"}


def test_refused_is_readable_errors_of_the_exception():
    with pytest.raises(ValidationError) as info:
        Drive.model_validate({"parts": [{"type": "gear", "teeth": 3}]})
    assert refused(info.value, Drive) == [{"loc": ["parts", 0, "teeth"], "type":
                                           "greater_than_equal",
                                           "msg": "must be at least 6, got 3"}]


def test_a_key_given_twice_is_refused_naming_it():
    with pytest.raises(ValueError, match="duplicate key 'teeth'"):
        loads_strict('{"parts": [{"type": "gear", "teeth": 8, "teeth": 9}]}')
    assert loads_strict('{"a": [1, {"b": 2}]}') == {"a": [1, {"b": 2}]}


class DriveFileError(FormatError):
    pass


@pytest.mark.parametrize("text, needle", [
    ('{"parts": [', "invalid JSON drive file: Expecting value at line 1 column 12"),
    ('{"ratio": 1, "ratio": 2}', "invalid JSON drive file: duplicate key 'ratio'"),
    (b"\xff", "invalid JSON drive file: "),
])
def test_bad_json_is_one_error_at_the_top(text, needle):
    with pytest.raises(DriveFileError) as info:
        parse_json(text, DriveFileError, "drive file")
    (error,) = info.value.errors
    assert error["loc"] == [] and error["type"] == "json_invalid"
    assert error["msg"].startswith(needle)
    assert str(info.value) == error["msg"]
    json.dumps(info.value.errors)
