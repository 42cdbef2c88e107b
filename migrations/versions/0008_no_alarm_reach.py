"""a forecast's "no alarm" statement says how far it reaches (issue 15: "not within the
horizon" only as far as the band is verified): ``wheel_forecast.no_alarm_within_km``

Revision ID: 0008_no_alarm_reach
Revises: 0007_shape_choice
Create Date: 2026-12-21
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0008_no_alarm_reach"
down_revision = "0007_shape_choice"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # nullable, no default: a forecast stored before this revision did not say (its wheel's
    # health reason keeps the old words until its next refresh)
    with op.batch_alter_table("wheel_forecast", schema=None) as b:
        b.add_column(sa.Column("no_alarm_within_km", sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("wheel_forecast", schema=None) as b:
        b.drop_column("no_alarm_within_km")
