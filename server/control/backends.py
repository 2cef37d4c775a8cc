"""The rig backend `--io` names: the one place that knows which backends there are.

The control process builds its backend here once and holds it for its life; from then
on nothing asks which backend it is (`controller.rig_backend`).
"""

from __future__ import annotations

from tribo.controller.rig_backend import RigBackend
from tribo.controller.sim import SimulatedBackend
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.bridge.address import parse_io
from tribo.server.bridge.rig_io import UdpRigIO


def make_backend(io: str, rig: RigConfig, seed: int) -> RigBackend:
    """The backend of `io` for `rig`, configured and not yet open: "sim" the simulated rig
    in process (a session without a seed seeded by `seed`), a bridge's udp:// URL
    (`server.bridge.address.parse_io`) a `UdpRigIO` whose link is down until its first
    session. ValueError for anything else."""
    address = parse_io(io)
    if address is None:
        return SimulatedBackend(rig, seed)
    return UdpRigIO(address.host, address.port, rig, connect=False, **address.options())
