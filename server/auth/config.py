"""How a console authenticates, as `tribo serve` sets it up."""

from __future__ import annotations

import ipaddress
import socket
from dataclasses import dataclass, field

SESSION_TTL_S = 12 * 3600.0
"""A browser session lasts a working day, then the operator logs in again."""
SESSION_COOKIE = "tribo_session"


def is_loopback(host: str | None) -> bool:
    """Whether `host` (an address or `localhost`) is this machine's loopback."""
    if not host:
        return False
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def split_host(value: str) -> tuple[str, str]:
    """(name, port) of a Host header or an origin's netloc; the name lower-case."""
    value = value.strip().lower()
    if value.startswith("["):
        name, _, rest = value[1:].partition("]")
        return name, rest.lstrip(":")
    name, sep, port = value.rpartition(":")
    if sep and port.isdigit():
        return name.rstrip("."), port
    return value.rstrip("."), ""


def machine_names() -> frozenset[str]:
    """The names this machine answers to by default: localhost, its host name and FQDN."""
    names = {"localhost", socket.gethostname(), socket.getfqdn()}
    return frozenset(n.lower().rstrip(".") for n in names if n)


@dataclass(frozen=True)
class AuthConfig:
    local_mode: bool = True
    """The console listens on loopback only: while no account exists, requests from this
    machine act as an admin (the local mode). False on any other address."""
    allowed_hosts: frozenset[str] = field(default_factory=machine_names)
    """The names the Host header may carry (besides any IP address literal, which DNS
    rebinding cannot use)."""
    session_ttl_s: float = SESSION_TTL_S
    secure_cookies: bool = False
    """Mark the session cookie Secure (the console is served over TLS)."""
