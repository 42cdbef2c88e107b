"""The upload-time refresh's read of its trainset's forecast rows is ordered by wheel id: the
fleet prior and the pooled records sum over them, and PostgreSQL's heap order (moved by
UPDATEs and page pruning) changed the last bit of upload-time forecasts between runs."""

from __future__ import annotations

import pytest

from app.db import repositories as repo
from app.db.models import Wheel, WheelForecast

pytestmark = pytest.mark.db


def test_trainset_forecast_rows_come_in_wheel_order_whatever_the_heap(app):
    with app.state.sessionmaker() as s:
        wheels = [Wheel(key=f"ORD-1/1/{a}/L", trainset="ORD-1", car=1, axle=a, side="L")
                  for a in (1, 2, 3, 4)]  # fmt: skip
        s.add_all(wheels)
        s.flush()
        ids = [w.id for w in wheels]
        for wid in reversed(ids):  # stored in the reverse of the wheel order
            s.add(WheelForecast(wheel_id=wid, trainset="ORD-1", mode="screening",
                                own_fit={"wheel": wid}, result={}))  # fmt: skip
            s.flush()
        rows, _ = repo.trainset_forecast_rows(s, "ORD-1")
        assert [r[0] for r in rows] == sorted(ids)
        assert [int(r[1].split(":")[1].strip(" }")) for r in rows] == sorted(ids)
        s.rollback()
