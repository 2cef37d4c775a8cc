"""Which rig model tunes the console's runs: the active version of the current rig.

A version belongs to the rig it was identified on (`rig_key`: a hash of the rig's whole
configuration, as for disk profiles), so changing the rig file (a fact, or the simulated
plant's truth) leaves the new rig on its own active version, or on the nominal model until
one is commissioned and activated. A run is tuned by the version that was active when it
was queued (it was validated against it), and records it.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from tribo.controller.config import ControllerConfig
from tribo.controller.model import MeasuredParameters, RigModel
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.tuning import TuningInfeasibleError, stable_tuning

log = logging.getLogger("tribo.console")


def rig_key(rig: RigConfig) -> str:
    """Which rig a disk profile or a model version belongs to: a hash of its full
    configuration."""
    text = json.dumps(rig.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class ActiveModel:
    """The rig, the stored version active on it (None: nominal), what it measured and the
    model they give."""

    rig: RigConfig
    version: dict[str, Any] | None
    measured: MeasuredParameters
    model: RigModel

    @classmethod
    def of(cls, rig: RigConfig, version: dict[str, Any] | None) -> ActiveModel:
        """`version` (None: nominal) on `rig`; ValueError if its stored body is no longer
        a valid model.json, or was measured with the suspension otherwise fitted."""
        if version is None:
            measured = MeasuredParameters.nominal(rig.suspension.fitted)
        else:
            try:
                measured = MeasuredParameters.model_validate(version["body"])
            except ValidationError as exc:
                error = exc.errors(include_url=False)[0]
                loc = ".".join(str(part) for part in error["loc"])
                raise ValueError(f"rig-model version {version['id']} is not a valid model: "
                                 + (f"{loc}: " if loc else "") + error["msg"]) from None
            if measured.suspension.fitted != rig.suspension.fitted:
                state = "fitted" if measured.suspension.fitted else "not fitted"
                raise ValueError(f"rig-model version {version['id']} was measured with the "
                                 f"suspension {state}: commission the rig as it is")
        return cls(rig, version, measured, RigModel.build(rig, measured))

    @property
    def version_id(self) -> int | None:
        return None if self.version is None else self.version["id"]

    def as_dict(self) -> dict[str, Any]:
        """What the API shows: the version (None: nominal) and the measured parameters."""
        v = self.version
        return {"version_id": self.version_id, "source": self.measured.source,
                "rig_key": rig_key(self.rig), "run_id": v["run_id"] if v else None,
                "created_at": v["created_at"] if v else None,
                "activated_at": v["activated_at"] if v else None,
                "parameters": self.measured.model_dump(mode="json")}


def version_on(rig: RigConfig, version: dict[str, Any]) -> ActiveModel:
    """Stored `version` as a model of the current `rig`: ValueError if it was identified on
    another rig configuration, or (`ActiveModel.of`) its body is no model of this rig."""
    if version["rig_key"] != rig_key(rig):
        raise ValueError(f"rig-model version {version['id']} was identified on another rig "
                         "configuration than the current one")
    return ActiveModel.of(rig, version)


def tuning_refusal(model: RigModel) -> str | None:
    """Why the default controllers cannot be tuned from `model` (None: they can)."""
    try:
        stable_tuning(model, ControllerConfig())
    except TuningInfeasibleError as exc:
        return str(exc)
    return None


def active_model(store: Any, rig: RigConfig) -> ActiveModel:
    """The active version of `rig` from the store. One that no longer builds a model (a
    body of an older format) is logged and the rig falls back to nominal, said so."""
    version = store.active_model_version(rig_key(rig))
    try:
        return ActiveModel.of(rig, version)
    except ValueError as exc:
        log.error("%s: the rig runs on its nominal model", exc)
        return ActiveModel.of(rig, None)
