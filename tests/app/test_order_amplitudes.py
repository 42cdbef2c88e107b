"""The band amplitudes from ``profile.order_amplitudes_um`` (migration 0009) equal those parsed
from the analysis JSON bit for bit (the reference: ``forecasts._band_amplitudes``, the JSON
reading kept for rows whose column is NULL): the codec on odd documents, every wheel's inputs
of a fleet in bulk and one at a time, the upload's row, and the migration's backfill."""

from __future__ import annotations

import importlib.util
import math
from datetime import UTC, datetime

import numpy as np
import pytest
from sqlalchemy import select, update

from app.db import order_amplitudes as oa
from app.db import repositories as repo
from app.db.migrate import MIGRATIONS
from app.db.models import Profile, Reprofiling, Wheel
from app.services import forecasts as fsvc
from tests.app.fleet_helpers import load_fleet


def _migration():
    path = MIGRATIONS / "versions" / "0009_order_amplitudes.py"
    spec = importlib.util.spec_from_file_location("wp_migration_0009", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _row(order, amp):
    return {"order": order, "amplitude_um": amp, "rms_um": 1.0, "level_db": 0.0}


_ODD_VALUES = {5: math.nan, 6: math.inf, 7: -math.inf}
#: Documents the JSON reading must be matched on (None: the column cannot hold them: NULL).
ODD = {
    "full": {"orders": [_row(n, 0.1 * n + 1e-17 * n) for n in range(1, 41)]},
    "no orders": {"orders": []},
    "orders null": {"orders": None},
    "no key": {"dominant_order": 3},
    "empty": {},
    "null document": None,
    "amplitude null": {"orders": [_row(n, None if n == 15 else float(n)) for n in range(1, 41)]},
    "amplitude missing": {"orders": [{"order": 12}] + [_row(n, 1.5) for n in range(13, 41)]},
    "order missing": {"orders": [_row(n, 2.0) for n in range(1, 41) if n != 20]},
    "nan, inf": {"orders": [_row(n, _ODD_VALUES.get(n, -0.0)) for n in range(1, 12)]},
    "ints, bools": {"orders": [_row(n, n if n % 3 else True) for n in range(1, 31)]},
    "duplicates, last wins": {"orders": [_row(3, 1.0), _row(1, 2.0), _row(2, 3.0), _row(3, 4.0)]},
    "order 0 and negative": {"orders": [_row(0, 9.0), _row(-2, 9.0), _row(1, 1.0), _row(2, 2.0)]},
    "float order": {"orders": [_row(1.0, 1.0), _row(2.7, 2.0), _row(3, 3.0)]},
    "string order": {"orders": [_row("1", 1.0), _row("2", 2.0)]},
    "unsorted, sparse": {"orders": [_row(30, 3.0), _row(10, 1.0), _row(20, 2.0)]},
    "tiny, huge": {"orders": [_row(1, 5e-324), _row(2, 1.7976931348623157e308), _row(3, 1e-300)]},
}
NOT_REPRESENTED = {
    "string amplitude": {"orders": [_row(1, "1.0"), _row(2, 2.0)]},
    "row not a dict": {"orders": [[1, 2.0]]},
    "row without order": {"orders": [{"amplitude_um": 1.0}]},
    "integer beyond float64": {"orders": [_row(1, 10**400)]},
    "beyond MAX_ORDERS": {"orders": [_row(oa.MAX_ORDERS + 1, 1.0)]},
}


def _json_reading(doc, band):
    """What the service did before 0009 (and still does where the column is NULL)."""
    try:
        return fsvc._band_amplitudes(doc or {}, band)
    except Exception as exc:
        return type(exc)


def _same(a, b) -> bool:
    if a is None or b is None or isinstance(a, type) or isinstance(b, type):
        return a is b
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _bands(n_max=42):
    return [(lo, hi) for lo in range(1, n_max + 1) for hi in range(lo, n_max + 1)]


@pytest.mark.parametrize("name", sorted(ODD))
def test_the_column_reads_as_the_json_for_every_band(name):
    doc = ODD[name]
    blob = oa.encode(doc)
    assert blob is not None
    assert blob == _migration().encode(doc)  # the backfill writes the same bytes
    for band in _bands():
        got = oa.band(blob, band)
        want = _json_reading(doc, band)
        assert _same(got, want), (name, band, got, want)
        if got is not None:
            assert got.dtype == np.float64 and not got.flags.writeable


@pytest.mark.parametrize("name", sorted(NOT_REPRESENTED))
def test_what_the_column_cannot_hold_stays_null(name):
    assert oa.encode(NOT_REPRESENTED[name]) is None
    assert _migration().encode(NOT_REPRESENTED[name]) is None


def test_storage_per_profile():
    assert len(oa.encode(ODD["full"])) == 8 * 40  # 320 B for the default 40 orders


# --- in the service --------------------------------------------------------------------


@pytest.fixture
def fleet(app, client, settings):
    """The 64-wheel test fleet, with a re-profiled wheel, a wheel without profiles, a profile
    with a null amplitude in the band and one without an order of the band (both skipped by
    the forecast), and a profile whose column is NULL (written by an older release)."""
    app.state.runner.stop_sweeping()
    keys = load_fleet(app.state.sessionmaker, settings)
    with app.state.sessionmaker() as s:
        w0 = repo.get_wheel_by_key(s, keys[0])
        s.add(Reprofiling(wheel_id=w0.id, mileage_km=115_000.0,
                          done_at=datetime(2026, 11, 2, 12, tzinfo=UTC)))  # fmt: skip
        s.add(Wheel(key="CR400-0102/1/1/L", trainset="CR400-0102", car=1, axle=1, side="L"))
        for key, how in ((keys[2], "null"), (keys[3], "drop")):
            w = repo.get_wheel_by_key(s, key)
            p = repo.list_profiles(s, w.id)[1]
            doc = dict(p.analysis)
            if how == "null":
                doc["orders"] = [o | {"amplitude_um": None} if o["order"] == 15 else o
                                 for o in doc["orders"]]  # fmt: skip
            else:
                doc["orders"] = [o for o in doc["orders"] if o["order"] != 22]
            p.analysis = doc
            p.order_amplitudes_um = oa.encode(doc)
        p = repo.list_profiles(s, repo.get_wheel_by_key(s, keys[4]).id)[0]
        p.order_amplitudes_um = None
        s.commit()
    return keys


def _all_inputs(app, settings):
    fsvc._BAND_CACHE.clear()
    with app.state.sessionmaker() as s:
        wheels = repo.all_wheels(s)
        bulk = fsvc.load_inputs_bulk(s, wheels, settings)
    fsvc._BAND_CACHE.clear()
    with app.state.sessionmaker() as s:
        one = {w.id: fsvc.load_inputs(s, w, settings) for w in repo.all_wheels(s)}
    return bulk, one


def _assert_same_inputs(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for wid in a:
        x, y = a[wid], b[wid]
        for f in ("key", "radius_m", "profile_id", "mileage_km", "measured", "start_date",
                  "error"):  # fmt: skip
            assert getattr(x, f) == getattr(y, f), (x.key, f)
        assert x.band_amplitude_um.shape == y.band_amplitude_um.shape
        assert x.band_amplitude_um.dtype == y.band_amplitude_um.dtype
        assert np.array_equal(x.band_amplitude_um, y.band_amplitude_um)
        assert x.band_amplitude_um.tobytes() == y.band_amplitude_um.tobytes()


def _null_columns(app, where=None) -> None:
    with app.state.sessionmaker() as s:
        stmt = update(Profile).values(order_amplitudes_um=None)
        s.execute(stmt if where is None else stmt.where(where))
        s.commit()


@pytest.mark.parametrize("band", [None, (1, 40), (35, 45), (22, 22)])
def test_inputs_from_the_column_equal_those_from_the_json(app, settings, fleet, band,
                                                          monkeypatch):  # fmt: skip
    """Bulk and per-wheel, on the column (no analysis JSON read: patched to fail) and on the
    JSON (every column NULL), and a mix; bit for bit, the skipped profiles and the band past
    the analysed orders ((35, 45): every wheel's "no profile") included."""
    if band is not None:
        settings = settings.model_copy(update={"order_band_low": band[0],
                                               "order_band_high": band[1]})  # fmt: skip
    with app.state.sessionmaker() as s:
        n_null = s.query(Profile).filter(Profile.order_amplitudes_um.is_(None)).count()
    assert n_null == 1  # the fixture's older row: every written row has its column
    _null_columns(app, Profile.id < 0)
    with monkeypatch.context() as m:
        real = repo.analyses_of_profiles
        seen = []
        m.setattr(repo, "analyses_of_profiles", lambda s, ids: seen.append(len(ids))
                  or real(s, ids))  # fmt: skip
        col_bulk, col_one = _all_inputs(app, settings)
        assert seen == [1] or seen == [1] * 2  # only the NULL row's analysis (bulk; per wheel)
    _null_columns(app, Profile.id % 2 == 0)
    mix_bulk, mix_one = _all_inputs(app, settings)
    _null_columns(app)
    json_bulk, json_one = _all_inputs(app, settings)
    for got in (col_bulk, col_one, mix_bulk, mix_one, json_one):
        _assert_same_inputs(got, json_bulk)
    if band == (35, 45):
        assert all(i.error == "no profile since the latest re-profiling" for i in col_bulk.values())
    if band is None:  # the two edited profiles are skipped: one profile fewer
        lengths = sorted(len(i.mileage_km) for i in col_bulk.values())
        assert lengths.count(2) == 2 and lengths.count(1) == 1 and lengths.count(0) == 1


def test_profiles_that_did_not_load_the_column_read_it_in_one_query(app, settings, fleet):
    fsvc._BAND_CACHE.clear()
    band = (settings.order_band_low, settings.order_band_high)
    with app.state.sessionmaker() as s:
        profiles = list(s.scalars(select(Profile).order_by(Profile.id)))  # column deferred
        assert all("order_amplitudes_um" not in p.__dict__ for p in profiles)
        got = fsvc._cached_band_amplitudes(s, profiles, band)
        want = {p.id: _json_reading(p.analysis, band) for p in profiles}
    assert set(got) == set(want)
    assert all(_same(got[i], want[i]) for i in want)
    assert sum(v is None for v in got.values()) == 2


def test_an_upload_writes_the_column(client, auth, app):
    from tests.app.helpers import profile_csv

    r = client.post(
        "/api/v1/profiles",
        data={"trainset": "QX-9", "car": "1", "axle": "1", "side": "L",
              "measured_at": "2026-11-01T08:00:00Z", "mileage_km": "1000"},
        files={"file": ("p.csv", profile_csv(20, 8.0, seed=3))},
        headers=auth("uploader"),
    )  # fmt: skip
    assert r.status_code == 201, r.text
    with app.state.sessionmaker() as s:
        p = s.get(Profile, r.json()["id"])
        blob = p.order_amplitudes_um
        assert blob is not None and blob == oa.encode(p.analysis)
        assert len(blob) == 8 * max(o["order"] for o in p.analysis["orders"])
        for band in ((10, 30), (1, 40), (20, 20)):
            assert _same(oa.band(blob, band), _json_reading(p.analysis, band))


def _bulk_from_orm(session, wheels, s):
    """The bulk read as it was before plain rows (helper coord17): the wheels' active
    Profile ORM objects (``load_only`` of the columns read), their band amplitudes by
    ``_cached_band_amplitudes``, each history by ``_history`` and its start reference."""
    from sqlalchemy.orm import load_only

    band = (s.order_band_low, s.order_band_high)
    cols = load_only(
        Profile.id, Profile.wheel_id, Profile.measured_at, Profile.mileage_km, Profile.radius_m,
        Profile.spacing_mm, Profile.content_hash, Profile.samples_uri, Profile.band_max_level_db,
        Profile.band_max_order, Profile.oor_mm, Profile.order_amplitudes_um,
    )  # fmt: skip
    ids = [w.id for w in wheels]
    since = repo.last_reprofiling_mileages(session, ids)
    by_wheel = {}
    for p in repo.active_profiles_of_wheels(session, ids, options=(cols,)):
        rp = since.get(p.wheel_id)
        if rp is None or p.mileage_km >= rp:
            by_wheel.setdefault(p.wheel_id, []).append(p)
    amps = fsvc._cached_band_amplitudes(session, [p for v in by_wheel.values() for p in v], band)
    out, latest = {}, {}
    for w in wheels:
        out[w.id], last = fsvc._history(w, by_wheel.get(w.id, []), since.get(w.id), amps, s)
        if last is not None:
            latest[w.id] = last
    blobs = repo.profile_blobs(session, [p.id for p in latest.values() if not p.samples_uri])
    url = s.effective_samples_url
    for wid, p in latest.items():
        ref = fsvc.StartRef(
            profile_id=p.id, samples_uri=p.samples_uri, samples_url=url if p.samples_uri else None,
            blob=blobs.get(p.id), spacing_mm=float(p.spacing_mm), radius_m=float(p.radius_m),
        )  # fmt: skip
        out[wid] = __import__("dataclasses").replace(out[wid], start_ref=ref)
    return out


@pytest.mark.parametrize("band", [None, (22, 22), (35, 45)])
def test_bulk_inputs_from_plain_rows_equal_those_from_orm_profiles(app, settings, fleet, band):
    """``load_inputs_bulk`` reads plain rows (``repo.input_rows_of_wheels``); every field of
    every wheel's inputs equals the ORM reading's (kept above) — values, types, dtypes and
    the start reference — on the fixture's fleet (a re-profiled wheel, a wheel without
    profiles, null and missing band orders, a NULL column) with a withdrawn latest profile,
    a withdrawn middle one, a wheel whose every profile is withdrawn and an in-row blob."""
    import dataclasses

    if band is not None:
        settings = settings.model_copy(update={"order_band_low": band[0],
                                               "order_band_high": band[1]})  # fmt: skip
    with app.state.sessionmaker() as s:
        now = datetime(2026, 12, 1, tzinfo=UTC)
        ps = repo.list_profiles(s, repo.get_wheel_by_key(s, fleet[5]).id)
        ps[-1].withdrawn_at = now  # the latest withdrawn: the one before starts
        repo.list_profiles(s, repo.get_wheel_by_key(s, fleet[6]).id)[1].withdrawn_at = now
        for p in repo.list_profiles(s, repo.get_wheel_by_key(s, fleet[7]).id):
            p.withdrawn_at = now
        last = repo.latest_profile(s, repo.get_wheel_by_key(s, fleet[8]).id)
        last.samples = oa.encode({}) or b"\x00"  # an in-row blob (its bytes are not decoded)
        last.samples_uri = None
        s.commit()
    fsvc._BAND_CACHE.clear()
    with app.state.sessionmaker() as s:
        wheels = repo.all_wheels(s)
        got = fsvc.load_inputs_bulk(s, wheels, settings)
    fsvc._BAND_CACHE.clear()
    with app.state.sessionmaker() as s:
        want = _bulk_from_orm(s, repo.all_wheels(s), settings)
    assert list(got) == list(want)
    kinds = set()
    for wid, w in want.items():
        g = got[wid]
        for f in dataclasses.fields(fsvc.WheelInputs):
            a, b = getattr(g, f.name), getattr(w, f.name)
            if isinstance(b, np.ndarray):
                assert (a.dtype, a.shape, a.tobytes()) == (b.dtype, b.shape, b.tobytes())
            else:
                assert type(a) is type(b) and a == b, (w.key, f.name)
        for m_got, m_want in zip(g.measured, w.measured, strict=True):
            assert [type(v) for v in m_got.values()] == [type(v) for v in m_want.values()]
        assert type(g.radius_m) is float and all(type(x) is float for x in g.mileage_km)
        if w.key == fleet[7] or w.error:
            kinds.add("no profile")
        if w.start_ref is not None and w.start_ref.blob is not None:
            kinds.add("in-row")
    # (35, 45): past the analysed orders, no wheel has a profile to start from
    assert kinds == ({"no profile"} if band == (35, 45) else {"no profile", "in-row"})
    if band is None:  # the withdrawn latest left out: 2 of its 3 profiles
        assert [len(got[w.id].mileage_km) for w in wheels if w.key == fleet[5]] == [2]
