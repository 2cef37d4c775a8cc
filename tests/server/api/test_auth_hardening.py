"""Holes a hostile tester found in the accounts and the HTTP rules, each closed: the last
admin removed by two admins removing each other at once, refusals of requests with valid
credentials missing from the audit trail, X-Forwarded-For trusted from loopback (the login
throttle escaped, the audit's source spoofed), connections that never finish their headers
held open for ever."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

from controller.recipe import load_rig
from server.api.app import create_app
from server.auth.config import AuthConfig
from server.storage import Store
from server.storage.accounts import Accounts
from tests.localclient import local_client

ROUNDS = 10
"""Rounds of two admins removing each other: the tester saw both succeed 10 times in 10."""


# --- the last admin, under concurrency ----------------------------------------------------
def _remove(client, start: threading.Barrier, headers: dict, name: str) -> int:
    start.wait()
    return client.delete(f"/api/users/{name}", headers=headers).status_code


def test_two_admins_removing_each_other_at_once_leave_one(db_url):
    store = Store(db_url)
    store.upgrade()
    accounts = Accounts(store.engine)
    accounts.add_user("vera", "viewer", None)
    app = create_app(store, load_rig(None), "fast", auth=AuthConfig(local_mode=False))
    outcomes, survivor = [], None
    with local_client(app) as client, ThreadPoolExecutor(2) as pool:
        for i in range(ROUNDS):
            a, b = f"a{i}", f"b{i}"
            tokens = {}
            for name in (a, b):
                accounts.add_user(name, "admin", None)
                tokens[name] = {"authorization": f"Bearer {accounts.create_token(name)[1]}"}
            if survivor is not None:  # a and b are the only admins now
                accounts.remove_user(survivor)
            assert accounts.count_admins() == 2
            start = threading.Barrier(2)
            statuses = sorted(f.result() for f in [
                pool.submit(_remove, client, start, tokens[a], b),
                pool.submit(_remove, client, start, tokens[b], a)])
            names = {u["name"] for u in accounts.list_users() if u["role"] == "admin"}
            outcomes.append((statuses, names))
            # one removal is done; the other is refused: the last admin (409), or its
            # token died with its account before it was checked (401)
            assert statuses in ([200, 401], [200, 409]), outcomes
            assert len(names) == 1, outcomes
            survivor = names.pop()
    store.close()
