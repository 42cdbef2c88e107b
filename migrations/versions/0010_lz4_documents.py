"""large JSON documents compressed with lz4 on PostgreSQL (issue 17, "uploads at speed")

Each upload with its forecast refresh writes a forecast document (≈ 30 kB of JSON, TOASTed and
compressed) and a profile analysis (≈ 9.5 kB). PostgreSQL's default compression, pglz, took
≈ 1.75 ms of the server's CPU per forecast document against ≈ 0.55 ms for lz4 (200 documents
of a 1 024-wheel fleet, each parsed and stored; 14 % larger stored: 21.6 against 18.9 kB;
docs/decisions/fleet.md, "Prepared statements and lz4"). Only values written from now on are
compressed with lz4; stored values keep pglz and read as before (PostgreSQL records the method
per value). Nothing happens on SQLite, or on a PostgreSQL built without lz4 (older than 14, or
without ``--with-lz4``): there the columns keep the default. The downgrade sets pglz again.

Revision ID: 0010_lz4_documents
Revises: 0009_order_amplitudes
Create Date: 2026-12-21
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0010_lz4_documents"
down_revision = "0009_order_amplitudes"
branch_labels = None
depends_on = None

#: (table, column) of the documents large enough to be compressed (> 2 kB, the TOAST
#: threshold): forecast results, profile and recording analyses.
COLUMNS = (
    ("wheel_forecast", "result"),
    ("profile", "analysis"),
    ("axlebox_recording", "analysis"),
)


def lz4_available(conn) -> bool:
    """Whether the PostgreSQL server of *conn* can compress with lz4."""
    if conn.dialect.name != "postgresql":
        return False
    vals = conn.execute(
        sa.text("SELECT enumvals FROM pg_settings WHERE name = 'default_toast_compression'")
    ).scalar()
    return vals is not None and "lz4" in vals


def _set(method: str) -> None:
    conn = op.get_bind()
    if not lz4_available(conn):
        return
    for table, column in COLUMNS:
        op.execute(f"ALTER TABLE {table} ALTER COLUMN {column} SET COMPRESSION {method}")


def upgrade() -> None:
    _set("lz4")


def downgrade() -> None:
    _set("pglz")
