"""The bulk health refresh of a fleet job (``refresh_health_many``) reads the latest profiles'
band maxima from their columns (``band_max_order``, ``band_max_level_db``, shown to be the
configured band's by ``order_amplitudes_um``: ``health.column_band_maximum``) instead of
parsing each analysis JSON; the reference is the JSON reading ``health.band_maximum`` and
the one-wheel refresh ``refresh_health`` (ORM profile, analysis parsed), kept unchanged."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import pytest
from sqlalchemy import select

from app.db import repositories as repo
from app.db.models import Profile, Reprofiling, Wheel, WheelHealth
from app.services import health
from app.services.ingest import UploadMeta, ingest_profile
from tests.app.fleet_helpers import load_fleet
from tests.app.helpers import profile_csv

BANDS = [(10, 30), (1, 40), (1, 1), (20, 20), (5, 12), (21, 40), (25, 45), (35, 45), (1, 5)]
EXAMPLES = ("profile_flat.dat", "profile_polygon.csv", "profile_polygon.dat")


@pytest.fixture
def fleet(app, client, settings):
    """The 64-wheel test fleet (6 real uploads, copied) with more real uploads of other
    shapes (the sample data's profiles, several orders and levels, an order outside the
    band, a round wheel), a re-profiled wheel, a wheel without profiles and a withdrawn
    latest profile."""
    from pathlib import Path

    app.state.runner.stop_sweeping()
    factory = app.state.sessionmaker
    keys = load_fleet(factory, settings)
    s = settings.model_copy(update={"forecast_on_upload": False})
    root = Path(__file__).resolve().parents[2] / "sample_data" / "examples"
    uploads = [(root / n).read_bytes() for n in EXAMPLES]
    uploads += [
        profile_csv(o, a, seed=o)
        for o, a in ((12, 3.0), (25, 30.0), (3, 20.0), (30, 0.5), (10, 1.0), (40, 2.0))
    ]
    uploads += [profile_csv(20, 0.0, extra=0.0)]  # fmt: skip
    for i, data in enumerate(uploads):
        name = EXAMPLES[i] if i < len(EXAMPLES) else "p.csv"
        with factory() as session:
            meta = UploadMeta("CR400-0103", 1 + i // 8, 1 + (i % 8) // 2, "LR"[i % 2],
                              datetime(2026, 11, 20, 8, tzinfo=UTC), 50_000.0,
                              override_metadata=True)  # fmt: skip
            ingest_profile(session, s, data=data, meta=meta, filename=name)
    with factory() as session:
        w0 = repo.get_wheel_by_key(session, keys[0])
        session.add(Reprofiling(wheel_id=w0.id, mileage_km=125_000.0,
                                done_at=datetime(2026, 11, 25, 12, tzinfo=UTC)))  # fmt: skip
        session.add(Wheel(key="CR400-0102/1/1/L", trainset="CR400-0102", car=1, axle=1, side="L"))
        repo.latest_profile(
            session, repo.get_wheel_by_key(session, keys[3]).id
        ).withdrawn_at = datetime(2026, 12, 1, tzinfo=UTC)
        session.commit()
    return keys


def _in_band(settings, band):
    return settings.model_copy(update={"order_band_low": band[0], "order_band_high": band[1]})


@pytest.mark.parametrize("band", BANDS)
def test_band_maxima_from_the_columns_equal_the_json_reading(app, settings, fleet, band,
                                                             monkeypatch):  # fmt: skip
    """Every stored profile, every band: value and type; the upload's band read from the
    columns alone (no analysis parsed)."""
    s = _in_band(settings, band)
    with app.state.sessionmaker() as session:
        profiles = list(session.scalars(select(Profile).order_by(Profile.id)))
        want = {p.id: health.band_maximum(p.analysis, *band) for p in profiles}
        rows = repo.health_rows_of_profiles(session, [p.id for p in profiles])
        parsed = []
        real = repo.analyses_of_profiles
        monkeypatch.setattr(repo, "analyses_of_profiles",
                            lambda ss, ids: parsed.extend(ids) or real(ss, ids))  # fmt: skip
        got = health.band_maxima(session, rows, s)
    assert len(profiles) > 150
    assert got == want
    for pid, (order, level) in got.items():
        assert (type(order), type(level)) == (type(want[pid][0]), type(want[pid][1]))
    if band == (settings.order_band_low, settings.order_band_high):  # the upload's band
        # the round wheel's levels are None at zero amplitude: read from its JSON
        assert len(parsed) <= 1
    if band in ((35, 45), (25, 45)):  # past the analysed 40 orders: every one from the JSON
        assert len(parsed) == len(profiles)


def test_columns_of_another_band_or_another_analysis_are_not_used(app, settings, fleet):
    """A row whose band maximum columns were written under another band (1–5: the band's
    maximum lies elsewhere), or whose level does not belong to its amplitudes, is read from
    its analysis."""
    with app.state.sessionmaker() as session:
        p = session.scalars(select(Profile).order_by(Profile.id)).first()
        order, level = health.band_maximum(p.analysis, settings.order_band_low,
                                           settings.order_band_high)  # fmt: skip
        row = repo.health_rows_of_profiles(session, [p.id])[0]
        band = (settings.order_band_low, settings.order_band_high)
        assert health.column_band_maximum(row, *band) == (order, level)
        other = health.band_maximum(p.analysis, 1, 5)
        assert other[0] != order
        moved = _with(row, band_max_order=other[0], band_max_level_db=other[1])
        assert health.column_band_maximum(moved, *band) is None
        off = _with(row, band_max_level_db=level + 1e-3)
        assert health.column_band_maximum(off, *band) is None
        assert health.column_band_maximum(_with(row, order_amplitudes_um=None), *band) is None
        assert health.band_maxima(session, [moved, off], settings) == {p.id: (order, level)}


def _with(row, **values):
    from types import SimpleNamespace

    return SimpleNamespace(**(row._asdict() | values))


def _stored(app) -> dict:
    with app.state.sessionmaker() as session:
        return {
            h.wheel_id: (h.status, json.dumps(h.reasons, ensure_ascii=False), h.version,
                         h.due_date, h.plan_group, h.plan_day, h.plan_distance_km)
            for h in session.scalars(select(WheelHealth))
        }  # fmt: skip


@pytest.mark.parametrize("band", [None, (1, 40), (20, 20), (1, 5)])
def test_bulk_health_is_byte_identical_to_the_one_wheel_refresh(app, settings, fleet, band):
    """Every wheel's stored status, reasons (as JSON text), version and plan order after
    ``refresh_health_many`` equal those after ``refresh_health`` wheel by wheel, from the
    same rows (new rows and updated ones: the fleet's cloned wheels have none yet)."""
    s = settings if band is None else _in_band(settings, band)
    factory = app.state.sessionmaker
    with factory() as session:
        before = _stored(app)
        wheels = repo.all_wheels(session)
        assert 0 < len(before) < len(wheels)
        for w in wheels:
            health.refresh_health(session, w, s)
        session.flush()
        want = {
            h.wheel_id: (h.status, json.dumps(h.reasons, ensure_ascii=False), h.version,
                         h.due_date, h.plan_group, h.plan_day, h.plan_distance_km)
            for h in session.scalars(select(WheelHealth))
        }  # fmt: skip
        session.rollback()
    assert _stored(app) == before
    with factory() as session:
        wheels = repo.all_wheels(session)
        for i in range(0, len(wheels), 25):
            health.refresh_health_many(session, wheels[i : i + 25], s)
        session.commit()
    got = _stored(app)
    assert got == want
    statuses = {v[0] for v in got.values()}
    assert "unknown" in statuses and len(statuses) >= 2
    assert any("order_level" in v[1] for v in got.values())
