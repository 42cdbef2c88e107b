"""The upload-time forecast refresh's shortcuts (issue 10, benchmark: upload latency) give the
forecast of the plain path: the upload's fresh analysis instead of re-analysing the stored
samples, and the stored order amplitudes (or the cached band amplitudes) instead of the
stored analysis JSON."""

from __future__ import annotations

import pytest
from sqlalchemy import update

from app.db import repositories as repo
from app.db.models import Profile, Wheel
from app.services import forecasts as fsvc
from app.services.shape_choice import candidate_shapes
from tests.app.helpers import form, profile_csv

pytestmark = pytest.mark.db

WHEEL = "CR400-0101.1.4.L"


def _stored(app):
    with app.state.sessionmaker() as session:
        wheel = session.query(Wheel).one()
        return dict(fsvc.latest_forecast(session, wheel.id).result)


def test_refresh_without_shortcuts_stores_the_same_forecast(app, client, auth, monkeypatch):
    import wheelpoly_core.analysis as an

    calls = []
    real = an.analyze_profile
    monkeypatch.setattr(an, "analyze_profile", lambda *a, **k: calls.append(1) or real(*a, **k))
    for i, (d, a) in enumerate(((0.0, 8.0), (10_000.0, 10.0), (20_000.0, 12.5))):
        r = client.post(
            "/api/v1/profiles",
            files={"file": ("p.csv", profile_csv(20, a, seed=i))},
            data=form(mileage_km=100_000.0 + d, measured_at=f"2026-11-{i + 1:02d}T08:00:00Z"),
            headers=auth("uploader"),
        )
        assert r.status_code == 201, r.text
    assert len(calls) == 3  # one analysis per upload: the forecast reused it
    fast = _stored(app)  # made at upload time from the fresh analysis and the cache
    assert fast["km_to_alarm"] is not None and fast["calibration"]["source"] == "wheel"
    for column in (True, False):
        fsvc._BAND_CACHE.clear()
        with app.state.sessionmaker() as session:
            if not column:  # rows of a release before 0009: the analysis JSON is read
                session.execute(update(Profile).values(order_amplitudes_um=None))
            wheel = session.query(Wheel).one()
            latest = repo.latest_profile(session, wheel.id)
            # no latest_analysis: the stored samples are re-analysed; empty cache: the
            # stored order amplitudes read (or the JSON where they are NULL)
            assert fsvc.refresh_forecast(session, wheel, app.state.settings, latest=latest)
            session.commit()
        assert len(calls) == 4 + (not column)
        plain = _stored(app)
        assert plain["profile_id"] == fast["profile_id"]
        for key in ("km_to_alarm", "recommended_reprofiling_km"):
            assert plain[key] == pytest.approx(fast[key], rel=1e-12), key
        assert plain["limiting_threshold"] == fast["limiting_threshold"]
        assert plain["thresholds"] == fast["thresholds"]
        assert plain["trajectory"] == fast["trajectory"]
        # the column needs no cache; the JSON's readings are cached
        assert len(fsvc._BAND_CACHE) == (0 if column else 3)


def _old_refresh_doc(session, wheel, s):
    """The upload-time refresh's document and own-fit JSON as computed before the parsed
    stored fits were kept (issue 17): every stored own-fit row parsed, the fleet records
    pooled from the parsed rows."""
    inputs = fsvc.load_inputs(session, wheel, s)
    config = fsvc.upload_config(s)
    limits = fsvc.limits_of(s)
    g, note = fsvc.growth_rates(config, inputs.radius_m)
    fit = fsvc.own_fit(inputs, g, limits.band)
    rows = repo.stored_own_fits(session, [wheel.trainset])
    prior = fsvc.fleet_prior_for(session, [wheel.trainset], {wheel.id: fit}, rows=rows)
    cal = fsvc.calibration_for(fit, prior)
    plan = fsvc.shape_plan_for(inputs, g, limits.band, cal, rows,
                               candidates=candidate_shapes(session, s))  # fmt: skip
    doc = fsvc.compute(
        inputs, g, cal, limits, speed_kmh=config.max_speed_kmh,
        km_per_day=s.forecast_km_per_day, horizon_km=s.forecast_horizon_km,
        notes=(note,) if note else (), n_points=fsvc.TRAJECTORY_POINTS, risk=s.forecast_risk,
        shapes=plan,
    )  # fmt: skip
    doc["operating_profile"] = config.to_dict() | {"km_per_day": s.forecast_km_per_day}
    return doc, fsvc.own_fit_doc(fit, plan.own)


def test_kept_stored_fits_give_the_forecasts_of_the_parsed_rows(app, client, auth, settings):
    """The upload-time refresh pools its trainset's stored own fits from a process cache
    of the parsed rows (by a digest of their JSON text) and its fits of the same inputs from
    ``calibration.fit_wheel``'s: each stored forecast and own fit equals the one computed
    from every row parsed anew (the formulation before); the cache gives the values of
    parsing the rows, and a row rewritten since is parsed again."""
    import json

    from tests.app.fleet_helpers import TRAINSET, load_fleet
    from wheelpoly_core.prognosis import calibration as cb
    from wheelpoly_core.prognosis.model_choice import SkillRecords

    keys = load_fleet(app.state.sessionmaker, settings)
    # a fourth profile on two wheels (histories of their own, with an own held-out fit)
    for j, key in enumerate(keys[:2]):
        car, axle, side = key.split("/")[1:]
        r = client.post(
            "/api/v1/profiles",
            files={"file": ("p.csv", profile_csv(20, 15.0 + 3 * j, seed=50 + j))},
            data=form(
                trainset=TRAINSET,
                car=car,
                axle=axle,
                side=side,
                mileage_km=130_000.0 + 1_000 * j,
                measured_at=f"2026-11-{10 + j:02d}T08:00:00Z",
            ),
            headers=auth("uploader"),
        )
        assert r.status_code == 201, r.text
    s = app.state.settings
    with app.state.sessionmaker() as session:
        wheels = [repo.get_wheel_by_key(session, k) for k in keys]
        for w in wheels:  # every wheel with a stored forecast and own fit
            fsvc.refresh_forecast(session, w, s)
        session.commit()
    for cold in (True, False):
        if cold:
            fsvc._OWN_CACHE.clear()
            cb._FIT_CACHE.clear()
        with app.state.sessionmaker() as session:
            for w in [repo.get_wheel_by_key(session, k) for k in (*keys[:3], keys[-1])]:
                want, want_own = _old_refresh_doc(session, w, s)
                row = fsvc.refresh_forecast(session, w, s)
                assert row is not None
                session.commit()
                assert type(row.result) is dict  # the document, not its encoded text
                session.expunge_all()  # read back: the orjson text parses to the same values
                got = fsvc.latest_forecast(session, w.id)
                assert got is not row and got.result == row.result
                assert json.loads(json.dumps(got.result)) == json.loads(json.dumps(want))
                assert got.own_fit == want_own
                assert got.result["shapes"]["n_records_fleet"] > 0  # pooled from the rows
    with app.state.sessionmaker() as session:
        rows = repo.stored_own_fits(session, [TRAINSET])
        kept = fsvc.stored_fleet(session, [TRAINSET])
        assert [w for w, _, _ in kept] == [w for w, _ in rows] and len(rows) == 64
        for (_wid, d), (_, fit, rec) in zip(rows, kept, strict=True):
            assert fit == fsvc._fit_from_dict(d) and fit is not None
            want = SkillRecords.from_dict((d or {}).get("skill"))
            assert (rec is None) == (want is None)
            if rec is not None:
                assert rec.horizon_km.tobytes() == want.horizon_km.tobytes()
                assert rec.error_db.tobytes() == want.error_db.tobytes()
        again = fsvc.stored_fleet(session, [TRAINSET])
        assert all(a[1] is b[1] and a[2] is b[2] for a, b in zip(kept, again, strict=True))
        # a row rewritten (another fit): parsed again, the others kept
        wid, d = rows[0]
        changed = dict(d, multiplier=d["multiplier"] + 0.25)
        fc = fsvc.latest_forecast(session, wid)
        fc.own_fit = changed
        session.commit()
        after = {w: (f, r) for w, f, r in fsvc.stored_fleet(session, [TRAINSET])}
        assert after[wid][0] == fsvc._fit_from_dict(changed) != kept[0][1]
        assert all(after[w][0] is f for w, f, _ in kept[1:] if w != wid)
