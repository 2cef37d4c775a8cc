"""Rig names (several consoles on one database, each its own queue, models and audit),
who queued and stopped a run, accounts, API tokens, browser sessions and the audit trail.

Rows stored before belong to the rig named "default" (DEFAULT_RIG_NAME).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

RIG_TABLES = ("runs", "console_events", "profiles", "rig_model_versions")


def upgrade() -> None:
    op.create_table(
        "users",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("role", sa.String(length=16), nullable=False),
        sa.Column("password_hash", sa.Text(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint("role IN ('viewer', 'operator', 'admin')",
                           name=op.f("ck_users_role")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_users")),
        sa.UniqueConstraint("name", name=op.f("uq_users_name")),
        sqlite_autoincrement=True,
    )
    for table in ("api_tokens", "login_sessions"):
        extra = ([sa.Column("label", sa.String(length=200), nullable=False),
                  sa.Column("created_by", sa.String(length=200), nullable=True),
                  sa.Column("revoked_at", sa.DateTime(timezone=True), nullable=True)]
                 if table == "api_tokens" else
                 [sa.Column("expires_at", sa.DateTime(timezone=True), nullable=False)])
        op.create_table(
            table,
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("user_id", sa.Integer(), nullable=False),
            sa.Column("token_hash", sa.String(length=64), nullable=False),
            sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
            *extra,
            sa.ForeignKeyConstraint(["user_id"], ["users.id"],
                                    name=op.f(f"fk_{table}_user_id_users"), ondelete="CASCADE"),
            sa.PrimaryKeyConstraint("id", name=op.f(f"pk_{table}")),
            sa.UniqueConstraint("token_hash", name=op.f(f"uq_{table}_token_hash")),
            sqlite_autoincrement=table == "api_tokens",
        )
        op.create_index(op.f(f"ix_{table}_user_id"), table, ["user_id"])
    op.create_table(
        "audit_records",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("rig_name", sa.String(length=64), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("actor", sa.String(length=200), nullable=False),
        sa.Column("via", sa.String(length=16), nullable=False),
        sa.Column("token_id", sa.Integer(), nullable=True),
        sa.Column("source", sa.String(length=100), nullable=True),
        sa.Column("action", sa.String(length=64), nullable=False),
        sa.Column("target", sa.String(length=200), nullable=True),
        sa.Column("status_code", sa.Integer(), nullable=False),
        sa.Column("detail", sa.JSON(none_as_null=True), nullable=True),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_audit_records")),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f("ix_audit_records_action"), "audit_records", ["action"])
    op.create_index(op.f("ix_audit_records_actor"), "audit_records", ["actor"])
    op.create_index(op.f("ix_audit_records_rig_name_at"), "audit_records", ["rig_name", "at"])
    # Plain ALTER TABLE, not a batch copy: SQLite drops a copied table's old version with
    # its foreign keys on, which would cascade into the runs' documents and traces.
    for table in RIG_TABLES:
        op.add_column(table, sa.Column("rig_name", sa.String(length=64), nullable=False,
                                       server_default="default"))
        op.create_index(op.f(f"ix_{table}_rig_name"), table, ["rig_name"])
    op.add_column("runs", sa.Column("queued_by", sa.String(length=200)))
    op.add_column("runs", sa.Column("stopped_by", sa.String(length=200)))


def downgrade() -> None:
    op.drop_column("runs", "stopped_by")
    op.drop_column("runs", "queued_by")
    for table in RIG_TABLES:
        op.drop_index(op.f(f"ix_{table}_rig_name"), table_name=table)
        op.drop_column(table, "rig_name")
    for table in ("audit_records", "login_sessions", "api_tokens", "users"):
        op.drop_table(table)
