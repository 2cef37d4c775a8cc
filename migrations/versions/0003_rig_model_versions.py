"""Rig-model versions (what commissioning measured on a rig) and, per run, the version its
controllers were tuned from.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "rig_model_versions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("rig_key", sa.String(length=200), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("activated_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("body", sa.JSON(none_as_null=True), nullable=False),
        sa.Column("figures", sa.JSON(none_as_null=True), nullable=True),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"],
                                name=op.f("fk_rig_model_versions_run_id_runs"),
                                ondelete="SET NULL"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_rig_model_versions")),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f("ix_rig_model_versions_rig_key_activated_at"), "rig_model_versions",
                    ["rig_key", "activated_at"])
    op.add_column("runs", sa.Column("model_version_id", sa.Integer(), nullable=True))
    op.create_index(op.f("ix_runs_model_version_id"), "runs", ["model_version_id"])


def downgrade() -> None:
    op.drop_index(op.f("ix_runs_model_version_id"), table_name="runs")
    op.drop_column("runs", "model_version_id")
    op.drop_index(op.f("ix_rig_model_versions_rig_key_activated_at"),
                  table_name="rig_model_versions")
    op.drop_table("rig_model_versions")
