"""Test helper: a console as a networked lab runs it (no local mode), with one account of
each role, a browser session and an API token for each."""

from __future__ import annotations

from dataclasses import dataclass, field

from starlette.websockets import WebSocketDisconnect

from tests.localclient import ORIGIN, local_client
from tests.waiting import wait_until
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.auth.config import SESSION_COOKIE, AuthConfig
from tribo.server.auth.passwords import hash_password
from tribo.server.storage import Store
from tribo.server.storage.accounts import Accounts

PASSWORDS = {"vera": "viewer-password-1", "otto": "operator-password-2",
             "ada": "admin-password-3"}
ROLES = {"vera": "viewer", "otto": "operator", "ada": "admin"}
LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 100},
                                  {"type": "disk_speed", "rpm": 60, "duration_s": 86400}]}
SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 0.5},
                                    {"type": "lift_off"}]}


@dataclass
class Lab:
    client: object
    sessions: dict[str, str] = field(default_factory=dict)
    tokens: dict[str, str] = field(default_factory=dict)

    def session(self, name: str, origin: bool = True) -> dict[str, str]:
        """Headers of a browser logged in as `name` (with the dashboard's Origin)."""
        return {"cookie": f"{SESSION_COOKIE}={self.sessions[name]}", **(ORIGIN if origin
                                                                          else {})}

    def token(self, name: str) -> dict[str, str]:
        return {"authorization": f"Bearer {self.tokens[name]}"}

    def wait_status(self, run_id: int, statuses: set[str], timeout_s: float = 120) -> dict:
        def run() -> dict:
            return self.client.get(f"/api/runs/{run_id}", headers=self.token("vera")).json()

        return wait_until(lambda: (r := run())["status"] in statuses and r, timeout_s,
                          lambda: f"run {run_id} to be {sorted(statuses)} (still "
                          f"{run()['status']})", interval_s=0.02)


def close_code(ws, within_s: float = 60.0) -> int:
    """The close code an open live stream gets from the console within `within_s` (an
    AssertionError when it is still streaming then). Frames come 25 times a second, so
    each read returns soon; the bound is generous, since the credentials are checked
    again only every 2 s."""
    def closed() -> tuple[int] | None:
        try:
            ws.receive_text()
        except WebSocketDisconnect as exc:
            return (exc.code,)
        return None

    return wait_until(closed, within_s, "the live stream closed by the console",
                      interval_s=0)[0]


def open_lab(db_url: str):
    """A context manager: the networked console on `db_url` and its accounts."""
    store = Store(db_url)
    store.upgrade()
    accounts = Accounts(store.engine)
    lab_sessions, lab_tokens = {}, {}
    for name, role in ROLES.items():
        user = accounts.add_user(name, role, hash_password(PASSWORDS[name]))
        lab_sessions[name] = accounts.open_session(user["id"], 3600)
        lab_tokens[name] = accounts.create_token(name, "test")[1]
    app = create_app(store, load_rig(None), "fast", auth=AuthConfig(local_mode=False))

    class _Lab:
        def __enter__(self) -> Lab:
            self.client = local_client(app)
            self.client.__enter__()
            return Lab(self.client, lab_sessions, lab_tokens)

        def __exit__(self, *exc) -> None:
            self.client.__exit__(*exc)

    return _Lab()
