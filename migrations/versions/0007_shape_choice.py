"""the fleet's choice of growth shapes from its own backtest (issue 15): one row per run

Revision ID: 0007_shape_choice
Revises: 0005_integrity
Create Date: 2026-12-21
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007_shape_choice"
down_revision = "0005_integrity"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "shape_choice",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("shapes", sa.String(length=200), nullable=False),
        sa.Column("chosen", sa.Boolean(), nullable=False),
        sa.Column("meets_targets", sa.Boolean(), nullable=False),
        sa.Column("reason", sa.Text(), nullable=False),
        sa.Column("n_histories", sa.Integer(), nullable=False),
        sa.Column("n_scored", sa.Integer(), nullable=False),
        sa.Column("evidence", sa.JSON(), nullable=False),
        sa.Column("created_by_key_id", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["created_by_key_id"], ["api_key.id"],
            name=op.f("fk_shape_choice_created_by_key_id_api_key"), ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_shape_choice")),
    )  # fmt: skip
    with op.batch_alter_table("shape_choice", schema=None) as b:
        b.create_index(b.f("ix_shape_choice_created_at"), ["created_at"], unique=False)


def downgrade() -> None:
    op.drop_table("shape_choice")
