"""The console's HTTP API fuzzed against its own OpenAPI document with schemathesis.

`tribo serve --pace fast` runs as a user starts it (`LiveServer`: a subprocess on a free
port, its own database); schemathesis loads the document the server serves at
/openapi.json and sends, over HTTP (the real uvicorn stack), requests generated from it
to every operation of it: schema-valid ones (positive mode: recipes, rig overrides and
runs included, their bodies typed by the real pydantic models in the document's
components Recipe, RigConfig and RunCreate) and schema-invalid ones (negative mode), in
the phases of schemathesis: the document's examples, coverage (deterministic boundary
and near-boundary values of every parameter and body property, missing and unexpected
properties, wrong types, wrong content types, unexpected methods), fuzzing (hypothesis,
MAX_EXAMPLES cases per operation from a fixed seed) and the stateful phase (scenarios
chaining calls along the links schemathesis infers from the document: a recipe saved,
then read, changed and deleted; a run queued, then aborted and its results read; a
token created, then revoked).

In two modes, each its own server: the network mode (accounts exist; the fuzzer sends an
admin's token, which its own DELETEs cannot end: `protect`) and the local mode (no
account; the fuzzer, on the console's machine, sends no credentials; an account it adds
is removed at once, so the mode lasts: `keep_local_mode`).

Every response must conform to the document: no 5xx, a documented status code and
content type, a body matching the documented schema, a schema-invalid request refused, a
method the document does not list answered 405 with Allow (unsupported_method), nothing
a successful DELETE removed found again (use_after_free, stateful), and in the network
mode every operation that declares security refusing a request without credentials and
one with invalid ones (ignored_auth). Nothing is excluded: the emergency stop and its
reset are fuzzed like the rest (in document order, before any run is queued) and once
more in the network mode when the fuzzed runs are queued and one is active; a latched
E-STOP makes queueing a run answer 409 until a reset, which the document declares.

The failures are collected (one example of each distinct failure, with a curl command
that reproduces it) rather than raised from the first failing case, so that one run
lists them all: the test fails at the end with the list, and also when the server is not
healthy afterwards or wrote a traceback to its log.

Deterministic: the requests are a function of SEED, MAX_EXAMPLES and STATEFUL_SCENARIOS
only (no example database, so no replay of an earlier run's failures; nothing is
shrunk). The server's answers may depend on timing (a run queued by one case is queued,
running or ended when a later case asks for it), but every such answer is one the
document declares, so the verdict does not. TRIBO_FUZZ_SEED, TRIBO_FUZZ_EXAMPLES and
TRIBO_FUZZ_SCENARIOS override them to explore (the suite runs 30 cases per operation and 15
scenarios per mode; the hostile tester's pass ran about 100 and 40).
"""

from __future__ import annotations

import collections
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import hypothesis
import hypothesis.errors
import pytest
import requests
import schemathesis
import sqlalchemy as sa
from schemathesis.checks import not_a_server_error
from schemathesis.errors import FailureGroup
from schemathesis.openapi.checks import UseAfterFree
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    ignored_auth,
    negative_data_rejection,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
    unsupported_method,
    use_after_free,
)

from tests.liveserver import LiveServer, db_url
from tests.waiting import wait_for
from tribo.server.storage import Store
from tribo.server.storage.accounts import Accounts
from tribo.server.storage.models import ApiToken

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE = json.loads((ROOT / "examples" / "stribeck-200N.json").read_text())
ENDED = {"completed", "failed", "aborted"}

SEED = int(os.environ.get("TRIBO_FUZZ_SEED", "20240611"))
MAX_EXAMPLES = int(os.environ.get("TRIBO_FUZZ_EXAMPLES", "30"))
"""Fuzzing-phase cases per operation. The coverage phase adds its own deterministic
cases (about 450 to 600 for each body operation), whatever this number. 100: the test
takes about 40 s on an idle 2-core machine (2 minutes when other tests load it)."""
REQUEST_TIMEOUT_S = 60.0
"""Generous: PUT /api/rig/config is answered once the control process runs the new rig."""

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    # the document declares no response headers yet: this holds the ones it will declare
    response_headers_conformance,
    # a negative case answered 2xx. Schemathesis already discounts the negative cases that
    # are not really invalid (an unknown query parameter, which the API ignores; a
    # malformed Content-Type on a request without a body); no false positive otherwise.
    negative_data_rejection,
    # a method the document does not list for a path answers 405 with an Allow header
    unsupported_method,
    # in the stateful phase: what a successful DELETE removed is gone (404) afterwards
    use_after_free,
]
NETWORK_CHECKS = [*CHECKS, ignored_auth]
"""The network mode adds: an operation that declares its security refuses a request
without credentials and one with invalid credentials (schemathesis sends both as probes).
Not in the local mode, where requests from this machine need none by design."""
# Not positive_data_acceptance: the document cannot say everything the console refuses,
# so schema-valid bodies are refused with 422 by design: limits of the current rig
# (rig_limit: force_n above the load-cell range, rpm above the disk's maximum speed),
# rules across fields (ramp_s longer than duration_s, amplitude_rpm above mean_rpm,
# periods / frequency_hz longer than a day, a force step with no touchdown before it,
# exactly one of recipe_id and recipe), an untunable rig, a name with a control or format
# character, an integer-valued float (224.0) where a model is strict about integers; and
# 409 for a recipe name that exists.

BODY_OPERATIONS = {"PUT /api/rig/config", "POST /api/recipes", "POST /api/recipes/validate",
                   "PUT /api/recipes/{recipe_id}", "POST /api/runs"}
"""Operations whose JSON body is typed by a pydantic model in the document."""
ACCEPTING = {"PUT /api/rig/config": 200, "POST /api/recipes": 201,
             "POST /api/recipes/validate": 200}
"""Body operations that must accept some generated schema-valid bodies whatever the
timing. Not POST /api/runs: an E-STOP fuzzed before it may still latch the console (409,
declared) when the rig is slow to report its safe state; not PUT /api/recipes/{id}: it
takes only the id of a saved recipe with a body whose name no other recipe has, which few
cases combine."""
ESTOP_PATHS = r"^/api/estop"
AUTH: dict[str, str] = {}
"""The fuzzer's credentials (an admin's bearer token), set up with the server."""

def _config() -> schemathesis.Config:
    """No generated Authorization or cookie in either mode: the local mode needs none (and
    one that is not valid is refused 401 even there); the network mode sends the admin's
    token itself, which a generated header would only hide from ignored_auth (it takes
    the request's credentials for generated ones, and the 200 they earn for a hole). Its
    own probes send the requests without credentials and with invalid ones."""
    return schemathesis.Config.from_dict({
        "seed": SEED,
        # half of the ids drawn are of records that exist (runs queued by the fuzzing, recipes
        # saved by it), so that the {id} routes answer from every state of a record (cancel a
        # queued run, results of an aborted one, ...), not only 404
        "dictionaries": {"run_ids": {"values": list(range(1, 101))},
                         "recipe_ids": {"values": list(range(1, 9))}},
        "parameters": {"path.run_id": {"dictionary": "run_ids", "probability": 0.5},
                       "path.recipe_id": {"dictionary": "recipe_ids", "probability": 0.5},
                       "body.recipe_id": {"dictionary": "recipe_ids", "probability": 0.5}},
        "generation": {"mode": "all", "database": "none",
                       "with-security-parameters": False},
        # the refusals the document declares (413: a body larger than the console takes);
        # a 5xx is not_a_server_error's to report
        "checks": {"negative_data_rejection": {"expected-statuses": [
            "400", "404", "405", "406", "409", "413", "415", "422", "5xx"]}},
    })


CONFIG = _config()


@dataclass
class Record:
    """What was sent, per operation, and one example of each distinct failure; how the
    fuzzer asks (its credentials, its checks) in one mode."""

    mode: str = "network"
    headers: dict[str, str] = field(default_factory=dict)
    checks: list = field(default_factory=list)
    db_url: str = ""
    stage: str = "document order"
    sent: dict[str, collections.Counter] = field(
        default_factory=lambda: collections.defaultdict(collections.Counter))
    seconds: collections.Counter = field(default_factory=collections.Counter)
    failures: dict[tuple, dict] = field(default_factory=dict)

    def case(self, case, status: int | str, seconds: float) -> None:
        meta = case.meta
        mode = meta.generation.mode.value if meta else "explicit"
        phase = meta.phase.name.value if meta else "explicit"
        self.sent[case.operation.label][(self.stage, phase, mode, status)] += 1
        self.seconds[case.operation.label] += seconds

    def failure(self, case, kind: str, status: int | str, report: str) -> None:
        key = (case.operation.label, kind, status)
        if key in self.failures:
            self.failures[key]["cases"] += 1
        else:
            mode = case.meta.generation.mode.value if case.meta else "explicit"
            self.failures[key] = {"cases": 1, "mode": mode, "stage": self.stage,
                                  "report": report}

    def count(self, label: str, *, mode: str | None = None, status: int | None = None,
              stage: str | None = None) -> int:
        return sum(n for (st, _, m, s), n in self.sent[label].items()
                   if (mode is None or m == mode) and (status is None or s == status)
                   and (stage is None or st == stage))

    def failure_list(self) -> list[str]:
        return [f"[{self.mode} mode] {label}: {kind} (HTTP {status}; {f['cases']} {f['mode']} "
                f"cases, first in {f['stage']})\n{f['report']}"
                for (label, kind, status), f in self.failures.items()]

    def summary(self) -> str:
        lines = [f"{self.mode} mode:"]
        for label, sent in self.sent.items():
            statuses = collections.Counter()
            for (_, _, mode, status), n in sent.items():
                statuses[f"{mode} {status}"] += n
            lines.append(f"{label}: {sum(sent.values())} cases, {self.seconds[label]:.1f} s: "
                         + ", ".join(f"{k} x{n}" for k, n in sorted(statuses.items())))
        return "\n".join(lines)


FUZZ_ADMIN = "fuzz-admin"
FUZZ_TOKEN_ID = 987_654_321
"""The fuzzer's own token's id: one its DELETE /api/tokens/{id} cases will not draw (they
revoke the decoy token 1 and its boundary neighbours instead)."""
STATEFUL_SCENARIOS = int(os.environ.get("TRIBO_FUZZ_SCENARIOS", "15"))
"""Stateful-phase scenarios per mode: each chains up to STATEFUL_STEPS calls along the links
schemathesis infers from the document (POST /api/recipes -> GET, PUT, DELETE
/api/recipes/{recipe_id}; POST /api/runs -> its abort, results, trace; POST /api/tokens ->
DELETE /api/tokens/{token_id}; ...). 40: about 200 chained calls, some 30 s."""
STATEFUL_STEPS = 6
LOCAL_EXAMPLES = max(1, MAX_EXAMPLES // 4)
"""Fuzzing-phase cases per operation in the local mode: the same operations answer as the
network mode's, but for who asks; a quarter of the cases checks that."""


def seed_admin(db_url: str) -> dict[str, str]:
    """An admin account and a token for the fuzzer (so the console is not in its local
    mode, which the fuzzed POST /api/users would end mid-run), and a decoy token 1."""
    store = Store(db_url)
    store.upgrade()
    accounts = Accounts(store.engine)
    accounts.add_user(FUZZ_ADMIN, "admin", None)
    accounts.create_token(FUZZ_ADMIN, "decoy")
    record, secret = accounts.create_token(FUZZ_ADMIN, "the fuzzer")
    with store.engine.begin() as conn:
        conn.execute(sa.update(ApiToken).where(ApiToken.id == record["id"])
                     .values(id=FUZZ_TOKEN_ID))
    store.close()
    return {"authorization": f"Bearer {secret}"}


def seed_records(server: LiveServer, headers: dict[str, str]) -> None:
    """A saved recipe (id 1) and a completed run of it (id 1) with its trace, results and
    Stribeck curve: the coverage phase tries id 1 on every {id} route, so those answer
    200 with a full body too, not only 404."""
    r = server.api("POST", "/api/recipes", json=EXAMPLE, headers=headers)
    assert r.status_code == 201, r.text
    r = server.api("POST", "/api/runs", json={"recipe_id": r.json()["id"], "seed": 1},
                   headers=headers)
    assert r.status_code == 201, r.text
    run_id = r.json()["id"]
    run = wait_for("the seeded run to end",  # 120 s only bounds a hang
                   lambda: server.api("GET", f"/api/runs/{run_id}", headers=headers).json(),
                   lambda got: got["status"] in ENDED, 120)
    assert run["status"] == "completed", run


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """The network mode: accounts exist, the fuzzer sends an admin's token."""
    tmp = tmp_path_factory.mktemp("schemathesis")
    AUTH.update(seed_admin(f"sqlite:///{tmp / 'tribo.db'}"))
    server = LiveServer(tmp, pace="fast")
    try:
        seed_records(server, AUTH)
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def local_live(tmp_path_factory):
    """The local mode: no account, the fuzzer on the console's own machine sends no
    credentials (and acts as its admin)."""
    tmp = tmp_path_factory.mktemp("schemathesis-local")
    server = LiveServer(tmp, pace="fast")
    try:
        assert server.api("GET", "/api/auth/me").json()["local_mode"] is True
        seed_records(server, {})
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def api_schema(live):
    return schemathesis.openapi.from_url(live.url + "/openapi.json", config=CONFIG)


@pytest.fixture(scope="module")
def local_api_schema(local_live):
    return schemathesis.openapi.from_url(local_live.url + "/openapi.json", config=CONFIG)


@pytest.fixture(scope="module")
def record(live):
    return Record("network", AUTH, NETWORK_CHECKS, db_url(live.log_path.parent))


@pytest.fixture(scope="module")
def local_record(local_live):
    return Record("local", {}, CHECKS, db_url(local_live.log_path.parent))


HEALTH_CHECKS = [
    # drawing a deep Recipe or RigConfig body takes longer than hypothesis allows on a
    # 2-core machine where the server's control process runs a queued run flat out on one
    # core (and tests run in parallel on the other)
    hypothesis.HealthCheck.too_slow,
    # schemathesis filters the negative draws that are valid once serialised (e.g. a
    # negated query parameter); an operation with few parameters filters many
    hypothesis.HealthCheck.filter_too_much,
    # a recipe has up to 1000 steps, each one of 7 step models; a rig has 6 nested
    # sections: big draws, by design
    hypothesis.HealthCheck.data_too_large,
    hypothesis.HealthCheck.large_base_example,
]


def protect(case, record: Record) -> None:
    """The fuzzer's own credentials are not its to end: a DELETE of its account or its
    token (which the stateful phase reads from GET /api/users and GET /api/tokens) asks
    for the next one instead, which does not exist (404)."""
    params = case.path_parameters or {}
    if case.method.upper() != "DELETE" or record.mode != "network":
        return
    if params.get("name") == FUZZ_ADMIN:
        params["name"] = FUZZ_ADMIN + "-not"
    if params.get("token_id") == FUZZ_TOKEN_ID:
        params["token_id"] = FUZZ_TOKEN_ID + 1


def keep_local_mode(case, response, record: Record) -> None:
    """In the local mode, an account the fuzzer added is removed again at once: the local
    mode ends while an account exists (every later case would be 401)."""
    if record.mode != "local" or case.operation.label != "POST /api/users" or (
            getattr(response, "status_code", None) != 201):
        return
    store = Store(record.db_url)
    accounts = Accounts(store.engine)
    users = sorted(accounts.list_users(), key=lambda u: u["role"] == "admin")
    for user in users:  # the others first: the last admin may go once it is alone
        accounts.remove_user(user["name"])
    store.close()


def send(case, record: Record):
    """One request to the live server (its response, or the exception it raised)."""
    protect(case, record)
    start = time.monotonic()
    try:
        response = case.call(timeout=REQUEST_TIMEOUT_S, headers=record.headers)
    except requests.RequestException as exc:  # no answer at all: as bad as a 5xx
        record.case(case, type(exc).__name__, time.monotonic() - start)
        record.failure(case, "no response", type(exc).__name__,
                       f"{exc!r}\n\nReproduce with:\n\n    {case.as_curl_command()}")
        return exc
    record.case(case, response.status_code, time.monotonic() - start)
    keep_local_mode(case, response, record)
    return response


CANCEL = "DELETE /api/runs/"
"""DELETE /api/runs/{run_id} cancels a queued run (its summary says so): the run's record
stays, cancelled, with who cancelled it, as every ended run's does. A later GET of it
answering 200 is the documented behaviour, not a use after free."""


def _is_cancelled_run(failure) -> bool:
    return isinstance(failure, UseAfterFree) and failure.free.startswith(CANCEL)


def validate(case, response, record: Record, **kwargs) -> None:
    """The checks of `record`, told the credentials `send` gave (ignored_auth takes them for
    the caller's own, and probes without them and with invalid ones)."""
    try:
        case.validate_response(response, checks=record.checks, headers=record.headers or None,
                               **kwargs)
    except FailureGroup as group:
        for failure in group.exceptions:
            if not _is_cancelled_run(failure):
                record.failure(case, f"{failure.code} {failure.title}",
                               response.status_code, str(group))


def check(case, record: Record) -> None:
    """One generated request: sent to the live server, its response checked."""
    response = send(case, record)
    if not isinstance(response, Exception):
        validate(case, response, record)


SETTINGS = dict(deadline=None,  # a case is an HTTP round trip to a busy server
                database=None,  # no replay of an earlier run's failures
                suppress_health_check=HEALTH_CHECKS)


@hypothesis.settings(max_examples=MAX_EXAMPLES, **SETTINGS)
def check_case(case, record: Record) -> None:
    check(case, record)


@hypothesis.settings(max_examples=LOCAL_EXAMPLES, **SETTINGS)
def check_local_case(case, local_record: Record) -> None:
    check(case, local_record)


schema = schemathesis.pytest.from_fixture("api_schema")
local_schema = schemathesis.pytest.from_fixture("local_api_schema")
fuzz_all = schema.parametrize()(check_case)
fuzz_estop = schema.include(path_regex=ESTOP_PATHS).parametrize()(check_case)
fuzz_local = local_schema.parametrize()(check_local_case)


class NoResponse(Exception):
    """A stateful step got no answer (recorded as a failure; the scenario ends)."""


STATEFUL_SUITES = 5
"""Suites the stateful phase may start to run its STATEFUL_SCENARIOS: hypothesis stops a
suite as flaky when a scenario's choices differ from an earlier one's with the same
prefix, which a live server's changing state causes (a link's source answered 404 the
second time); schemathesis's own engine starts another suite then, as this does."""


def stateful(api_schema, record: Record) -> None:
    """The stateful phase: scenarios chaining calls along the document's inferred links,
    every answer checked (use_after_free among the checks: it needs the chain). As
    schemathesis's engine runs it: generation only (no shrinking, which would replay
    calls against a server that has moved on), every health check off."""
    base = api_schema.as_state_machine()
    scenarios = []

    class Machine(base):  # type: ignore[misc, valid-type]
        def call(self, case, **kwargs):
            response = send(case, record)
            if isinstance(response, Exception):
                raise NoResponse(str(response))
            return response

        def validate_response(self, response, case, additional_checks=None, **kwargs):
            validate(case, response, record, recorder=self.recorder)

        def teardown(self) -> None:
            scenarios.append(1)
            super().teardown()

    record.stage = "stateful"
    for suite in range(STATEFUL_SUITES):
        if len(scenarios) >= STATEFUL_SCENARIOS:
            break
        hypothesis.seed(SEED + suite)(Machine)
        try:
            Machine.run(settings=hypothesis.settings(
                max_examples=STATEFUL_SCENARIOS - len(scenarios),
                stateful_step_count=STATEFUL_STEPS, phases=[hypothesis.Phase.generate],
                deadline=None, database=None, suppress_health_check=list(hypothesis.HealthCheck)))
        except (hypothesis.errors.Flaky, NoResponse):
            pass  # another suite; a missing answer is recorded by `send`
    print(f"[{record.mode} mode] stateful: {len(scenarios)} scenarios")


def verdict(server: LiveServer, api_schema, record: Record) -> list[str]:
    """What went wrong in one mode's run (nothing: an empty list)."""
    print(record.summary())
    problems = []
    operations = {result.ok().label for result in api_schema.get_all_operations()}
    if missing := operations - set(record.sent):
        problems.append(f"operations not exercised: {sorted(missing)}")
    if not sum(record.count(label, stage="stateful") for label in record.sent):
        problems.append("the stateful phase sent nothing")
    for label in sorted(BODY_OPERATIONS):
        positive, negative = (record.count(label, mode=m) for m in ("positive", "negative"))
        if min(positive, negative) < 0.2 * (positive + negative):
            problems.append(f"{label}: {positive} positive, {negative} negative cases")
    for label, status in ACCEPTING.items():
        if not record.count(label, mode="positive", status=status):
            problems.append(f"{label}: no schema-valid body was accepted ({status})")
    unauthenticated = {label: sum(n for (_, _, _, s), n in sent.items() if s == 401)
                       for label, sent in record.sent.items()
                       if label != "POST /api/auth/login"}
    if any(unauthenticated.values()):  # the fuzzer's token (or local mode) must have held
        problems.append(f"401 answers: {unauthenticated}")
    health = server.api("GET", "/api/health")
    if health.status_code != 200 or not health.json()["control_process_alive"]:
        problems.append(f"unhealthy after the fuzzing: {health.status_code} {health.text}")
    server.stop()  # the whole log, its shutdown included (the fixture's stop is then a no-op)
    log = server.log_path.read_text()
    if "Traceback" in log:
        problems.append(f"the server log has a traceback:\n{log[-20000:]}")
    failures = record.failure_list()
    if failures:
        problems.append(f"{len(failures)} distinct failures:\n\n" + "\n\n".join(failures))
    return [f"[{record.mode} mode] {p}" for p in problems]


def _pytest_node_id(request) -> None:
    # schemathesis 4.32's lazy schema reads and renames the test item through the private
    # `Node._nodeid`, which pytest 9.2 no longer has (node ids are `Node._id`)
    if not hasattr(request.node, "_nodeid"):
        request.node._nodeid = request.node.nodeid


def test_every_response_conforms_to_the_openapi_document(request, live, api_schema, record):
    """The network mode: accounts exist and the fuzzer sends an admin's token, which it
    cannot end; every operation also refuses a request without it (ignored_auth)."""
    _pytest_node_id(request)
    fuzz_all(request=request)
    queued = live.api("GET", "/api/runs", params={"status": "queued", "limit": 1},
                      headers=AUTH).json()
    print(f"after the fuzzing in document order: {queued['total']} runs queued, rig "
          f"{live.api('GET', '/api/rig', headers=AUTH).json()['control_state']}")
    record.stage = "the E-STOP again, runs queued"
    fuzz_estop(request=request)
    stateful(api_schema, record)
    problems = verdict(live, api_schema, record)
    assert not problems, "\n\n".join(problems)


def test_every_response_conforms_in_the_local_mode(request, local_live, local_api_schema,
                                                   local_record):
    """The local mode: no account exists, the fuzzer on this machine sends no credentials
    (an account it adds is removed at once, so the mode lasts)."""
    _pytest_node_id(request)
    fuzz_local(request=request)
    stateful(local_api_schema, local_record)
    problems = verdict(local_live, local_api_schema, local_record)
    assert not problems, "\n\n".join(problems)
