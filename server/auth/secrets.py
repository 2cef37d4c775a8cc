"""Session cookies and API tokens: 256 random bits each, kept only as their SHA-256.

A fast hash is right here (unlike for passwords): a secret of 256 random bits cannot be
guessed from its digest, and every request is checked against it.
"""

from __future__ import annotations

import hashlib
import secrets

TOKEN_PREFIX = "tribo_"
"""API tokens start with it, so a leaked one is recognisable (and a secret scanner can
find it)."""


def new_secret(prefix: str = "") -> str:
    return prefix + secrets.token_urlsafe(32)


def digest(secret: str) -> str:
    """The stored form of a secret (hex SHA-256)."""
    return hashlib.sha256(secret.encode("utf-8", "surrogatepass")).hexdigest()
