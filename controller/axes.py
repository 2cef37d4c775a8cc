"""The rig's axes and sensors as a trip names what it leaves untrusted.

One definition for the interlocks (which name them in a trip), the safe stop (which does
without them) and the engine (which switches off a drive it can no longer steer): here,
below all three, so that none of them imports another for a name.
"""

from __future__ import annotations

__all__ = ["DISK", "LOAD_CELL", "VERTICAL", "VERTICAL_ENCODER"]

LOAD_CELL = "load_cell"
VERTICAL = "vertical"
VERTICAL_ENCODER = "vertical_encoder"
DISK = "disk"
"""What a trip can leave untrusted: the load cell; the vertical axis (its drive: switched
off); the vertical encoder alone (the safe stop lifts by the load cell under a torque
command, then switches the drive off; with the load cell untrusted too, off at once); the
disk axis (its encoders or its drive: switched off)."""
