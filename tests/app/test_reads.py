"""Reads: wheels, a wheel, its profiles/recordings, history, re-profilings, statistics,
EN 15313 calculators, key administration, operational endpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from tests.app.helpers import form, level_db, profile_csv, recording_csv

W = "/api/v1/wheels/CR400-0101.1.4.L"


def _profile(client, auth, amplitude_um, order=20, seed=None, **fields):
    r = client.post(
        "/api/v1/profiles", files={"file": ("p.csv", profile_csv(order, amplitude_um, seed=seed))},
        data=form(**fields), headers=auth("uploader"),
    )  # fmt: skip
    assert r.status_code in (200, 201), r.text
    return r.json()


def _recording(client, auth, rms_g, seed=0, **fields):
    r = client.post(
        "/api/v1/axlebox-recordings", files={"file": ("a.csv", recording_csv(rms_g, seed=seed))},
        data=form(**fields), headers=auth("uploader"),
    )  # fmt: skip
    assert r.status_code == 201, r.text
    return r.json()


def test_wheels_list_and_detail(client, auth):
    _profile(client, auth, 25.0)
    _profile(client, auth, 5.0, side="R")
    _profile(client, auth, 5.0, order=12, trainset="T2")
    h = auth("reader")
    all_ = client.get("/api/v1/wheels", headers=h).json()
    assert [w["key"] for w in all_] == ["CR400-0101/1/4/L", "CR400-0101/1/4/R", "T2/1/4/L"]
    assert all_[0]["status"] == "watch" and all_[0]["url_key"] == "CR400-0101.1.4.L"
    t2 = client.get("/api/v1/wheels", params={"trainset": "T2"}, headers=h).json()
    assert [w["key"] for w in t2] == ["T2/1/4/L"]
    w = client.get(W, headers=h).json()
    assert (w["trainset"], w["car"], w["axle"], w["side"]) == ("CR400-0101", 1, 4, "L")
    assert w["n_profiles"] == 1 and w["n_recordings"] == 0
    assert client.get("/api/v1/wheels/not-a-key", headers=h).status_code == 404
    assert client.get("/api/v1/wheels/CR400-0101.9.9.L", headers=h).status_code == 404


def test_wheel_profiles_and_recordings(client, auth):
    _profile(client, auth, 10.0, mileage_km=1000)
    _profile(client, auth, 20.0, mileage_km=5000)
    _recording(client, auth, 5.0, mileage_km=1200)
    h = auth("reader")
    ps = client.get(f"{W}/profiles", headers=h).json()
    assert [p["mileage_km"] for p in ps] == [1000.0, 5000.0]
    assert ps[1]["band_max_level_db"] == pytest.approx(level_db(20.0), abs=1e-6)
    rs = client.get(f"{W}/axlebox-recordings", headers=h).json()
    assert len(rs) == 1 and rs[0]["mileage_km"] == 1200.0


def test_history_since_reprofiling(client, auth):
    h = auth("reader")
    _profile(client, auth, 40.0, mileage_km=100_000)  # before the turning: left out
    turning = {"done_at": "2026-06-01T00:00:00Z", "mileage_km": 110_000, "radius_m": 0.43}
    rp = client.post(f"{W}/reprofilings", json=turning, headers=auth("uploader"))
    assert rp.status_code == 201
    for i, a in enumerate((5.0, 10.0, 20.0)):
        _profile(client, auth, a, mileage_km=111_000 + 10_000 * i)
    _recording(client, auth, 8.0, mileage_km=121_500)
    hist = client.get(f"{W}/history", headers=h).json()
    assert hist["reprofiling"]["mileage_km"] == 110_000
    assert hist["orders"] == list(range(1, 41))
    since = [p["mileage_since_reprofiling_km"] for p in hist["profiles"]]
    assert since == [1000.0, 11000.0, 21000.0]
    k = hist["orders"].index(20)
    levels = [p["levels_db"][k] for p in hist["profiles"]]
    assert levels == pytest.approx([level_db(a) for a in (5.0, 10.0, 20.0)], abs=1e-6)
    # doubling the amplitude adds 20·log10(2) = 6.02 dB
    assert levels[2] - levels[1] == pytest.approx(20 * math.log10(2), abs=1e-9)
    (rec,) = hist["recordings"]
    assert rec["mileage_since_reprofiling_km"] == 11500.0
    assert rec["rms_p99_85_g"] == pytest.approx(8.0, rel=2e-3)
    full = client.get(f"{W}/history", params={"all": "true"}, headers=h).json()
    assert len(full["profiles"]) == 4
    rps = client.get(f"{W}/reprofilings", headers=h).json()
    assert [(r["mileage_km"], r["radius_m"]) for r in rps] == [(110_000.0, 0.43)]


def test_reprofiling_creates_wheel_on_first_sight(client, auth):
    r = client.post("/api/v1/wheels/T9.2.3.R/reprofilings",
                    json={"done_at": "2026-06-01T08:00:00+02:00", "mileage_km": 5},
                    headers=auth("uploader"))  # fmt: skip
    assert r.status_code == 201
    assert r.json()["done_at"] == "2026-06-01T06:00:00Z"
    w = client.get("/api/v1/wheels/T9.2.3.R", headers=auth("reader")).json()
    assert w["key"] == "T9/2/3/R" and w["status"] == "unknown"


def test_correlation_acceleration_vs_roughness(client, auth):
    # four wheels; the peak RMS is an exact linear function of the order-20 level:
    # y = 2 + 0.5·L  →  Pearson r = 1, slope 0.5, intercept 2 (within the RMS estimate, 0.2 %)
    for i, a in enumerate((5.0, 10.0, 20.0, 40.0)):
        pos = {"car": i + 1, "mileage_km": 1000.0 * (i + 1)}
        _profile(client, auth, a, **pos)
        _recording(client, auth, 2 + 0.5 * level_db(a), seed=i, **pos)
    r = client.get("/api/v1/statistics/correlation", params={"order": 20},
                   headers=auth("reader"))  # fmt: skip
    assert r.status_code == 200, r.text
    c = r.json()["correlation"]
    assert c["n"] == 4
    assert c["pearson_r"] == pytest.approx(1.0, abs=1e-4)
    assert c["slope"] == pytest.approx(0.5, rel=5e-3)
    assert c["intercept"] == pytest.approx(2.0, abs=0.05)
    assert len(r.json()["pairs"]) == 4
    # amplitude instead of level, at the band's dominant order (20 here): y is linear in
    # log(a), so Pearson r < 1 while Spearman ρ = 1 (monotone)
    r = client.get("/api/v1/statistics/correlation", params={"x_metric": "amplitude_um"},
                   headers=auth("reader"))  # fmt: skip
    c = r.json()["correlation"]
    assert [p["x"] for p in r.json()["pairs"]] == pytest.approx([5.0, 10.0, 20.0, 40.0])
    # reference: scipy on the designed pairs (x = a, y = 2 + 0.5·L(a)); y carries the RMS
    # estimate's 0.2 %, which moves r by < 1e-3
    x = np.array([5.0, 10.0, 20.0, 40.0])
    y = 2 + 0.5 * np.array([level_db(a) for a in x])
    ref = stats.linregress(x, y)
    assert c["spearman_rho"] == pytest.approx(1.0, abs=1e-12)
    assert c["pearson_r"] == pytest.approx(ref.rvalue, abs=1e-3)
    assert ref.rvalue < 0.99  # the log shape is visible: not a perfect line
    assert c["slope"] == pytest.approx(ref.slope, rel=5e-3)


def test_correlation_left_vs_right_and_insufficient(client, auth):
    h = auth("reader")
    # too few pairs → 422 naming the problem
    r = client.get("/api/v1/statistics/correlation", params={"order": 20}, headers=h)
    assert r.status_code == 422
    assert r.headers["content-type"].startswith("application/problem+json")
    for i, a in enumerate((5.0, 10.0, 20.0)):
        _profile(client, auth, a, car=i + 1)
        _profile(client, auth, a * 1.1, car=i + 1, side="R", seed=i)  # right = left + 0.83 dB
    r = client.get("/api/v1/statistics/correlation",
                   params={"kind": "left_vs_right", "order": 20}, headers=h)  # fmt: skip
    assert r.status_code == 200, r.text
    (c,) = r.json()["correlations"]
    assert c["order"] == 20 and c["n"] == 3
    assert c["slope"] == pytest.approx(1.0, abs=0.01)
    assert c["intercept"] == pytest.approx(20 * math.log10(1.1), abs=0.05)


def test_en15313_calculators(client, auth):
    h = auth("reader")
    # shipped table: OOR 0.5 mm above 200 km/h for D > 0.84 m; flat 30 mm for ≤ 18 t,
    # > 200 km/h, 0.84 < D ≤ 1 m
    oor = client.get("/api/v1/standards/en15313/oor",
                     params={"deviation_mm": 0.6, "speed_kmh": 300, "diameter_m": 0.92},
                     headers=h).json()  # fmt: skip
    assert oor["limit_mm"] == 0.5 and oor["pass"] is False
    assert oor["margin_mm"] == pytest.approx(-0.1)
    flat = client.get("/api/v1/standards/en15313/flat",
                      params={"length_mm": 20, "axle_load_t": 17, "speed_kmh": 300,
                              "diameter_m": 0.92}, headers=h).json()  # fmt: skip
    assert flat["limit_mm"] == 30.0 and flat["pass"] is True
    bad = client.get("/api/v1/standards/en15313/oor",
                     params={"deviation_mm": 0.1, "speed_kmh": 300, "diameter_m": 2.5},
                     headers=h)  # fmt: skip
    assert bad.status_code == 422
    assert bad.json()["errors"][0]["field"] == "diameter_m"


def test_keys_admin(client, auth):
    a = auth("admin")
    r = client.post("/api/v1/keys", json={"role": "reader", "name": "wall screen"}, headers=a)
    assert r.status_code == 201
    token, kid = r.json()["token"], r.json()["id"]
    assert client.get("/api/v1/wheels", headers={"X-API-Key": token}).status_code == 200
    assert (
        client.get("/api/v1/wheels", headers={"Authorization": f"Bearer {token}"}).status_code
        == 200
    )
    listed = client.get("/api/v1/keys", headers=a).json()
    assert all("token" not in k or k["token"] is None for k in listed)
    assert client.delete(f"/api/v1/keys/{kid}", headers=a).json()["revoked_at"] is not None
    assert client.get("/api/v1/wheels", headers={"X-API-Key": token}).status_code == 401
    assert client.delete("/api/v1/keys/999999", headers=a).status_code == 404


def test_keys_are_stored_hashed(app, keys):
    from sqlalchemy import select

    from app.core.security import hash_token
    from app.db.models import ApiKey

    with app.state.sessionmaker() as s:
        stored = set(s.scalars(select(ApiKey.key_hash)))
    assert not set(keys.values()) & stored
    assert {hash_token(t) for t in keys.values()} == stored


def test_ops_endpoints(client):
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200
    from app.db.migrate import head_revision

    assert ready.json()["revision"] == head_revision()
    client.get("/healthz")
    m = client.get("/metrics")
    assert m.status_code == 200
    assert 'wheelpoly_http_requests_total{method="GET",route="/healthz",status="200"}' in m.text
    docs = client.get("/docs")
    assert docs.status_code == 200
    # served by the app itself: no CDN (the machines here have no internet)
    assert "/docs/static/swagger-ui-bundle.js" in docs.text and "cdn." not in docs.text
    assert client.get("/docs/static/swagger-ui-bundle.js").status_code == 200
    assert "cdn." not in client.get("/redoc").text
    spec = client.get("/openapi.json").json()
    assert "/api/v1/fleet/health" in spec["paths"]


def test_readyz_refuses_an_unmigrated_database(tmp_path):
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app

    s = Settings(database_url=f"sqlite:///{tmp_path / 'empty.db'}", migrate_on_startup=False,
                 data_dir=tmp_path)  # fmt: skip
    app = create_app(s)
    # no lifespan: the schema is never created
    c = TestClient(app)
    r = c.get("/readyz")
    assert r.status_code == 503
    assert "head" in r.json()["detail"]
    app.state.engine.dispose()
