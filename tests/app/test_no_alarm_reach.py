"""Issue 15: a wheel whose forecast reaches no alarm says how far that statement reaches —
the conformal band's verified distance (the 20th longest held-out horizon of the fleet's and
its own records, here fewer: the shortest) — in its forecast JSON, its health reason and the
re-profiling plan, when that is short of the horizon."""

from __future__ import annotations

import numpy as np
import pytest

from tests.app.helpers import upload_order20

TS = "CR400-0101"
BASE_KM = 300_000.0
MILES = (0.0, 10_000.0, 20_000.0, 30_000.0, 40_000.0)


@pytest.mark.db
def test_a_null_recommendation_states_its_verified_reach(app, client, auth, monkeypatch):
    from app.services import forecasts

    s = app.state.settings
    s.forecast_horizon_km = 60_000.0
    monkeypatch.setattr(forecasts, "growth_rates", lambda config, r: (np.full(40, 0.1), None))
    # three wheels growing at a steady 3 dB per 10 000 km (×√2 in µm per step): every shape
    # predicts them well, so the band is narrow; their held-out forecasts reach 10 000 …
    # 30 000 km
    for axle in (1, 2, 3):
        for i, d in enumerate(MILES[:4]):
            upload_order20(client, auth, TS, axle, BASE_KM + d, 6.0 * 2 ** (i / 2),
                           seed=10 * axle + i, day=5 * axle + i)  # fmt: skip
    # a wheel whose polygon does not grow
    for i, d in enumerate(MILES[:4]):
        upload_order20(client, auth, TS, 4, BASE_KM + d, 5.0, seed=90 + i, day=40 + i)
    fc = client.get(f"/api/v1/wheels/{TS}.1.4.L/forecast", headers=auth("reader")).json()
    assert fc["recommended_reprofiling_km"] is None, fc["recommended_reprofiling_text"]
    band = fc["shapes"]["band"]["conformal"]
    assert band is not None and sum(band["n_scores"]) < 20  # fewer than 20: the shortest
    reach = fc["no_alarm_within_km"]
    assert reach == band["verified_km"] == fc["band_verified_km"] == pytest.approx(10_000.0)
    assert fc["recommended_reprofiling_text"].startswith("no alarm within 10,000 km")
    start = fc["start_mileage_km"]
    assert fc["recommended_reprofiling_text"].endswith(f"measure again by {start + reach:,.0f} km")
    h = client.get(f"/api/v1/wheels/{TS}.1.4.L/health", headers=auth("reader")).json()
    (reason,) = [r for r in h["reasons"] if r["code"] == "forecast"]
    assert "no alarm limit reached within 10000 km" in reason["message"]
    assert f"by {start + reach:.0f} km since re-profiling" in reason["message"]
    plan = client.get("/api/v1/fleet/reprofiling-plan", params={"trainset": TS},
                      headers=auth("reader")).json()  # fmt: skip
    rows = {r["wheel"]: r for r in plan["wheels"]}
    assert rows[f"{TS}/1/4/L"]["no_alarm_within_km"] == pytest.approx(10_000.0)
    assert rows[f"{TS}/1/4/L"]["recommended_mileage_km"] is None
    # a wheel with a recommendation does not carry it
    assert all(r["no_alarm_within_km"] is None for k, r in rows.items()
               if r["recommended_mileage_km"] is not None)  # fmt: skip
    # the paginated plan and the CSV say it too (the CSV's new column at the end)
    page = client.get("/api/v1/fleet/reprofiling-plan", params={"trainset": TS, "limit": 50},
                      headers=auth("reader")).json()  # fmt: skip
    paged = {r["wheel"]: r for r in page["wheels"]}
    assert paged[f"{TS}/1/4/L"]["no_alarm_within_km"] == pytest.approx(10_000.0)
    r = client.get("/api/v1/fleet/reprofiling-plan", params={"trainset": TS},
                   headers={**auth("reader"), "Accept": "text/csv"})  # fmt: skip
    lines = r.text.splitlines()
    assert lines[0].split(",")[-1] == "no_alarm_within_km"
    (row,) = [x for x in lines[1:] if x.startswith(f"{TS}/1/4/L,")]
    assert float(row.split(",")[-1]) == pytest.approx(10_000.0)
