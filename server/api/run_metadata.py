"""A run's test metadata: what was tested, under which conditions, by whom.

The `test` section is separate from the recipe: a recipe is reusable (the same load and
speed programme for many specimens), the test section is this one run's facts. Every field
is optional and none of them changes what the rig does; they are stored with the run,
searched in the history (`GET /api/runs?q=...`), shown on the run page and in its report,
and written with every export. `POST /api/runs {"recipe": ..., "test": {...}}` and `tribo
run ... --test TEST.json` take the same model, `TestMetadata`.

Limits and why:
- names and ids (materials, specimen ids, lubricant, operator): at most TEXT_LENGTH (200)
  characters, the length of the other free names the console keeps (`queued_by`, a token's
  label);
- notes: at most NOTES_LENGTH (4000) characters, about a page, and the only field that may
  hold line breaks and tabs;
- tags: at most MAX_TAGS (20), each 1 to TAG_LENGTH (50) characters without surrounding
  spaces, none repeated (compared ignoring case, as the history's filter compares them);
- no control or format characters (C0 and C1 controls, bidirectional overrides, ...) in
  any field: the one rule of `controller.text` for every free text, recipe names too (they
  would break the CSV and report lines, or make a name read differently from what it is);
- ambient temperature -50 to 150 degC and relative humidity 0 to 100 %: the physical range
  of relative humidity, and a temperature range wider than any laboratory or climatic
  chamber a tribometer stands in, so that only a wrong unit or a typo is refused.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import AfterValidator, Field, field_validator
from pydantic_core import PydanticCustomError

from tribo.controller.strict import StrictModel
from tribo.controller.text import RULE, check_multiline, check_text

TEXT_LENGTH = 200
NOTES_LENGTH = 4000
MAX_TAGS = 20
TAG_LENGTH = 50
MIN_AMBIENT_TEMPERATURE_C = -50.0
MAX_AMBIENT_TEMPERATURE_C = 150.0
DRY = "dry"
"""The `lubricant` of a test run without one."""

def _trimmed(text: str) -> str:
    if text != text.strip():
        raise PydanticCustomError("surrounding_space",
                                  "must not begin or end with a space")
    return text


Text = Annotated[str, Field(min_length=1, max_length=TEXT_LENGTH),
                 AfterValidator(check_text), AfterValidator(_trimmed)]
"""A name or an id: 1 to 200 characters, none `controller.text` refuses, no space around it
(the history's filters match whole values)."""
Tag = Annotated[str, Field(min_length=1, max_length=TAG_LENGTH),
                AfterValidator(check_text), AfterValidator(_trimmed)]


class Part(StrictModel):
    """One body of the friction pair."""

    material: Text | None = Field(None, description="its material, as the lab names it "
                                  "(e.g. AISI 52100 steel, PTFE); default: not recorded")
    id: Text | None = Field(None, description="the lab's identifier of this specimen or disk; "
                            "default: not recorded")


class Ambient(StrictModel):
    """The air around the contact during the test (ASTM G99 asks for both)."""

    temperature_c: float | None = Field(
        None, ge=MIN_AMBIENT_TEMPERATURE_C, le=MAX_AMBIENT_TEMPERATURE_C,
        description="ambient temperature, degC; default: not recorded")
    humidity_pct: float | None = Field(None, ge=0.0, le=100.0,
                                       description="relative humidity, %; default: not "
                                       "recorded")


class TestMetadata(StrictModel):
    """A run's test section: the friction pair, the environment, who ran it and notes.
    Every field is optional (default: not recorded); unknown fields are refused."""

    __test__ = False  # not a pytest test class, whatever its name

    specimen: Part | None = Field(None, description="the pin")
    counterface: Part | None = Field(None, description="the disk")
    lubricant: Text | None = Field(None, description=f"the lubricant, free text; {DRY!r} "
                                   "for a dry test; default: not recorded")
    ambient: Ambient | None = None
    operator: Text | None = Field(None, description="who ran the test; default: the account "
                                  "that queued the run (none in the local mode or from the "
                                  "command line)")
    notes: Annotated[str, Field(min_length=1, max_length=NOTES_LENGTH),
                     AfterValidator(check_multiline)] | None = Field(
        None, description=f"free notes (line breaks and tabs allowed, otherwise {RULE}); "
        "default: none")
    tags: list[Tag] | None = Field(None, max_length=MAX_TAGS,
                                   description="labels to find the run by (e.g. a project or "
                                   "a series), each 1 to 50 characters, none repeated; "
                                   "default: none")

    @field_validator("tags")
    @classmethod
    def _distinct(cls, tags: list[str] | None) -> list[str] | None:
        seen: dict[str, int] = {}
        for i, tag in enumerate(tags or []):
            first = seen.setdefault(tag.lower(), i)
            if first != i:
                raise PydanticCustomError(
                    "duplicate_tag", "tags[{i}] repeats tags[{first}] (tags are compared "
                    "ignoring case)", {"i": i, "first": first})
        return tags

    def stored(self) -> dict[str, Any]:
        """The section as the run keeps it: JSON, the fields given (none left null)."""
        return self.model_dump(mode="json", exclude_none=True)


def with_operator(test: TestMetadata | None, account: str | None) -> TestMetadata | None:
    """`test` with its operator defaulted to `account` (the account that queued the run)
    when it names none; an operator given is kept as given. No account: `test` as it is."""
    if account is None or (test is not None and test.operator is not None):
        return test
    base = test.model_dump(exclude_none=True) if test is not None else {}
    return TestMetadata.model_validate({**base, "operator": account})
