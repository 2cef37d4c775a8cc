"""The run records: a store write that fails is logged and the rest of the record still
goes in; the run ends in its record and the console goes on."""

from __future__ import annotations

from tests.server.console.waits import BLIP, wait_ended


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
