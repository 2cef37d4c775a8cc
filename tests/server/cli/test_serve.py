"""`tribo serve`'s connection options: forwarded headers believed only when told, the
limits uvicorn lacks, bad values refused naming the limit."""

from __future__ import annotations

import pytest

from tests.server.cli.console_script import run_tribo as _tribo
from tribo.server.cli.command import build_parser
from tribo.server.cli.serve import _connection_options


def test_serve_believes_no_forwarded_headers_unless_told_and_limits_connections():
    options = _connection_options(build_parser().parse_args(["serve"]))
    assert (options["proxy_headers"], options["forwarded_allow_ips"]) == (False, [])
    assert (options["timeout_keep_alive"], options["h11_max_incomplete_event_size"]) == (
        5.0, 16384)
    assert (options["http"].header_timeout_s, options["http"].max_header_bytes) == (
        10.0, 16384)
    options = _connection_options(build_parser().parse_args([
        "serve", "--forwarded-allow-ips", "127.0.0.1, 10.0.0.0/8", "--timeout-headers", "2.5",
        "--timeout-keep-alive", "1", "--max-header-bytes", "8192"]))
    assert (options["proxy_headers"], options["forwarded_allow_ips"]) == (
        True, ["127.0.0.1", "10.0.0.0/8"])
    assert (options["timeout_keep_alive"], options["http"].header_timeout_s,
            options["http"].max_header_bytes, options["h11_max_incomplete_event_size"]) == (
        1.0, 2.5, 8192, 8192)


@pytest.mark.parametrize(("flag", "value", "says"), [
    ("--forwarded-allow-ips", "proxy.lab", "IP addresses or networks"),
    ("--forwarded-allow-ips", ",", "at least one address"),
    ("--timeout-headers", "0", "0.1 to 3600 s"),
    ("--timeout-keep-alive", "soon", "a duration in seconds"),
    ("--max-header-bytes", "100", "1024 to 1048576"),
])
def test_serve_refuses_bad_connection_options_naming_the_limit(flag, value, says):
    proc = _tribo("serve", flag, value)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert says in proc.stderr
