"""The run records: a store write that fails is logged and the rest of the record still
goes in; the run ends in its record and the console goes on."""

from __future__ import annotations

from tests.server.console.waits import BLIP, wait_ended
from tribo.server.console.runs import RunRecords
from tribo.server.console.state import ConsoleState
from tribo.server.control.messages import RunEvent


def test_a_store_that_fails_once_wedges_nothing(client, monkeypatch):
    """A drain or a results write that raises once: the run still ends in its record, the
    console goes idle and the next run starts."""
    console = client.app.state.console
    failures = {"drain": 1, "results": 1}

    def failing(name, method):
        def wrapped(*args, **kwargs):
            if failures[name]:
                failures[name] -= 1
                raise RuntimeError(f"injected {name} failure")
            return method(*args, **kwargs)
        return wrapped

    recorder = console.runs.recorder
    monkeypatch.setattr(recorder, "drain", failing("drain", recorder.drain))
    monkeypatch.setattr(console.store, "set_results",
                        failing("results", console.store.set_results))
    first = client.post("/api/runs", json={"recipe": BLIP}).json()
    done = wait_ended(client, first["id"])
    assert done["status"] == "completed" and failures == {"drain": 0, "results": 0}
    assert done["samples_lost"] == 0  # the failed drain lost no row: stored at the next one
    nxt = client.post("/api/runs", json={"recipe": BLIP}).json()
    assert wait_ended(client, nxt["id"])["status"] == "completed"


class _Store:
    """What `RunRecords.events` writes, kept."""

    def __init__(self) -> None:
        self.steps: list[int] = []
        self.events: list[dict] = []

    def update_run(self, run_id: int, current_step: int) -> None:
        self.steps.append(current_step)

    def add_events(self, run_id: int, events: list[dict]) -> None:
        self.events.extend(events)


def test_every_run_event_is_a_change_the_live_view_shows():
    """The live stream resends the status (the step, the trip) when the version moves:
    each event of a run moves it, the step started last is the run's step."""
    state, store = ConsoleState(), _Store()
    runs = RunRecords(state, None, store)
    before = state.version
    runs.events([RunEvent(3, 0.5, "step_started", 1, "step 1"),
                 RunEvent(3, 0.6, "note", 1, "a note"),
                 RunEvent(3, 0.9, "step_started", 2, "step 2")])
    assert state.version == before + 3
    assert state.current_step == 2 and store.steps == [2] and len(store.events) == 3
