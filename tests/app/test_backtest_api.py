"""``GET /api/v1/fleet/backtest``: a trainset's re-profiling periods as histories, the truth
and the baselines against hand-computed values, roles, problem+json errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.app.helpers import level_db, upload_order20

TS = "CR400-0101"
A, B = f"{TS}/1/1/L", f"{TS}/1/2/L"  # wheel keys (URLs spell them with dots)
# wheel B: order 20 at 10, 16, 25, 50 µm at 0 … 30 000 km (17.0, 21.1, 24.9, 31.0 dB)
AMPS = (10.0, 16.0, 25.0, 50.0)
MILES = (0.0, 10_000.0, 20_000.0, 30_000.0)
BASE_KM = 500_000.0


def _upload(client, auth, axle, mileage_km, amp, seed, day):
    upload_order20(client, auth, TS, axle, BASE_KM + mileage_km, amp, seed, day)


@pytest.fixture
def fleet(app, client, auth, monkeypatch):
    from app.services import forecasts

    app.state.settings.forecast_on_upload = False
    # a flat growth source: the mapping is tested here, not the screening model
    monkeypatch.setattr(forecasts, "growth_rates", lambda config, r: (np.full(40, 0.1), None))
    for i, (d, a) in enumerate(zip(MILES, AMPS, strict=True)):
        _upload(client, auth, 2, d, a, seed=10 + i, day=i)
    # wheel A: a period of 3 profiles, a re-profiling at +40 000 km, then 3 more
    for i, (d, a) in enumerate(((0.0, 9.0), (15_000.0, 14.0), (30_000.0, 20.0))):
        _upload(client, auth, 1, d, a, seed=20 + i, day=10 + i)
    r = client.post(
        f"/api/v1/wheels/{TS}.1.1.L/reprofilings",
        json={"done_at": "2026-01-20T08:00:00Z", "mileage_km": BASE_KM + 40_000.0,
              "radius_m": 0.43},
        headers=auth("uploader"),
    )  # fmt: skip
    assert r.status_code in (200, 201), r.text
    for i, (d, a) in enumerate(((41_000.0, 8.0), (51_000.0, 11.0), (61_000.0, 15.0))):
        _upload(client, auth, 1, d, a, seed=30 + i, day=24 + i)


def _get(client, auth, role="planner", **params):
    return client.get("/api/v1/fleet/backtest", params={"trainset": TS, **params},
                      headers=auth(role))  # fmt: skip


def test_periods_truth_and_baselines_by_hand(client, auth, fleet):
    r = _get(client, auth, wheels="true")
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["trainset"] == TS and doc["split"] == {"hide_last": 1}
    rows = {w["key"]: w for w in doc["wheels"]}
    assert set(rows) == {f"{A}@start", f"{A}@{BASE_KM + 40_000:.0f}", f"{B}@start"}
    assert [rows[k]["n_profiles"] for k in sorted(rows)] == [3, 3, 4]
    # the second period of A counts its mileage from the re-profiling; its last profile hidden,
    # the forecast starts at 51 000 − 40 000 km
    assert rows[f"{A}@{BASE_KM + 40_000:.0f}"]["start_mileage_km"] == pytest.approx(11_000.0)
    b = rows[f"{B}@start"]
    lv = [level_db(a) for a in AMPS]
    # truth: 24.95 → 30.97 dB between 20 000 and 30 000 km, 30 dB interpolated linearly
    true = (30.0 - lv[2]) / (lv[3] - lv[2]) * 10_000.0
    assert b["truth"]["distance_km"] == pytest.approx(true, rel=2e-3)
    assert b["truth"]["dominant_order"] == 20
    # the line through the shown last two points (16 and 25 µm)
    two = (30.0 - lv[2]) / ((lv[2] - lv[1]) / 10_000.0)
    ans = b["answers"]["last_two_points"]
    assert ans["distance_km"] == pytest.approx(two, rel=2e-3)
    assert ans["error_km"] == pytest.approx(two - true, rel=5e-3)
    assert ans["outcome"] == "hit"
    # the periods of A never reach the alarm: censored truth
    assert all(rows[k]["truth"]["distance_km"] is None for k in rows if k.startswith(A))
    assert set(doc["forecasters"]) >= {"wheelpoly", "last_two_points", "exponential_um"}


def test_split_options(client, auth, fleet):
    doc = _get(client, auth, keep_first=2).json()
    assert doc["split"] == {"keep_first": 2} and doc["n_wheels"] == 3
    doc = _get(client, auth, hide_after_km=12_000).json()
    # B shows 0 and 10 000 km, A's second period 1 000 and 11 000 km since its re-profiling;
    # A's first period only its profile at 0 km: skipped
    assert doc["n_wheels"] == 2 and len(doc["skipped"]) == 1


def test_errors_are_problems(client, auth, fleet):
    r = _get(client, auth, role="reader")
    assert r.status_code == 403
    r = client.get("/api/v1/fleet/backtest", params={"trainset": "NOPE"}, headers=auth("planner"))
    assert r.status_code == 404 and r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["errors"][0]["field"] == "trainset"
    r = _get(client, auth, hide_last=1, keep_first=3)
    assert r.status_code == 422 and "at most one" in r.json()["detail"]
    r = _get(client, auth, keep_first=1)
    assert r.status_code == 422
    r = _get(client, auth, hide_last=9)  # nothing shown anywhere
    assert r.status_code == 422 and "nothing to backtest" in r.json()["detail"]
    r = _get(client, auth, horizon_km="nan")
    assert r.status_code == 422
    assert math.isfinite(_get(client, auth).json()["horizon_km"])
