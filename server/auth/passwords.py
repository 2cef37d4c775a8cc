"""Passwords: hashed with argon2id (argon2-cffi, RFC 9106's low-memory profile: 64 MiB,
3 passes, 4 lanes), never stored or logged in clear."""

from __future__ import annotations

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

MIN_PASSWORD_LENGTH = 8
"""NIST SP 800-63B's minimum for a password the user chose."""
MAX_PASSWORD_LENGTH = 1024
"""Longer bodies are refused before hashing, so a request cannot make the server hash
megabytes."""

_hasher = PasswordHasher()
_DUMMY = _hasher.hash("a password nobody has")


def password_problem(password: str) -> str | None:
    """What is wrong with a new password (None: acceptable)."""
    if len(password) < MIN_PASSWORD_LENGTH:
        return f"at least {MIN_PASSWORD_LENGTH} characters"
    if len(password) > MAX_PASSWORD_LENGTH:
        return f"at most {MAX_PASSWORD_LENGTH} characters"
    return None


def hash_password(password: str) -> str:
    """The PHC string of `password` (salted: two hashes of one password differ)."""
    return _hasher.hash(password)


def verify_password(password_hash: str | None, password: str) -> bool:
    """Whether `password` matches; an account without a password (None) never matches,
    and costs as long as one that has one, so a login does not tell which names exist."""
    if len(password) > MAX_PASSWORD_LENGTH:
        return False
    try:
        return _hasher.verify(password_hash or _DUMMY, password) and password_hash is not None
    except (VerificationError, InvalidHashError):
        return False
