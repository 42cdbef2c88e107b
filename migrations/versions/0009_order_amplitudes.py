"""every order's amplitude of a profile's stored analysis as a column,
``profile.order_amplitudes_um`` (issue 17: a fleet job read 448 000 analyses' JSON for them)

Little-endian float64 of orders 1…N, NaN where the analysis has no such order or its
amplitude is null or not finite (``app.db.order_amplitudes``); NULL where the format cannot
represent the analysis exactly (the service then reads the JSON, as before). Existing rows are
filled here from their analysis JSON, :data:`BATCH` rows at a time by id (keyset), so that a
448 000-profile table is never parsed at once.

Revision ID: 0009_order_amplitudes
Revises: 0008_no_alarm_reach
Create Date: 2026-12-21
"""

from __future__ import annotations

import math

import numpy as np
import sqlalchemy as sa
from alembic import op

revision = "0009_order_amplitudes"
down_revision = "0008_no_alarm_reach"
branch_labels = None
depends_on = None

#: Profiles parsed and written per batch (≈ 20 kB of parsed JSON each).
BATCH = 500
_MAX_ORDERS = 4_096


def upgrade() -> None:
    with op.batch_alter_table("profile", schema=None) as b:
        b.add_column(sa.Column("order_amplitudes_um", sa.LargeBinary(), nullable=True))
    backfill(op.get_bind())


def downgrade() -> None:
    with op.batch_alter_table("profile", schema=None) as b:
        b.drop_column("order_amplitudes_um")


def encode(analysis) -> bytes | None:
    """The column's value for a parsed *analysis* (this revision's copy of
    ``app.db.order_amplitudes.encode``; a test holds them equal)."""
    try:
        rows = (analysis or {}).get("orders") or []
        amp = {int(o["order"]): o.get("amplitude_um") for o in rows}
    except Exception:
        return None
    n = max((k for k in amp if k >= 1), default=0)
    if n > _MAX_ORDERS:
        return None
    out = np.full(n, np.nan, dtype="<f8")
    for k, v in amp.items():
        if k < 1 or v is None:
            continue
        if not isinstance(v, int | float):
            return None
        try:
            if math.isfinite(v):
                out[k - 1] = v
        except OverflowError:
            return None
    return out.tobytes()


def backfill(conn, batch: int = BATCH) -> int:
    """Fill ``order_amplitudes_um`` of the profiles with an analysis and the column NULL, in
    keyset batches of *batch* rows by id; the number of rows read. Rows the format cannot
    represent stay NULL (the service reads their JSON)."""
    meta = sa.MetaData()
    profile = sa.Table(
        "profile", meta,
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("analysis", sa.JSON),
        sa.Column("order_amplitudes_um", sa.LargeBinary),
    )  # fmt: skip
    todo = sa.and_(profile.c.order_amplitudes_um.is_(None), profile.c.analysis.is_not(None))
    update = (
        profile.update()
        .where(profile.c.id == sa.bindparam("pid"))
        .values(order_amplitudes_um=sa.bindparam("amps"))
    )
    last, n = 0, 0
    while True:
        rows = conn.execute(
            sa.select(profile.c.id, profile.c.analysis)
            .where(profile.c.id > last, todo)
            .order_by(profile.c.id)
            .limit(batch)
        ).all()
        if not rows:
            return n
        values = [{"pid": i, "amps": encode(a)} for i, a in rows]
        values = [v for v in values if v["amps"] is not None]
        if values:
            conn.execute(update, values)
        n += len(rows)
        last = rows[-1][0]
        del rows, values
