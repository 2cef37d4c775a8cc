"""What a command runs on: the rig file, a `tribo identify` model.json, the rig behind
--io; each refused (exit 2) with one line per problem, naming the file and the field."""

from __future__ import annotations

from tribo.controller.model import RigModel
from tribo.controller.sim.rig_file import RigConfig, RigConfigError, load_rig
from tribo.server.cli.input import InputError, read_text, refused
from tribo.server.control.pace import parse_pace


def rig_file(path: str | None) -> RigConfig:
    """The rig file (validated, tuning included), or the reference rig."""
    if path is None:
        return load_rig(None)
    try:
        return load_rig(read_text(path, "rig file"))
    except RigConfigError as exc:
        raise refused(path, exc) from None


def model_file(path: str | None, rig: RigConfig) -> RigModel | None:
    """`--model MODEL.json`: the rig model of `rig`'s facts with the measured parameters of
    a `tribo identify` model.json (None without --model: the rig's nominal model)."""
    if path is None:
        return None
    # lazy: commissioning loads the identification's fits (numpy, scipy, numba)
    from tribo.server.headless.commissioning import ModelFileError, read_model

    try:
        return RigModel.build(rig, read_model(path, read_text(path, "model file"), rig))
    except ModelFileError as exc:
        raise InputError(exc.lines) from None


def bridge(io: str, rig: RigConfig, seed: int | None, pace: str | float | None):
    """The rig behind the bridge of `--io` (None for "sim"), connected, its simulated rig
    restarted with `seed` (None: as it is) when it can be; refused (exit 2) when it does
    not answer, does not match the rig file, or is a real rig asked to run off real time."""
    # lazy: the bridge (numpy, the engine's kernels) is loaded by the commands running a rig
    from tribo.server.bridge import BridgeError, connect, parse_io

    address = parse_io(io)
    if address is None:
        return None
    try:
        connected = connect(address, rig, seed)
    except BridgeError as exc:
        raise InputError([f"--io {io}: {exc}"]) from None
    if not connected.can_reset and pace is not None and parse_pace(pace) != 1.0:
        connected.close()
        raise InputError([f"--pace {pace}: the bridge at {address.url} is a real rig (it "
                          "cannot reset): it runs at real time only"])
    return connected
