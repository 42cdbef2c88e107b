"""The statements of one profile upload (issue 17, "uploads at speed"): the work that no
longer reaches the database is shown not to, and the answers stay those of the path before."""

from __future__ import annotations

import pytest
from sqlalchemy import event

import app.api.routes.measurements as route
from tests.app.helpers import form, profile_csv

pytestmark = pytest.mark.db


def _upload(client, auth, mileage_km, seed, day):
    return client.post(
        "/api/v1/profiles",
        files={"file": ("p.csv", profile_csv(20, 8.0, seed=seed))},
        data=form(axle=4, mileage_km=mileage_km, measured_at=f"2026-11-{day:02d}T08:00:00Z"),
        headers=auth("uploader"),
    )


@pytest.mark.parametrize("refresh", [True, False])
def test_the_response_of_an_upload_reads_nothing(app, client, auth, monkeypatch, refresh):
    """The response model is built from the row object the upload wrote: no statement. (With
    the forecast refresh on, the refresh's ``load_only`` read of the wheel's profiles used to
    defer the new record's unloaded ``withdrawn_at``, and the response read it by one more
    SELECT.)"""
    app.state.settings.forecast_on_upload = refresh
    seen: list[str] = []
    real = route.profile_out

    def out(p):
        engine = app.state.engine
        listen = lambda *a: seen.append(a[2])  # noqa: E731  (conn, cursor, statement, ...)
        event.listen(engine, "before_cursor_execute", listen)
        try:
            return real(p)
        finally:
            event.remove(engine, "before_cursor_execute", listen)

    monkeypatch.setattr(route, "profile_out", out)
    for i, km in enumerate((10_000.0, 12_000.0, 14_000.0)):
        r = _upload(client, auth, km, seed=i, day=i + 1)
        assert r.status_code == 201, r.text
        body = r.json()
        assert body["withdrawn_at"] is None and body["revision"] == 1
        assert body["mileage_km"] == km
        assert seen == [], seen
    # the stored row agrees with the answer
    got = client.get(f"/api/v1/profiles/{body['id']}", headers=auth("uploader")).json()
    assert got["withdrawn_at"] is None and got["revision"] == 1


def _forecast_rows(session):
    from app.db.models import WheelForecast

    cols = ("wheel_id", "trainset", "mode", "profile_id", "own_fit", "result", "km_to_alarm")
    return {
        f.wheel_id: tuple(getattr(f, c) for c in cols)
        for f in session.query(WheelForecast).order_by(WheelForecast.wheel_id)
    }


@pytest.mark.parametrize("path", ["upsert", "savepoint"])
def test_insert_forecasts_inserts_new_rows_and_hands_existing_ones_to_the_fallback(app, path):
    """``insert_forecasts`` with one wheel that has a row already (a concurrent writer's):
    the others are inserted, that one goes through the fallback (which updates it), and the
    end state is the same by ``INSERT … ON CONFLICT DO NOTHING RETURNING`` (no savepoint)
    and by the savepoint path kept for other databases; the upsert hands only the
    conflicting row to the fallback, with no SAVEPOINT statement."""
    from datetime import UTC, datetime

    from app.db import repositories as repo
    from app.db.models import WheelForecast

    with app.state.sessionmaker() as session:
        dialect = session.get_bind().dialect
        if path == "savepoint":
            app_flag = dialect.insert_executemany_returning
            dialect.insert_executemany_returning = False
        try:
            wheels = [
                repo.get_or_create_wheel(session, repo.WheelPosition("QF-1", 1, a, "L"))
                for a in (1, 2, 3)
            ]
            session.flush()
            now = datetime(2026, 1, 2, tzinfo=UTC)

            def values(w, km):
                return dict(wheel_id=w.id, trainset="QF-1", mode="screening", job_id=None,
                            profile_id=None, own_fit={"k": km}, result={"km": km},
                            updated_at=now, km_to_alarm=km)  # fmt: skip

            pre = values(wheels[1], 1.0)
            session.add(WheelForecast(**pre))
            session.flush()
            handed = []

            def fallback(r):
                handed.append(r["wheel_id"])
                repo.insert_forecast(session, r.pop("wheel_id"), r)

            statements: list[str] = []
            listen = lambda *a: statements.append(a[2])  # noqa: E731
            event.listen(session.get_bind(), "before_cursor_execute", listen)
            try:
                repo.insert_forecasts(
                    session,
                    [values(w, km) for w, km in zip(wheels, (10.0, 20.0, 30.0), strict=True)],
                    fallback,
                )
                session.flush()
            finally:
                event.remove(session.get_bind(), "before_cursor_execute", listen)
            got = _forecast_rows(session)
            session.rollback()
        finally:
            if path == "savepoint":
                dialect.insert_executemany_returning = app_flag
    ids = [w.id for w in wheels]
    assert got == {
        wid: (wid, "QF-1", "screening", None, {"k": km}, {"km": km}, km)
        for wid, km in zip(ids, (10.0, 20.0, 30.0), strict=True)
    }
    if path == "upsert":
        assert handed == [ids[1]]
        assert not [s for s in statements[:1] if "SAVEPOINT" in s.upper()]
        assert "ON CONFLICT" in statements[0].upper()
    else:
        assert handed == ids  # the whole batch through the fallback


def test_the_mileage_checks_one_read_equals_its_two(app):
    """``reprofilings_and_neighbours`` (one statement) gives the re-profilings of
    ``reprofiling_marks`` (the same ids, dates with their time zone, mileages) and the
    neighbours of ``mileage_neighbours`` bounded by them, over a grid of times and
    exclusions on a wheel with re-profilings, profiles, recordings, a withdrawn record and
    equal times; and a wheel with no re-profiling."""
    import itertools

    from app.db import repositories as repo
    from app.db.models import AxleboxRecording, Profile
    from tests.app.test_upload_queries import _day, _wheel_with_history

    with app.state.sessionmaker() as session:
        wheel = _wheel_with_history(session)
        ids = sorted(
            (kind, r.id)
            for kind, model in (("profile", Profile), ("axlebox_recording", AxleboxRecording))
            for r in session.query(model).filter_by(wheel_id=wheel.id)
        )
        old_marks = repo.reprofiling_marks(session, wheel.id)
        days = [0, 5, 29.9, 30, 30.1, 45, 50, 60, 61, 119, 120, 125, 130, 199, 200, 201, 220, 400]
        found = 0
        for d, exclude in itertools.product(days, [None, *ids[:4]]):
            at = _day(d)
            marks, prev, nxt = repo.reprofilings_and_neighbours(session, wheel.id, at, exclude)
            assert sorted(tuple(r) for r in marks.rows) == sorted(tuple(r) for r in old_marks.rows)
            assert all(r.done_at.tzinfo is not None for r in marks.rows)
            before, after = old_marks.done_at_or_before(at), old_marks.first_after(at)
            bounds = (before and before.done_at, after and after.done_at)
            old = repo.mileage_neighbours(session, wheel.id, at, exclude, bounds=bounds)
            assert (prev, nxt) == old, (d, exclude)
            assert (prev, nxt) == repo.mileage_neighbours(session, wheel.id, at, exclude)
            found += (prev is not None) + (nxt is not None)
        assert found > 100  # neighbours found on both sides, not only None
        other = repo.get_or_create_wheel(session, repo.WheelPosition("QX-2", 1, 1, "L"))
        session.flush()
        marks, prev, nxt = repo.reprofilings_and_neighbours(session, other.id, _day(10))
        assert marks.rows == () and prev is None and nxt is None
        session.rollback()


def _old_load_inputs(session, wheel, s):
    """``load_inputs`` as before: the wheel's profiles as ORM objects (``load_only``), their
    band amplitudes from those objects, the latest one's samples read through it."""
    import dataclasses

    from app.db import repositories as repo
    from app.db.sample_files import store_for
    from app.services import forecasts as fsvc
    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.prognosis.trajectory import start_profile

    band = (s.order_band_low, s.order_band_high)
    rp = repo.last_reprofiling(session, wheel.id)
    since = None if rp is None else rp.mileage_km
    profiles = repo.list_profiles(
        session, wheel.id, since_mileage_km=since, options=fsvc._PROFILE_COLUMNS
    )
    amps = fsvc._cached_band_amplitudes(session, profiles, band)
    inputs, last = fsvc._history(wheel, profiles, since, amps, s)
    samples = repo.profile_samples(last, store_for(s))
    analysis = analyze_profile(
        samples, radius_m=float(last.radius_m), third_octave=False, flats=False
    )
    return dataclasses.replace(inputs, start=start_profile(analysis))


def test_the_refresh_inputs_from_plain_rows_equal_those_from_row_objects(app, client, auth):
    """``load_inputs`` reads the wheel's profiles as plain rows (no ORM objects): the same
    history, band amplitudes and start (re-analysed from the stored samples, read through
    ``profile_for_samples``) as from the profiles' row objects, on a wheel with a
    re-profiling, equal mileages and a withdrawn profile."""
    import dataclasses

    import numpy as np

    from app.db import repositories as repo
    from app.services import forecasts as fsvc

    s = app.state.settings
    ids = []
    for i, km in enumerate((10_000.0, 12_000.0, 12_000.0, 15_000.0, 18_000.0)):
        r = _upload(client, auth, km, seed=i, day=i + 1)
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    r = client.delete(f"/api/v1/profiles/{ids[3]}", headers=auth("uploader"))
    assert r.status_code in (200, 204), r.text
    with app.state.sessionmaker() as session:
        wheel = repo.get_wheel_by_key(session, "CR400-0101/1/4/L")
        for reprofile in (False, True):
            if reprofile:  # a re-profiling between the second and third profiles' mileages
                from datetime import UTC, datetime

                from app.db.models import Reprofiling

                session.add(Reprofiling(wheel_id=wheel.id, mileage_km=11_000.0,
                                        done_at=datetime(2026, 11, 2, 12, tzinfo=UTC)))  # fmt: skip
                session.flush()
            session.expunge_all()
            wheel = repo.get_wheel_by_key(session, "CR400-0101/1/4/L")
            new = fsvc.load_inputs(session, wheel, s)
            session.expunge_all()
            wheel = repo.get_wheel_by_key(session, "CR400-0101/1/4/L")
            old = _old_load_inputs(session, wheel, s)
            assert len(new.mileage_km) == (2 if reprofile else 3)
            for f in dataclasses.fields(new):
                a, b = getattr(new, f.name), getattr(old, f.name)
                if f.name == "start":
                    for g in ("order", "amplitude_um", "level_db", "track_spectra"):
                        assert np.array_equal(getattr(a, g), getattr(b, g)), g
                elif isinstance(a, np.ndarray):
                    assert a.dtype == b.dtype and np.array_equal(a, b), f.name
                else:
                    assert a == b, f.name
        session.rollback()
