"""Accounts in the store: unique names, tokens and sessions by digest only, the last admin
kept, removal taking sessions and tokens along."""

from __future__ import annotations

from datetime import timedelta

import pytest
import sqlalchemy as sa

from tribo.server.storage.accounts import Accounts
from tribo.server.storage.errors import Conflict, NotFound
from tribo.server.storage.models import LoginSession
from tribo.server.storage.types import utcnow


@pytest.fixture
def accounts(store):
    return Accounts(store.engine)


def test_names_are_unique_and_checked(accounts):
    accounts.add_user("ada", "admin", None)
    with pytest.raises(Conflict, match="exists already"):
        accounts.add_user("ada", "viewer", None)
    for bad in ("", "-ada", "a b", "x" * 65, "ä"):
        with pytest.raises(ValueError, match="1 to 64 characters"):
            accounts.add_user(bad, "viewer", None)
    assert [u["name"] for u in accounts.list_users()] == ["ada"]
    assert accounts.has_users() and accounts.count_admins() == 1


def test_a_token_authenticates_until_revoked_and_only_its_digest_is_stored(accounts, store):
    accounts.add_user("otto", "operator", None)
    record, secret = accounts.create_token("otto", "robot", "ada")
    user, token_id = accounts.token_owner(secret)
    assert (user["name"], user["role"], token_id) == ("otto", "operator", record["id"])
    with store.engine.connect() as conn:
        stored = conn.execute(sa.text("SELECT token_hash FROM api_tokens")).scalar()
    assert secret not in stored and len(stored) == 64
    accounts.revoke_token(record["id"])
    assert accounts.token_owner(secret) is None
    assert accounts.revoke_token(record["id"])["revoked_at"] is not None  # again: no change
    with pytest.raises(NotFound):
        accounts.revoke_token(999)
    with pytest.raises(NotFound):
        accounts.create_token("nobody")


def test_a_session_ends_when_it_expires_or_is_closed(accounts, store):
    user = accounts.add_user("vera", "viewer", None)
    secret = accounts.open_session(user["id"], 3600)
    assert accounts.session_owner(secret)["name"] == "vera"
    assert accounts.session_owner("not a session") is None
    with store.engine.begin() as conn:
        conn.execute(sa.update(LoginSession).values(expires_at=utcnow() - timedelta(seconds=1)))
    assert accounts.session_owner(secret) is None
    again = accounts.open_session(user["id"], 3600)  # purges the expired one on the way
    with store.engine.connect() as conn:
        assert conn.execute(sa.text("SELECT count(*) FROM login_sessions")).scalar() == 1
    accounts.close_session(again)
    assert accounts.session_owner(again) is None


def test_removing_an_account_takes_its_sessions_and_tokens_but_keeps_the_last_admin(accounts):
    ada = accounts.add_user("ada", "admin", None)
    otto = accounts.add_user("otto", "operator", None)
    secret = accounts.open_session(otto["id"], 3600)
    _, token = accounts.create_token("otto")
    with pytest.raises(Conflict, match="last admin"):
        accounts.remove_user("ada")
    accounts.remove_user("otto")
    assert accounts.session_owner(secret) is None and accounts.token_owner(token) is None
    assert accounts.list_tokens() == []
    assert accounts.remove_user("ada")["id"] == ada["id"]  # alone: may go (local mode again)
    assert not accounts.has_users()
    with pytest.raises(NotFound):
        accounts.remove_user("ada")


@pytest.mark.parametrize("label", ["x\u202egpj.exe", "\u009b31m", "a\x1bb", "zero\u200bwidth",
                                   "a" * 201])
def test_a_token_label_follows_the_text_rule(accounts, label):
    """The label `tribo token list` prints to a terminal: no control or format characters
    (the API's rule, `controller.text`), at most 200 characters."""
    accounts.add_user("otto", "operator", None)
    with pytest.raises(ValueError, match="label"):
        accounts.create_token("otto", label)
    assert accounts.list_tokens() == []
    record, _ = accounts.create_token("otto", "CI · Kranjčević 摩擦")
    assert record["label"] == "CI · Kranjčević 摩擦"
