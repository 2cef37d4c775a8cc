"""Passwords: argon2id, salted, never comparable in clear; a missing account costs a
verification too."""

from __future__ import annotations

from tribo.server.auth.passwords import (
    MAX_PASSWORD_LENGTH,
    hash_password,
    password_problem,
    verify_password,
)


def test_a_password_is_hashed_with_argon2id_and_salted():
    a, b = hash_password("correct horse"), hash_password("correct horse")
    assert a.startswith("$argon2id$v=19$m=65536,t=3,p=4$") and a != b
    assert "correct horse" not in a
    assert verify_password(a, "correct horse") and verify_password(b, "correct horse")
    assert not verify_password(a, "correct horsE")


def test_no_hash_a_broken_hash_or_an_oversized_password_never_match():
    assert not verify_password(None, "a password nobody has")
    assert not verify_password("not a hash", "x")
    assert not verify_password(hash_password("x" * 8), "x" * (MAX_PASSWORD_LENGTH + 1))


def test_new_passwords_have_a_length_policy():
    assert password_problem("1234567") == "at least 8 characters"
    assert password_problem("12345678") is None
    assert password_problem("x" * (MAX_PASSWORD_LENGTH + 1)) == "at most 1024 characters"
