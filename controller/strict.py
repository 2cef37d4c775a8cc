"""The strict base model of every rig file, recipe and model field."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """Refuses unknown fields, NaN and infinity, and values of the wrong type (a boolean or
    a string for a number): a typo must never silently fall back or be coerced."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True,
                              strict=True)
