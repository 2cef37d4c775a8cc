"""A run's test section (specimen, counterface, lubricant, ambient, operator, notes, tags)
and the two lower-cased texts the history searches and filters (server.storage.search);
the run's trace decimated for comparisons (made when a run is first compared or ends).

Runs stored before have no test section; their search text is their recipe's name,
lower-cased (what server.storage.search.search_text gives without a test section), written
here row by row in Python, as SQLite and PostgreSQL read JSON differently (the offline SQL
script, which has no rows to read, leaves it to be NULL: such runs are then found by their
filters and ids only).

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-16
"""

import json
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import context, op

revision: str = "0005"
down_revision: str | Sequence[str] | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

PAGE_ROWS = 1000
"""Runs read and updated at a time by the backfill: memory stays flat on a long history."""


def _recipe_name(text: str | None) -> str | None:
    try:
        snapshot = json.loads(text) if text is not None else None
    except ValueError:  # a row edited by hand: no name to search by
        return None
    name = snapshot.get("name") if isinstance(snapshot, dict) else None
    return name.lower() if isinstance(name, str) else None


def _backfill() -> None:
    docs = sa.table("run_documents", sa.column("run_id", sa.Integer),
                    sa.column("recipe_snapshot", sa.JSON), sa.column("search_text", sa.Text))
    conn = op.get_bind()
    last = 0
    while True:
        page = conn.execute(
            sa.select(docs.c.run_id, sa.cast(docs.c.recipe_snapshot, sa.Text))
            .where(docs.c.run_id > last).order_by(docs.c.run_id).limit(PAGE_ROWS)).all()
        if not page:
            return
        values = [{"id": run_id, "text": _recipe_name(text)} for run_id, text in page]
        values = [v for v in values if v["text"] is not None]
        if values:
            conn.execute(docs.update().where(docs.c.run_id == sa.bindparam("id"))
                         .values(search_text=sa.bindparam("text")), values)
        last = page[-1][0]


def upgrade() -> None:
    # plain ALTER TABLE, as 0004: no copy of the table (nor of its foreign keys' cascade)
    op.add_column("run_documents", sa.Column("test", sa.JSON(none_as_null=True),
                                             nullable=True))
    op.add_column("run_documents", sa.Column("search_text", sa.Text(), nullable=True))
    op.add_column("run_documents", sa.Column("filter_keys", sa.Text(), nullable=True))
    op.add_column("run_documents", sa.Column("series", sa.JSON(none_as_null=True),
                                             nullable=True))
    if not context.is_offline_mode():
        _backfill()


def downgrade() -> None:
    op.drop_column("run_documents", "series")
    op.drop_column("run_documents", "filter_keys")
    op.drop_column("run_documents", "search_text")
    op.drop_column("run_documents", "test")
