"""Test helper: a TestClient as if on the console's own machine (a loopback address and
Host), so the console's local mode applies while no account exists."""

from __future__ import annotations

from urllib.parse import urljoin

from fastapi.testclient import TestClient

BASE_URL = "http://127.0.0.1"
ORIGIN = {"origin": BASE_URL}
"""The Origin header a browser on the dashboard sends with a state-changing request."""


class LocalClient(TestClient):
    """Its WebSockets too go to 127.0.0.1 (Starlette's own default Host is `testserver`,
    which the console refuses)."""

    def websocket_connect(self, url: str, *args, **kwargs):
        return super().websocket_connect(urljoin("ws://127.0.0.1", url), *args, **kwargs)


def local_client(app, **kwargs) -> TestClient:
    return LocalClient(app, base_url=BASE_URL, client=("127.0.0.1", 50000), **kwargs)
