"""The trips the latch holds for: the first interlock event since the last reset is the
trip; later ones are counted; the latch's own interlock is named first."""

from __future__ import annotations

from tribo.server.console.trips import Trips, latch_interlock
from tribo.server.control.messages import RunEvent


def _event(name: str, t_s: float, run_id: int = 7) -> RunEvent:
    return RunEvent(run_id, t_s, "interlock", 1, f"interlock {name}: over its limit",
                    {"name": name, "value": 2.5})


def test_a_latch_reason_names_its_interlock_and_nothing_else_does():
    assert latch_interlock("interlock trip (normal_force)") == "normal_force"
    assert latch_interlock("interlock trip ()") is None
    assert latch_interlock("emergency stop") is None
    assert latch_interlock(None) is None


def test_the_first_event_is_the_trip_and_later_ones_are_counted_once():
    trips = Trips()
    trips.tripped_by(_event("normal_force", 1.25))
    trips.tripped_by(_event("disk_speed", 1.5))
    trips.tripped_by(_event("normal_force", 1.75))
    assert trips.trip == {"name": "normal_force", "value": 2.5, "run_id": 7, "t_s": 1.25}
    assert trips.interlock == "interlock normal_force: over its limit"
    assert trips.tripped("interlock trip (normal_force)") == ["normal_force", "disk_speed"]
    # a latch naming an interlock no event described comes first
    assert trips.tripped("interlock trip (rig_io)") == ["rig_io", "normal_force", "disk_speed"]
    trips.latched_idle("interlock trip (rig_io)")  # a trip text is kept, not replaced
    assert trips.interlock == "interlock normal_force: over its limit"
    trips.clear()
    assert (trips.trip, trips.interlock, trips.tripped(None)) == (None, None, [])
    trips.latched_idle("interlock trip (rig_io)")
    assert trips.interlock == "interlock trip (rig_io)"
