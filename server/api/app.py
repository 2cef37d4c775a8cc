"""The console's HTTP application: the REST API, the live stream, the 3D view's relay and
the dashboard, around one `Console`."""

from __future__ import annotations

import gc
import logging
import sys
from contextlib import asynccontextmanager

import anyio.to_thread
from fastapi import FastAPI

from tribo.controller.recipe import Recipe
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.api.account_models import LoginIn, TokenIn, UserIn
from tribo.server.api.admission import API_CONCURRENCY, Admission
from tribo.server.api.audit_trail import AuditMiddleware
from tribo.server.api.dashboard import mount_web
from tribo.server.api.docs import install_docs
from tribo.server.api.errors import install_handlers
from tribo.server.api.models import ErrorMessage, RunCreate, SimFaultsIn, ValidationErrors
from tribo.server.api.openapi import install
from tribo.server.api.routes import (
    accounts,
    audit,
    compare,
    estop,
    interlocks,
    recipes,
    reports,
    results,
    rig_config,
    rig_models,
    robustness,
    runs,
    sim_faults,
    state,
)
from tribo.server.api.routes import auth as auth_routes
from tribo.server.api.security import SecurityMiddleware
from tribo.server.auth.authenticator import Authenticator
from tribo.server.auth.config import AuthConfig
from tribo.server.auth.guard import VIEWER
from tribo.server.auth.ws_watch import CredentialWatch
from tribo.server.console.supervisor import Console
from tribo.server.live.stream import LiveStream
from tribo.server.live.stream import router as live_router
from tribo.server.report.pool import REPORT_WORKERS, ReportPool
from tribo.server.storage import Store
from tribo.server.storage.accounts import Accounts
from tribo.server.storage.audit import AuditLog
from tribo.server.view.rig_view import RigView
from tribo.server.view.viser_relay import viser_router

log = logging.getLogger("tribo.app")

DESCRIPTION = ("Operator console of a servo-controlled pin-on-disk tribometer (simulated rig). "
               "Recipes are validated before they run; runs execute one at a time in queue "
               "order; every sample is stored and downloadable. Refusals: 422 names each "
               "field and its limit, 404 an unknown id or path, 405 a method the path does "
               "not take (its `Allow` lists those it does), 409 a conflicting state.")
SWITCH_INTERVAL_S = 0.001
"""How long a thread holds the interpreter while another waits (Python's default 5 ms):
the event loop waits at most about this long for each turn behind a busy thread."""


def _start_view(console: Console) -> RigView:
    """The 3D view of `console`'s rig, its update thread running."""
    view = RigView(console.host.latest_sample, lambda: console.rig_setup.rig)
    try:
        view.start()
    except BaseException:
        view.stop()
        raise
    return view


def create_app(store: Store, rig: RigConfig, pace: str | float = "realtime",
               io: str = "sim", auth: AuthConfig | None = None,
               report_workers: int = REPORT_WORKERS, api_concurrency: int = API_CONCURRENCY
               ) -> FastAPI:
    """The console on `rig` at `pace`, its rig I/O `io`: "sim" or a bridge's udp:// URL;
    `auth`: how it authenticates (default: loopback only, the local mode while no account
    exists); `report_workers`: reports and bundles built at once (REPORT_WORKERS);
    `api_concurrency`: requests handled at once, and threads of the synchronous routes
    (API_CONCURRENCY; AnyIO's default of 40 threads would put a storm's 40 on the
    interpreter lock the event loop needs)."""
    auth = auth or AuthConfig()
    console = Console(store, rig, pace, io)
    report_pool = ReportPool(store, workers=report_workers)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        anyio.to_thread.current_default_thread_limiter().total_tokens = api_concurrency
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        store.upgrade()
        console.start()
        try:  # whatever fails in start-up, what was started is stopped again
            gc.collect()
            gc.freeze()  # what start-up built stays out of the collector's scans (shorter pauses)
            app.state.live = LiveStream(console)
            app.state.live.start()
            try:
                app.state.rig_view, app.state.rig_view_missing = _start_view(console), None
            except Exception as exc:  # the console works without its 3D view
                app.state.rig_view, app.state.rig_view_missing = None, f"no 3D view: {exc}"
                log.error("the console runs without its 3D view: %s", exc)
            try:
                yield
            finally:
                if app.state.rig_view is not None:
                    app.state.rig_view.stop()  # before the console: its thread reads the ring
                await app.state.live.stop()
        finally:
            console.stop()
            report_pool.close()

    app = FastAPI(title="tribo console", version="0.2.0", lifespan=lifespan,
                  description=DESCRIPTION, docs_url=None, redoc_url=None)  # /docs: install_docs
    app.state.console = console
    app.state.rig_view, app.state.rig_view_missing = None, "the console has not started"
    app.state.reports = report_pool
    app.state.auth = Authenticator(Accounts(store.engine), auth)
    app.state.audit = AuditLog(store.engine, store.rig_name)
    install_handlers(app)
    for module in (state, rig_config, rig_models, robustness, estop, interlocks, recipes, runs,
                   results, compare, reports, sim_faults, auth_routes, accounts, audit):
        app.include_router(module.router)
    app.include_router(live_router, dependencies=[VIEWER])
    app.include_router(viser_router(lambda: app.state.rig_view.port,
                                    info=lambda: app.state.rig_view.info(),
                                    get_key=lambda: app.state.rig_view.key,
                                    unavailable=lambda: app.state.rig_view_missing),
                       dependencies=[VIEWER])
    app.add_middleware(CredentialWatch)
    app.add_middleware(AuditMiddleware, audit=app.state.audit)
    app.add_middleware(Admission, limit=api_concurrency)  # the E-STOP never waits for a place
    app.add_middleware(SecurityMiddleware, allowed_hosts=auth.allowed_hosts)  # outermost
    install(app, [Recipe, RigConfig, RunCreate, SimFaultsIn, ErrorMessage, ValidationErrors,
                  LoginIn, UserIn, TokenIn])
    install_docs(app)  # Swagger UI from npm, no CDN (before mount_web: its / takes all)
    mount_web(app)  # last: the dashboard at / must not shadow /api, /ws or /viser
    return app
