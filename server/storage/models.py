"""The console's tables, as SQLAlchemy 2 typed ORM models (the schema Alembic migrates to)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from tribo.controller.lifecycle import RunStatus
from tribo.server.auth.roles import Role
from tribo.server.storage.types import JSONDoc, LenientJSONDoc, UTCDateTime, utcnow

# Every constraint and index gets a deterministic name: SQLite's batch migrations
# (copy-and-move tables) can only drop or alter a constraint that has one.
NAMING_CONVENTION = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

STATUS_CHECK = "status IN ({})".format(", ".join(f"'{s.value}'" for s in RunStatus))
ROLES = tuple(r.value for r in Role)
ROLE_CHECK = "role IN ({})".format(", ".join(f"'{r}'" for r in ROLES))
DEFAULT_RIG_NAME = "default"
"""The rig a console serves when `tribo serve --rig-name` names none (and the one rows
stored before rigs had names belong to)."""
RIG_NAME_LENGTH = 64
ALL_RIGS = "*"
"""`rig_name=ALL_RIGS` lists or counts every rig's rows (never a valid rig name)."""


class Base(DeclarativeBase):
    metadata = sa.MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {
        datetime: UTCDateTime(),
        dict[str, Any]: JSONDoc(),
    }


class Recipe(Base):
    """A named recipe the operator can queue; its body is the recipe JSON itself."""

    __tablename__ = "recipes"
    __table_args__ = (sa.UniqueConstraint("name"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(sa.String(200))
    body: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)


class Run(Base):
    """One execution of a recipe: its place in the queue and its life. Its documents (the
    recipe, rig and tuning snapshots, the end summary) are in `RunDocument`, so that the
    queue's rows stay small: an emergency stop clears thousands of them in one cheap
    statement, whatever their recipes weigh."""

    __tablename__ = "runs"
    __table_args__ = (
        sa.CheckConstraint(STATUS_CHECK, name="status"),
        {"sqlite_autoincrement": True},
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    rig_name: Mapped[str] = mapped_column(sa.String(RIG_NAME_LENGTH), index=True,
                                          server_default=DEFAULT_RIG_NAME)
    """The rig (the console) that queued and runs it: each console works its own queue."""
    status: Mapped[str] = mapped_column(sa.String(16), index=True)
    recipe_id: Mapped[int | None] = mapped_column(
        sa.ForeignKey("recipes.id", ondelete="SET NULL"), index=True)
    seed: Mapped[int] = mapped_column(sa.BigInteger)
    queue_position: Mapped[int | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    ended_at: Mapped[datetime | None]
    reason: Mapped[str | None] = mapped_column(sa.Text)
    current_step: Mapped[int | None]
    estimated_duration_s: Mapped[float | None] = mapped_column(sa.Double)
    samples_lost: Mapped[int | None] = mapped_column(sa.BigInteger)
    """Rows the run wrote that the store does not hold (None until the run ended, and for a
    run that never started; 0: every sample stored)."""
    model_version_id: Mapped[int | None] = mapped_column(index=True)
    """The rig-model version its controllers were tuned from (None: the nominal model).
    Versions are never deleted, so this needs no foreign key (and runs and versions do not
    refer to each other in a cycle)."""
    queued_by: Mapped[str | None] = mapped_column(sa.String(200))
    """Who queued it: an account (`otto`), its API token (`otto (token 3)`) or `local`."""
    stopped_by: Mapped[str | None] = mapped_column(sa.String(200))
    """Who aborted, cancelled or emergency-stopped it (None: it ended by itself)."""
    documents: Mapped[RunDocument] = relationship(lazy="joined", cascade="all, delete-orphan",
                                                  passive_deletes=True)


class RunDocument(Base):
    """A run's own copies: editing or deleting the recipe later changes nothing about what
    was run."""

    __tablename__ = "run_documents"

    run_id: Mapped[int] = mapped_column(
        sa.ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True, autoincrement=False)
    recipe_snapshot: Mapped[dict[str, Any]]
    rig_snapshot: Mapped[dict[str, Any]]
    tuning_snapshot: Mapped[dict[str, Any] | None]
    summary: Mapped[dict[str, Any] | None]
    test: Mapped[dict[str, Any] | None] = mapped_column(LenientJSONDoc())
    """The run's test section (`server.api.run_metadata`: the friction pair, the
    environment, the operator, notes, tags); None: none given."""
    search_text: Mapped[str | None] = mapped_column(sa.Text)
    """The recipe's name and the test section's texts, lower-cased, one per line: what the
    history's `q` searches (`server.storage.search`; written with the run)."""
    filter_keys: Mapped[str | None] = mapped_column(sa.Text)
    """The test section's exact keys (`material=...`, `tag=...`, `lubricant=...`),
    lower-cased, between line breaks: what the history's filters match."""
    series: Mapped[dict[str, Any] | None] = mapped_column(LenientJSONDoc())
    """The run's trace decimated for comparisons (`server.results.series.
    comparison_series`), kept once it ended so that comparing long runs reads a few kB
    each instead of their whole traces; None: not made yet."""


class ConsoleEvent(Base):
    """Something that happened to the console rather than to one run: an emergency stop,
    its reset, a control process that exited and was replaced."""

    __tablename__ = "console_events"
    __table_args__ = ({"sqlite_autoincrement": True},)

    id: Mapped[int] = mapped_column(primary_key=True)
    rig_name: Mapped[str] = mapped_column(sa.String(RIG_NAME_LENGTH), index=True,
                                          server_default=DEFAULT_RIG_NAME)
    at: Mapped[datetime] = mapped_column(default=utcnow)
    kind: Mapped[str] = mapped_column(sa.String(64))
    message: Mapped[str] = mapped_column(sa.Text)
    run_id: Mapped[int | None] = mapped_column(sa.ForeignKey("runs.id", ondelete="SET NULL"))
    data: Mapped[dict[str, Any] | None]


class TraceBlock(Base):
    """A block of consecutive trace rows (normally 500 = 1 s at 2 ms), packed as bytes.

    `data` holds column 0 (t_s) as little-endian float64, then columns 1..n_cols-1 as
    little-endian float32, column-major (see server.storage.trace). t0_s/t1_s are the times
    of the first and last rows, so a time window is found without unpacking anything.
    """

    __tablename__ = "trace_blocks"

    run_id: Mapped[int] = mapped_column(
        sa.ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True)
    block_index: Mapped[int] = mapped_column(primary_key=True, autoincrement=False)
    t0_s: Mapped[float] = mapped_column(sa.Double)
    t1_s: Mapped[float] = mapped_column(sa.Double)
    n_rows: Mapped[int]
    n_cols: Mapped[int]
    data: Mapped[bytes] = mapped_column(sa.LargeBinary)


class Event(Base):
    """Something the engine reported during a run (step changes, limits, aborts...)."""

    __tablename__ = "events"
    __table_args__ = (sa.Index(None, "run_id", "t_s"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(sa.ForeignKey("runs.id", ondelete="CASCADE"))
    t_s: Mapped[float] = mapped_column(sa.Double)
    kind: Mapped[str] = mapped_column(sa.String(64))
    step: Mapped[int | None]
    message: Mapped[str] = mapped_column(sa.Text)
    data: Mapped[dict[str, Any] | None]


class Result(Base):
    """A finished run's analysis: per-step figures, the Stribeck points and fit, the profile."""

    __tablename__ = "results"

    run_id: Mapped[int] = mapped_column(
        sa.ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True, autoincrement=False)
    figures: Mapped[Any] = mapped_column(JSONDoc())
    stribeck_points: Mapped[dict[str, Any] | None]
    stribeck_fit: Mapped[dict[str, Any] | None]
    profile: Mapped[dict[str, Any] | None]


class Profile(Base):
    """A disk surface profile recorded on one rig; the newest per rig_key feeds feedforward."""

    __tablename__ = "profiles"
    __table_args__ = (sa.Index(None, "rig_key", "created_at"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    rig_name: Mapped[str] = mapped_column(sa.String(RIG_NAME_LENGTH), index=True,
                                          server_default=DEFAULT_RIG_NAME)
    rig_key: Mapped[str] = mapped_column(sa.String(200))
    run_id: Mapped[int | None] = mapped_column(sa.ForeignKey("runs.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    body: Mapped[dict[str, Any]]


class RigModelVersion(Base):
    """What a commissioning run measured on one rig (`rig_key`, as for profiles): the
    measured parameters (`body`, the model.json document) and the figures they came from.
    The active version of a rig is the one activated last; none activated: nominal."""

    __tablename__ = "rig_model_versions"
    __table_args__ = (sa.Index(None, "rig_key", "activated_at"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    rig_name: Mapped[str] = mapped_column(sa.String(RIG_NAME_LENGTH), index=True,
                                          server_default=DEFAULT_RIG_NAME)
    rig_key: Mapped[str] = mapped_column(sa.String(200))
    run_id: Mapped[int | None] = mapped_column(sa.ForeignKey("runs.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    activated_at: Mapped[datetime | None]
    body: Mapped[dict[str, Any]] = mapped_column(LenientJSONDoc())
    figures: Mapped[dict[str, Any] | None] = mapped_column(LenientJSONDoc())


class User(Base):
    """An account: lab-wide, shared by every rig's console on one database."""

    __tablename__ = "users"
    __table_args__ = (sa.UniqueConstraint("name"), sa.CheckConstraint(ROLE_CHECK, name="role"),
                      {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(sa.String(64))
    role: Mapped[str] = mapped_column(sa.String(16))
    password_hash: Mapped[str | None] = mapped_column(sa.Text)
    """The password's argon2id hash (PHC string); None: the account cannot log in (tokens
    only)."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class ApiToken(Base):
    """A bearer token for automation, acting as its account. Only its SHA-256 is kept."""

    __tablename__ = "api_tokens"
    __table_args__ = (sa.UniqueConstraint("token_hash"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(sa.ForeignKey("users.id", ondelete="CASCADE"),
                                         index=True)
    token_hash: Mapped[str] = mapped_column(sa.String(64))
    label: Mapped[str] = mapped_column(sa.String(200), default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[str | None] = mapped_column(sa.String(200))
    revoked_at: Mapped[datetime | None]


class LoginSession(Base):
    """A browser session: the cookie's SHA-256, its account and when it expires."""

    __tablename__ = "login_sessions"
    __table_args__ = (sa.UniqueConstraint("token_hash"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(sa.ForeignKey("users.id", ondelete="CASCADE"),
                                         index=True)
    token_hash: Mapped[str] = mapped_column(sa.String(64))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime]


class AuditRecord(Base):
    """One state-changing action, as it was asked and answered: never updated, never
    deleted (the store has no method that would)."""

    __tablename__ = "audit_records"
    __table_args__ = (sa.Index(None, "rig_name", "at"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    rig_name: Mapped[str] = mapped_column(sa.String(RIG_NAME_LENGTH))
    at: Mapped[datetime] = mapped_column(default=utcnow)
    actor: Mapped[str] = mapped_column(sa.String(200), index=True)
    """The account's name; `local` for the local mode, `cli` for the command line, the name
    tried for a failed login."""
    via: Mapped[str] = mapped_column(sa.String(16))
    """How it was authenticated: session, token, local, cli or none (a refused login)."""
    token_id: Mapped[int | None]
    source: Mapped[str | None] = mapped_column(sa.String(100))
    """The client's address (None from the command line)."""
    action: Mapped[str] = mapped_column(sa.String(64), index=True)
    target: Mapped[str | None] = mapped_column(sa.String(200))
    status_code: Mapped[int]
    """The answer: 2xx done, otherwise refused (the detail says why)."""
    detail: Mapped[dict[str, Any] | None] = mapped_column(LenientJSONDoc())
