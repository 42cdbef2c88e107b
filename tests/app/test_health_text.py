"""Health reasons' text: rounded numbers, "no flat detected"; full values stay in ``data``."""

from __future__ import annotations

import re

import pytest

from app.services.health import _en15313_message, fmt_mm
from tests.app.helpers import form, profile_csv

WHEEL = "/api/v1/wheels/CR400-0101.1.4.L/health"


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0.14520705244948084, "0.145"),
        (0.5, "0.5"),
        (37.42, "37.4"),
        (60.0, "60"),
        (99.96, "100"),
        (0.0009996, "0.001"),
        (1.2e-6, "0.0000012"),
        (-0.0123, "-0.0123"),
        (0.0, "0"),
        (None, "n/a"),
    ],
)
def test_fmt_mm_three_significant_digits(value, text):
    assert fmt_mm(value) == text


@pytest.mark.parametrize("value", [0.14520705244948084, 3.3333333, 47.251, 1.0e-3 / 7, 512.7])
def test_fmt_mm_agrees_with_g_format(value):
    # independent reference: printf's %.3g rounds to the same three significant digits
    assert float(fmt_mm(value)) == float(f"{value:.3g}")
    assert "e" not in fmt_mm(value)


def test_en15313_messages():
    assert _en15313_message("oor", 0.14520705244948084, 0.5, True) == (
        "EN 15313 out-of-round: 0.145 mm vs limit 0.5 mm: pass"
    )
    assert _en15313_message("flat", 0.0, 60.0, True) == (
        "EN 15313 flat: no flat detected (limit 60 mm): pass"
    )
    assert _en15313_message("flat", 72.36, 60.0, False) == (
        "EN 15313 flat: 72.4 mm vs limit 60 mm: FAIL"
    )
    assert _en15313_message("flat", 30.0, None, False) == (
        "EN 15313 flat: 30 mm vs no permitted value: FAIL"
    )


def test_reasons_text_is_rounded_and_data_keep_full_values(client, auth):
    r = client.post(
        "/api/v1/profiles",
        files={"file": ("p.csv", profile_csv(20, 25.0))},
        data=form(),
        headers=auth("uploader"),
    )
    assert r.status_code == 201, r.text
    reasons = {x["code"]: x for x in client.get(WHEEL, headers=auth("reader")).json()["reasons"]}
    # a pure order-20 sine has no flat: the text says so, the verdict keeps its 0 mm
    flat = reasons["en15313_flat"]
    assert flat["data"]["verdict"]["value_mm"] == 0.0
    assert flat["message"].startswith("EN 15313 flat: no flat detected (limit ")
    oor = reasons["en15313_oor"]
    v = oor["data"]["verdict"]["value_mm"]
    assert v > 0 and fmt_mm(v) != repr(v)  # the data keep the unrounded value
    m = re.fullmatch(
        r"EN 15313 out-of-round: ([0-9.]+) mm vs limit ([0-9.]+) mm: (pass|FAIL)", oor["message"]
    )
    assert m, oor["message"]
    assert float(m[1]) == float(f"{v:.3g}")
    assert float(m[2]) == pytest.approx(oor["data"]["verdict"]["limit_mm"], rel=5e-3)
    for x in reasons.values():  # no float printed with more than 3 significant decimals
        assert not re.search(r"\d\.\d{5,}", x["message"]), x["message"]
        # and no internal names (issue 16, item 23)
        assert not re.search(r"[a-z]+_[a-z]+|calibration wheel| oor", x["message"]), x["message"]


def _state(km, threshold="en15313_oor", source="wheel", mode="screening"):
    from types import SimpleNamespace

    return SimpleNamespace(
        fc_km_to_alarm=km, fc_km_to_alarm_low=None if km is None else km * 0.8,
        fc_km_to_alarm_high=None if km is None else km * 1.3, fc_calibration_source=source,
        fc_mode=mode, fc_limiting_threshold=threshold, fc_date="2027-02-01", fc_id=1,
        fc_job_id=None, fc_mileage_km=None,
    )  # fmt: skip


def test_forecast_reason_says_limit_already_exceeded():
    from app.core.config import Settings
    from app.services.health import _forecast_reason

    s = Settings()
    r = _forecast_reason(_state(0.0), s)
    # was: "forecast (screening, calibration wheel) reaches en15313_oor in 0 km"
    assert r["message"] == (
        "the EN 15313 out-of-round limit is already exceeded at the last measurement: "
        "re-profile now (screening forecast, calibrated on this wheel's own measurements)"
    )
    assert r["data"]["limiting_threshold"] == "en15313_oor"  # the JSON keeps its names
    r = _forecast_reason(_state(12_345.0, "order_level_alarm", "fleet"), s)
    assert r["message"].startswith(
        "screening forecast, calibrated on the fleet (too few measurements of this wheel): "
        "reaches the polygon order-level alarm limit in 12345 km, band 9876–16048 km"
    )
    r = _forecast_reason(_state(None, None, "default", "full"), s)
    assert r["message"] == (
        "full wear-simulation forecast, not calibrated (the growth model alone): no alarm "
        "limit reached within the horizon"
    )


def test_forecast_reason_says_an_open_band_in_words():
    """Issue 15, item 4: a central crossing beyond the horizon with a finite early end, and
    an open late end, are said in words (no 'n/a', no silence about the recommendation)."""
    from app.core.config import Settings
    from app.services.health import _forecast_reason

    s = Settings()
    st = _state(12_345.0, "order_level_alarm")
    st.fc_km_to_alarm_high = None
    r = _forecast_reason(st, s)
    assert "band 9876 km – beyond the horizon" in r["message"] and "n/a" not in r["message"]
    st = _state(None, "order_level_alarm")
    st.fc_km_to_alarm_low = 150_000.0
    r = _forecast_reason(st, s)
    assert r["message"].endswith(
        "the central estimate reaches no alarm limit within the horizon, but the polygon "
        "order-level alarm limit may be reached from 150000 km (the band's early end, where "
        "the re-profiling is recommended)"
    )


def test_forecast_reason_says_how_far_no_alarm_reaches():
    """Issue 15: a null recommendation whose band is verified only 37 000 km says "no alarm
    within 37000 km … measure again" (and the mileage since re-profiling), not "within the
    horizon"; the stored column is set only when the reach falls short of the horizon."""
    from app.core.config import Settings
    from app.services.forecasts import summary
    from app.services.health import _forecast_reason

    s = Settings()
    st = _state(None, None, "fleet")
    st.fc_no_alarm_within_km, st.fc_start_mileage_km = 37_000.0, 41_000.0
    r = _forecast_reason(st, s)
    assert r["message"] == (
        "screening forecast, calibrated on the fleet (too few measurements of this wheel): no "
        "alarm limit reached within 37000 km, as far as the forecast band is checked against "
        "held-out forecasts; measure again by then (by 78000 km since re-profiling)"
    )
    assert r["status"] == "ok"
    st.fc_no_alarm_within_km = None  # verified to the horizon (or stored before 0008)
    assert _forecast_reason(st, s)["message"].endswith("no alarm limit reached within the horizon")
    doc = {"no_alarm_within_km": 37_000.0, "horizon_km": 200_000.0}
    assert summary(doc)["no_alarm_within_km"] == 37_000.0
    assert summary({**doc, "no_alarm_within_km": 200_000.0})["no_alarm_within_km"] is None
    assert summary({"horizon_km": 200_000.0})["no_alarm_within_km"] is None
