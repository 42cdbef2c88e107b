"""The upload-time refresh's reads and write (issue 17, uploads at speed): the re-profilings
the upload's mileage check read are not read again, the wheel's stored row is known from the
trainset's forecast rows (one query instead of two), and the row is written by one statement.
The stored forecast equals the one of the path before (its own re-profiling query, the row
read and written through the session) — the same values, not only close ones."""

from __future__ import annotations

import json

import pytest

from app.db import repositories as repo
from app.services import forecasts as fsvc
from tests.app.helpers import form, profile_csv

pytestmark = pytest.mark.db

KEY = "CR400-0101.1.4.L"


def _upload(client, auth, mileage_km, amp, seed, day, axle=4):
    r = client.post(
        "/api/v1/profiles",
        files={"file": ("p.csv", profile_csv(20, amp, seed=seed))},
        data=form(axle=axle, mileage_km=mileage_km, measured_at=f"2026-11-{day:02d}T08:00:00Z"),
        headers=auth("uploader"),
    )
    assert r.status_code == 201, r.text


def _doc(session, wheel_id):
    return json.loads(json.dumps(fsvc.latest_forecast(session, wheel_id).result))


def _old_path(session, wheel, s):
    """The refresh as before: the latest re-profiling by its own query, the stored row read
    through the session, then updated through it (``store_latest``)."""
    calls = []
    real = repo.last_reprofiling

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    repo.last_reprofiling = counted
    try:
        inputs = fsvc.load_inputs(session, wheel, s)
    finally:
        repo.last_reprofiling = real
    assert calls == [1]
    config, limits = fsvc.upload_config(s), fsvc.limits_of(s)
    g, note = fsvc.growth_rates(config, inputs.radius_m)
    fit = fsvc.own_fit(inputs, g, limits.band)
    stored = fsvc.stored_fleet(session, [wheel.trainset])
    prior = fsvc.fleet_prior_for(
        session, [wheel.trainset], {wheel.id: fit}, fits=[(w, f) for w, f, _ in stored]
    )
    cal = fsvc.calibration_for(fit, prior)
    from app.services.shape_choice import candidate_shapes
    from wheelpoly_core.prognosis.model_choice import SkillRecords

    fleet = SkillRecords.concat([r for w, _, r in stored if w != wheel.id])
    plan = fsvc.shape_plan_for(inputs, g, limits.band, cal, (), fleet=fleet,
                               candidates=candidate_shapes(session, s))  # fmt: skip
    doc = fsvc.compute(
        inputs, g, cal, limits, speed_kmh=config.max_speed_kmh,
        km_per_day=s.forecast_km_per_day, horizon_km=s.forecast_horizon_km,
        notes=(note,) if note else (), n_points=fsvc.TRAJECTORY_POINTS, risk=s.forecast_risk,
        shapes=plan,
    )  # fmt: skip
    doc["operating_profile"] = config.to_dict() | {"km_per_day": s.forecast_km_per_day}
    own = fsvc.own_fit_doc(fit, plan.own)
    return fsvc.store_latest(session, wheel.id, wheel.trainset, doc, mode="screening", own=own)


def test_an_upload_after_a_reprofiling_stores_the_forecast_of_the_plain_path(app, client, auth):
    """A wheel re-profiled at 112 000 km with profiles before and after it: the forecast the
    upload stored (re-profilings from the mileage check, the row known from the trainset's
    rows, one UPDATE) equals the one of the path before, value for value, and starts at the
    re-profiling (only the profiles after it)."""
    s = app.state.settings
    # first a second wheel of the trainset: the fleet prior and records pool its stored row
    for i, (km, amp) in enumerate(((114_000.0, 5.0), (120_000.0, 7.5), (126_000.0, 10.0))):
        _upload(client, auth, km, amp, seed=20 + i, day=6 + i, axle=3)
    for i, (km, amp) in enumerate(((100_000.0, 8.0), (105_000.0, 9.0), (110_000.0, 10.0))):
        _upload(client, auth, km, amp, seed=i, day=1 + i)
    r = client.post(f"/api/v1/wheels/{KEY}/reprofilings",
                    json={"done_at": "2026-11-05T00:00:00Z", "mileage_km": 112_000.0},
                    headers=auth("uploader"))  # fmt: skip
    assert r.status_code == 201, r.text
    for i, (km, amp) in enumerate(((114_000.0, 4.0), (120_000.0, 6.0), (126_000.0, 8.0))):
        _upload(client, auth, km, amp, seed=10 + i, day=6 + i)
    with app.state.sessionmaker() as session:
        wheel = repo.get_wheel_by_key(session, KEY)
        fast = _doc(session, wheel.id)
        fast_own = fsvc.latest_forecast(session, wheel.id).own_fit
        assert [m["mileage_km"] for m in fast["measured"]] == [2_000.0, 8_000.0, 14_000.0]
        session.rollback()
        fsvc._BAND_CACHE.clear()  # the stored analyses read again too
        row = _old_path(session, wheel, s)
        assert row is not None and row.profile_id == fast["profile_id"]
        session.commit()
        plain = _doc(session, wheel.id)
        plain_own = fsvc.latest_forecast(session, wheel.id).own_fit
    assert plain == fast
    assert plain_own == fast_own


def test_the_refresh_write_keeps_the_rules_of_the_session_write(app, client, auth):
    """The one-statement write: a row object already in the session sees the new values;
    the returned values are the stored ones (not a session object); a forecast from an older
    profile than the stored one's is not stored; a wheel with nothing to start from loses
    its row (deleted through the session)."""
    s = app.state.settings
    for i, (km, amp) in enumerate(((100_000.0, 8.0), (105_000.0, 9.0), (110_000.0, 10.0))):
        _upload(client, auth, km, amp, seed=i, day=1 + i)
    with app.state.sessionmaker() as session:
        wheel = repo.get_wheel_by_key(session, KEY)
        wheel_id = wheel.id
        held = fsvc.latest_forecast(session, wheel.id)
        first_time = held.updated_at
        out = fsvc.refresh_forecast(session, wheel, s)
        assert out is not None and out not in session and type(out.result) is dict
        assert held.updated_at > first_time  # expired and read again: the written row
        assert held.updated_at == out.updated_at and held.profile_id == out.profile_id
        assert held.km_to_alarm == out.km_to_alarm and held.own_fit == out.own_fit
        session.commit()
        latest = held.profile_id
        # a forecast of an older profile than the stored one: not stored
        newest = repo.latest_profile(session, wheel.id)
        doc = dict(held.result, profile_id=newest.id - 1)
        entry = (wheel.id, wheel.trainset, doc, b"{}", None)
        assert fsvc.store_latest_many(session, [entry], mode="screening",
                                      stored={wheel.id: latest}) == set()  # fmt: skip
        session.rollback()
        # nothing since a re-profiling: the row goes
    r = client.post(f"/api/v1/wheels/{KEY}/reprofilings",
                    json={"done_at": "2026-11-05T00:00:00Z", "mileage_km": 112_000.0},
                    headers=auth("uploader"))  # fmt: skip
    assert r.status_code == 201, r.text
    with app.state.sessionmaker() as session:
        assert fsvc.latest_forecast(session, wheel_id) is None


def test_the_refresh_applies_the_latest_shape_choice_read_with_the_trainset_rows(app, client, auth):
    """The latest stored shape choice comes with the trainset's forecast rows (one
    statement): the shapes it names are the candidates of the next upload's forecast, as
    ``candidate_shapes`` reads them by its own query; a later choice applies at once (read
    in every refresh, nothing kept between them but the check of a name set); a choice
    naming an unknown shape means every shape."""
    from app.services.shape_choice import candidate_shapes

    s = app.state.settings
    for i, (km, amp) in enumerate(((100_000.0, 8.0), (105_000.0, 9.0), (110_000.0, 10.0))):
        _upload(client, auth, km, amp, seed=i, day=1 + i)
    with app.state.sessionmaker() as session:
        wheel = repo.get_wheel_by_key(session, KEY)
        rows, latest = repo.trainset_forecast_rows(session, wheel.trainset)
        assert [r[0] for r in rows] == [wheel.id] and latest is None
        assert candidate_shapes(session, s, latest=latest) == candidate_shapes(session, s)
        assert set(_doc(session, wheel.id)["shapes"]["weights"]) > {"recent"}
        assert repo.trainset_forecast_rows(session, "NO-SUCH-SET") == ([], repo.NOT_READ)
    choices = (
        ("recent", {"recent"}),
        ("physics,recent", {"physics", "recent"}),
        ("physics,no_such_shape", None),
    )
    for day, (shapes, want) in enumerate(choices, start=4):
        with app.state.sessionmaker() as session:
            repo.add_shape_choice(
                session, shapes=shapes, chosen=True, meets_targets=True, reason="test",
                n_histories=1, n_scored=1, evidence={},
            )  # fmt: skip
            session.commit()
            _, latest = repo.trainset_forecast_rows(session, "CR400-0101")
            assert latest == shapes
            assert candidate_shapes(session, s, latest=latest) == candidate_shapes(session, s)
        _upload(client, auth, 100_000.0 + 5_000.0 * day, 6.0 + day, seed=day, day=day)
        with app.state.sessionmaker() as session:
            weights = _doc(session, wheel.id)["shapes"]["weights"]
            if want is None:  # unknown: every shape weighed, as with no choice
                assert candidate_shapes(session, s, latest=shapes) == "all"
                assert len(weights) > 2
            else:
                assert set(weights) <= want and set(weights) & want


def test_a_refresh_without_the_fresh_analysis_reanalyses_lean_to_the_same_forecast(
    app, client, auth, monkeypatch
):
    """A refresh that re-analyses the latest profile's stored samples (the deferred drainer,
    a correction, a withdrawal) analyses them without the flat search and third-octave
    bands, which the forecast's start does not read: the stored forecast is the one of the
    full analysis, value for value."""
    import wheelpoly_core.analysis as an

    s = app.state.settings
    for i, (km, amp) in enumerate(((100_000.0, 8.0), (105_000.0, 9.0), (110_000.0, 10.0))):
        _upload(client, auth, km, amp, seed=i, day=1 + i)
    real = an.analyze_profile
    seen = []

    def spy(*a, full=False, **k):
        seen.append(dict(k))
        if full:
            k.pop("flats", None), k.pop("third_octave", None)
        return real(*a, **k)

    docs = {}
    for full in (False, True):
        monkeypatch.setattr(
            an, "analyze_profile", lambda *a, full=full, **k: spy(*a, full=full, **k)
        )
        with app.state.sessionmaker() as session:
            wheel = repo.get_wheel_by_key(session, KEY)
            assert fsvc.refresh_forecast(session, wheel, s) is not None
            session.commit()
            docs[full] = _doc(session, wheel.id)
    assert seen[0] == {"radius_m": seen[0]["radius_m"], "third_octave": False, "flats": False}
    assert docs[False] == docs[True]
