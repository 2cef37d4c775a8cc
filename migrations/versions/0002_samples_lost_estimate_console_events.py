"""Runs keep their estimated duration and how many samples were lost; their documents move
to run_documents (small queue rows: clearing thousands is one cheap statement); console
events.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-15
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

DOCUMENTS = ("recipe_snapshot", "rig_snapshot", "tuning_snapshot", "summary")


def upgrade() -> None:
    op.create_table(
        "run_documents",
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("recipe_snapshot", sa.JSON(none_as_null=True), nullable=False),
        sa.Column("rig_snapshot", sa.JSON(none_as_null=True), nullable=False),
        sa.Column("tuning_snapshot", sa.JSON(none_as_null=True), nullable=True),
        sa.Column("summary", sa.JSON(none_as_null=True), nullable=True),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"],
                                name=op.f("fk_run_documents_run_id_runs"), ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("run_id", name=op.f("pk_run_documents")),
    )
    columns = ", ".join(DOCUMENTS)
    op.execute(f"INSERT INTO run_documents (run_id, {columns}) SELECT id, {columns} FROM runs")
    # plain ALTER TABLE (SQLite >= 3.35 drops columns itself): no table copy, and the
    # offline SQL script needs no live database
    for name in DOCUMENTS:
        op.drop_column("runs", name)
    op.add_column("runs", sa.Column("estimated_duration_s", sa.Double(), nullable=True))
    op.add_column("runs", sa.Column("samples_lost", sa.BigInteger(), nullable=True))
    op.create_table(
        "console_events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("kind", sa.String(length=64), nullable=False),
        sa.Column("message", sa.Text(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=True),
        sa.Column("data", sa.JSON(none_as_null=True), nullable=True),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"],
                                name=op.f("fk_console_events_run_id_runs"),
                                ondelete="SET NULL"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_console_events")),
        sqlite_autoincrement=True,
    )


def downgrade() -> None:
    op.drop_table("console_events")
    op.drop_column("runs", "samples_lost")
    op.drop_column("runs", "estimated_duration_s")
    op.add_column("runs", sa.Column("recipe_snapshot", sa.JSON(none_as_null=True),
                                    nullable=False, server_default="{}"))
    op.add_column("runs", sa.Column("rig_snapshot", sa.JSON(none_as_null=True),
                                    nullable=False, server_default="{}"))
    op.add_column("runs", sa.Column("tuning_snapshot", sa.JSON(none_as_null=True),
                                    nullable=True))
    op.add_column("runs", sa.Column("summary", sa.JSON(none_as_null=True), nullable=True))
    for name in DOCUMENTS:
        op.execute(f"UPDATE runs SET {name} = (SELECT {name} FROM run_documents "
                   "WHERE run_documents.run_id = runs.id)")
    op.drop_table("run_documents")
