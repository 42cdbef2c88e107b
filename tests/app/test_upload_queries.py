"""The upload's write transaction with fewer round trips (issue 17, "uploads at speed"): the
mileage check reads the wheel's re-profilings once and both neighbours in one query; every
answer equals the former formulation's (the per-question queries, still in the
repositories), on a wheel with re-profilings, profiles, recordings, a withdrawn record,
equal times and exclusions."""

from __future__ import annotations

import itertools
from datetime import UTC, datetime, timedelta

import pytest

from app.db import repositories as repo
from app.db.models import AxleboxRecording, Profile, Reprofiling, Wheel

pytestmark = pytest.mark.db

T0 = datetime(2025, 1, 1, 8, 0, tzinfo=UTC)


def _day(d: float) -> datetime:
    return T0 + timedelta(days=d)


def _wheel_with_history(session) -> Wheel:
    wheel = Wheel(key="QX-1/1/1/L", trainset="QX-1", car=1, axle=1, side="L")
    session.add(wheel)
    session.flush()
    for d, km in ((30, 20_000.0), (120, 90_000.0), (200, 150_000.0)):
        session.add(Reprofiling(wheel_id=wheel.id, done_at=_day(d), mileage_km=km))
    n = itertools.count()
    common = dict(source_format="csv", n_samples=1, radius_m=0.46, analysis={})
    for d, km in ((5, 3_000.0), (40, 25_000.0), (60, 40_000.0), (60, 41_000.0), (100, 80_000.0),
                  (130, 95_000.0), (210, 152_000.0), (250, 180_000.0)):  # fmt: skip
        session.add(Profile(wheel_id=wheel.id, measured_at=_day(d), mileage_km=km,
                            spacing_mm=1.0, content_hash=f"p{next(n)}", **common))  # fmt: skip
    for d, km in ((50, 33_000.0), (130, 95_500.0), (220, 160_000.0)):
        session.add(AxleboxRecording(wheel_id=wheel.id, recorded_at=_day(d), mileage_km=km,
                                     sample_rate_hz=1000.0, content_hash=f"r{next(n)}",
                                     **common))  # fmt: skip
    session.add(Profile(wheel_id=wheel.id, measured_at=_day(70), mileage_km=50_000.0,
                        spacing_mm=1.0, content_hash="withdrawn", withdrawn_at=_day(80),
                        **common))  # fmt: skip
    session.flush()
    return wheel


def test_mileage_check_inputs_equal_the_per_question_queries(app):
    tol = app.state.settings.mileage_tolerance_km
    with app.state.sessionmaker() as session:
        wheel = _wheel_with_history(session)
        ids = {(kind, r.id) for kind, model in (("profile", Profile),
               ("axlebox_recording", AxleboxRecording))
               for r in session.query(model).filter_by(wheel_id=wheel.id)}  # fmt: skip
        days = [0, 5, 29.9, 30, 30.1, 45, 50, 60, 61, 119, 120, 125, 130, 199, 200, 201, 220, 400]
        mileages = [0.0, 2_000.0, 20_000.0, 24_000.0, 25_000.0, 89_000.0, 90_000.0, 95_000.0,
                    149_999.0, 150_000.0, 151_000.0, 1e6]  # fmt: skip
        excludes = [None, *sorted(ids)[:4]]
        marks = repo.reprofiling_marks(session, wheel.id)
        assert len(marks.rows) == 3
        checked = 0
        for d, exclude in itertools.product(days, excludes):
            at = _day(d)
            before, after = marks.done_at_or_before(at), marks.first_after(at)
            old_before, old_after = repo.reprofilings_around(session, wheel.id, at)
            assert (before and before.id) == (old_before and old_before.id)
            assert (after and after.id) == (old_after and old_after.id)
            bounds = (before and before.done_at, after and after.done_at)
            new = repo.mileage_neighbours(session, wheel.id, at, exclude, bounds=bounds)
            old = repo.mileage_neighbours(session, wheel.id, at, exclude)
            assert new == old, (d, exclude)
            checked += sum(n is not None for n in old)
        assert checked > 100  # the grid found neighbours on both sides, not only None
        for km in mileages:
            old_rp = repo.last_reprofiling(session, wheel.id, km - tol)
            rp = marks.last_at_mileage(km - tol)
            assert (rp and rp.id) == (old_rp and old_rp.id), km
            assert marks.since(km) == repo.mileage_since_reprofiling(session, wheel.id, km), km
        empty = repo.reprofiling_marks(session, -1)
        assert empty.rows == () and empty.since(1e5) is None
        assert empty.done_at_or_before(T0) is None and empty.first_after(T0) is None
        session.rollback()


def test_the_mileage_check_refuses_as_before(app):
    """The refusals read their neighbours and re-profilings from the new queries: the same
    field, title and message parts as the checks' own tests expect."""
    from app.core.errors import Problem
    from app.services.ingest.validation import check_mileage

    s = app.state.settings
    with app.state.sessionmaker() as session:
        wheel = _wheel_with_history(session)
        with pytest.raises(Problem) as e:  # below the earlier profile of the interval
            check_mileage(session, wheel.id, _day(65), 30_000.0, s)
        assert e.value.errors[0]["field"] == "mileage_km" and "earlier profile" in str(e.value)
        with pytest.raises(Problem) as e:  # dated before a re-profiling it is beyond by km
            check_mileage(session, wheel.id, _day(10), 100_000.0, s)
        fields = [x["field"] for x in e.value.errors]
        assert "measured_at" in fields
        marks = check_mileage(session, wheel.id, _day(255), 182_000.0, s)
        assert marks.since(182_000.0) == 32_000.0
        session.rollback()


# the analysis JSON encoded once (orjson) --------------------------------------------------


def _old_json(obj):
    from app.services.ingest.storage import json_ready

    return json_ready(obj)


def test_json_document_stores_the_values_json_ready_stored():
    import json
    import math
    from enum import IntEnum

    import numpy as np

    from app.db.json_codec import Encoded
    from app.services.ingest.storage import json_document

    class Level(IntEnum):
        HIGH = 2

    cases = [
        {"a": 1, "b": [1.5, -0.0, 1e16, 5e-324, 0.1 + 0.2], "c": None, "d": "µm ✓", "e": True},
        {"t": (1, 2.5), "nested": [{"x": [[1, 2], [3]]}], "big": 2**70},
        {"nan": math.nan, "inf": [math.inf, -math.inf], "ok": 1.0},
        {"np": np.float64(1.25), "arr": np.arange(3.0), "i": np.int64(7)},
        {"when": datetime(2026, 1, 2, 3, 4, 5, 6, tzinfo=UTC)},
        {1: "int key", "lvl": Level.HIGH},
        [],
        {},
    ]
    for obj in cases:
        column, doc = json_document(obj)
        old = _old_json(obj)
        want = json.loads(json.dumps(old))  # what the engine stored and read back
        text = column.text if type(column) is Encoded else json.dumps(column)
        assert json.loads(text) == want, obj
        assert doc == want, obj
        assert json.dumps(doc) == json.dumps(want)  # same types too (no 1 vs 1.0 drift)


def _rows(app, Profile):
    from sqlalchemy import inspect

    with app.state.sessionmaker() as session:
        out = []
        for p in session.query(Profile).order_by(Profile.id):
            cols = {c.key: getattr(p, c.key) for c in inspect(Profile).mapper.column_attrs}
            out.append(cols)
        return out


def test_an_upload_stores_and_answers_as_with_the_standard_encoder(app, client, auth, monkeypatch):
    """The same .dat uploaded with the former encoding (json_ready, the engine's json.dumps)
    and with the new one: every column of the stored row (but its id and creation time), the
    response body and the health row are the same values."""
    from app import demo
    from app.db.models import WheelHealth
    from app.services.ingest import storage
    from tests.app.helpers import form

    model = demo.fleet_model()
    spec = model.wheels[0]
    x, r = demo.profile_samples(model, spec, 1)
    data = demo.profile_bytes(x, r, "dat", demo.profile_metadata(model, spec, 1))
    fields = form(trainset=spec.trainset, car=spec.car, axle=spec.axle, side=spec.side,
                  mileage_km=50_000.0, radius_m=spec.radius_m)  # fmt: skip
    got = {}
    for name in ("old", "new"):
        with monkeypatch.context() as m:
            if name == "old":
                m.setattr(storage, "json_document", lambda o: (_old_json(o),) * 2)
            resp = client.post("/api/v1/profiles", files={"file": ("p.dat", data)},
                               data=fields, headers=auth("uploader"))  # fmt: skip
        assert resp.status_code == 201, resp.text
        rows = _rows(app, Profile)
        assert len(rows) == 1
        with app.state.sessionmaker() as session:
            h = session.query(WheelHealth).one()
            health = (h.status, h.reasons)
            session.delete(session.get(Profile, rows[0]["id"]))
            session.commit()
        body = resp.json()
        got[name] = (rows[0], body, health)
    (old_row, old_body, old_h), (new_row, new_body, new_h) = got["old"], got["new"]
    for k in ("id", "created_at"):
        old_row.pop(k), new_row.pop(k)
    assert new_row == old_row
    assert new_row["analysis"]["orders"]  # a real analysis, not an empty document
    for k in ("id", "created_at"):
        old_body.pop(k, None), new_body.pop(k, None)
    assert new_body == old_body
    strip = [{**x, "data": {k: v for k, v in x["data"].items() if k != "profile_id"}}
             for x in old_h[1]]  # fmt: skip
    assert new_h[0] == old_h[0]
    assert [{**x, "data": {k: v for k, v in x["data"].items() if k != "profile_id"}}
            for x in new_h[1]] == strip  # fmt: skip


def test_core_reads_see_pending_changes_as_orm_reads_do(app):
    """The look-ups run on the session's connection (no ORM per-statement work) flush first,
    as ``session.execute`` autoflushes: a re-profiling added but not flushed is seen."""
    with app.state.sessionmaker() as session:
        wheel = _wheel_with_history(session)
        session.add(Reprofiling(wheel_id=wheel.id, done_at=_day(300), mileage_km=200_000.0))
        marks = repo.reprofiling_marks(session, wheel.id)  # no flush before it
        assert len(marks.rows) == 4 and marks.since(210_000.0) == 10_000.0
        ctx = repo.upload_context(session, Profile, "p0", wheel.key, 210_000.0)
        assert ctx.duplicate_id is not None and ctx.wheel_id == wheel.id
        session.rollback()
