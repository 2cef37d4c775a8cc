"""Roles rank viewer < operator < admin; loopback and the Host and Origin rules."""

from __future__ import annotations

import pytest

from tribo.server.api.security import host_allowed, same_origin
from tribo.server.auth.config import is_loopback, split_host
from tribo.server.auth.roles import Role, allows
from tribo.server.auth.secrets import digest, new_secret


def test_each_role_allows_what_the_ones_below_it_do():
    assert allows("admin", "viewer") and allows("operator", "operator")
    assert not allows("viewer", "operator") and not allows(Role.OPERATOR, Role.ADMIN)


@pytest.mark.parametrize("host, expected", [
    ("127.0.0.1", True), ("127.5.0.1", True), ("::1", True), ("[::1]", True),
    ("localhost", True), ("0.0.0.0", False), ("192.168.1.5", False), ("example.org", False),
    ("", False), (None, False)])
def test_loopback(host, expected):
    assert is_loopback(host) is expected


@pytest.mark.parametrize("value, expected", [
    ("Example.ORG:8000", ("example.org", "8000")), ("[::1]:8000", ("::1", "8000")),
    ("rig.lab.", ("rig.lab", "")), ("10.0.0.2", ("10.0.0.2", ""))])
def test_split_host(value, expected):
    assert split_host(value) == expected


def test_host_allowed_takes_any_ip_literal_and_the_configured_names_only():
    names = {"rig1.lab", "localhost"}
    assert host_allowed("10.0.0.2:8000", names) and host_allowed("[fe80::1]:80", names)
    assert host_allowed("RIG1.lab:8000", names) and host_allowed("localhost", names)
    assert not host_allowed("rig1.lab.evil.example", names)
    assert not host_allowed("", names) and not host_allowed(None, names)


@pytest.mark.parametrize("origin, host, scheme, expected", [
    ("http://127.0.0.1:8000", "127.0.0.1:8000", "http", True),
    ("http://rig1.lab", "rig1.lab:80", "http", True),
    ("https://rig1.lab", "rig1.lab", "https", True),  # behind a TLS proxy that says so
    ("https://rig1.lab", "rig1.lab:443", "https", True),
    ("https://rig1.lab", "rig1.lab", "http", False),  # another scheme: another origin
    ("http://rig1.lab", "rig1.lab", "https", False),
    ("https://rig1.lab", "rig1.lab:80", "https", False),
    ("http://127.0.0.1:8001", "127.0.0.1:8000", "http", False),
    ("http://evil.example", "127.0.0.1:8000", "http", False),
    ("null", "127.0.0.1:8000", "http", False), ("file://", "127.0.0.1", "http", False),
    ("http://[", "127.0.0.1", "http", False), ("https://[zz]", "127.0.0.1", "https", False)])
def test_same_origin(origin, host, scheme, expected):
    assert same_origin(origin, host, scheme) is expected


def test_secrets_are_random_and_kept_as_sha256():
    a, b = new_secret("tribo_"), new_secret()
    assert a.startswith("tribo_") and len(a) >= 43 + 6 and a != b
    assert len(digest(a)) == 64 and digest(a) != digest(b) and digest(a) == digest(a)
