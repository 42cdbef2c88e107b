"""The risk-based recommendation (issue 15, item 4): the band's early end at the risk level,
the central estimate beside it, one band for the recommendation and the alarm rows, and the
open ends said in words. Reference numbers are solved by hand for L(d) = L0 + m·g·d."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.core.prognosis.test_forecast import A0, ORDER, RATE, M, calibration, growth, start
from wheelpoly_core import prognosis as fc
from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.prognosis.limits import Threshold
from wheelpoly_core.prognosis.recommendation import first_alarm, multiplier_band

L0 = 20 * math.log10(A0 / math.sqrt(2))
Z95 = 1.6448536269514722
Z90 = 1.2815515655446004


def test_recommendation_is_the_early_end_at_the_risk_level():
    """No noise, multiplier band [1, 2] at 5–95 %: at risk 10 % the upper multiplier is
    m + (2 − m)·z₉₀/z₉₅, and the early end (30 − L0)/(m_up·g) is the recommendation; the
    central crossing (30 − L0)/(m·g) beside it."""
    cal = calibration(low=1.0, high=2.0)
    f = fc.forecast_profile(start(), growth(), calibration=cal, start_mileage_km=10_000,
                            risk=0.10, horizon_km=500_000)  # fmt: skip
    m_up = M + (2.0 - M) * Z90 / Z95
    m_lo = M - (M - 1.0) * Z90 / Z95
    early = (30 - L0) / (m_up * RATE / 1e3)
    central = (30 - L0) / (M * RATE / 1e3)
    late = (30 - L0) / (m_lo * RATE / 1e3)
    assert f.recommended_reprofiling_distance_km == pytest.approx(early, abs=0.01)
    assert f.recommended_reprofiling_km == pytest.approx(10_000 + early, abs=0.01)
    assert f.recommended_reprofiling_central_distance_km == pytest.approx(central, abs=0.01)
    assert f.recommended_reprofiling_band_distance_km == pytest.approx((early, late), abs=0.01)
    # the alarm row shows the same band and the central crossing
    th = f.threshold("order_level_alarm")
    assert th.band_km == pytest.approx((early, late), abs=0.01)
    assert th.distance_km == pytest.approx(central, abs=0.01)
    d = f.to_dict()
    assert d["recommended_reprofiling_risk"] == 0.10
    assert d["band_quantiles"] == [0.10, 0.90]
    assert d["recommended_reprofiling_band_km"][0] == d["recommended_reprofiling_km"]
    assert "10 %" in d["recommended_reprofiling_text"]
    assert f"{10_000 + early:,.0f} km" in d["recommended_reprofiling_text"]


def test_default_risk_is_the_calibration_band_and_a_smaller_risk_comes_earlier():
    cal = calibration(low=1.0, high=2.0)
    f5 = fc.forecast_profile(start(), growth(), calibration=cal, horizon_km=500_000)
    assert f5.risk == 0.05
    early5 = (30 - L0) / (2.0 * RATE / 1e3)  # the calibration's own 95 % end, m_high = 2
    assert f5.recommended_reprofiling_distance_km == pytest.approx(early5, abs=0.01)
    f1 = fc.forecast_profile(start(), growth(), calibration=cal, horizon_km=500_000, risk=0.01)
    assert f1.recommended_reprofiling_distance_km < f5.recommended_reprofiling_distance_km


def test_central_beyond_the_horizon_still_recommends_and_says_so():
    """Central crossing at (30 − L0)/(m g) ≈ 11 650 km, early end at m_up = 2: ≈ 8 740 km;
    a horizon of 10 000 km keeps the early end and loses the centre: the recommendation is
    finite, the central estimate and late end are null, and the text says so."""
    cal = calibration(low=1.0, high=2.0)
    central = (30 - L0) / (M * RATE / 1e3)
    early = (30 - L0) / (2.0 * RATE / 1e3)
    assert early < 10_000 < central
    f = fc.forecast_profile(start(), growth(), calibration=cal, horizon_km=10_000)
    assert f.recommended_reprofiling_distance_km == pytest.approx(early, abs=0.01)
    assert f.recommended_reprofiling_central_km is None
    assert f.recommended_reprofiling_band_km[1] is None
    assert "beyond the horizon" in f.recommended_reprofiling_text
    th = f.threshold("order_level_alarm")
    assert th.distance_km is None and th.band_km[1] is None and "late end open" in th.note


def test_a_point_crossing_with_an_open_late_end_is_said_in_words():
    """Lower multiplier 0 (at the 5 % quantile): the lower curve never grows, so the late end
    is open while the central crossing is finite; the row's note and the text say so."""
    cal = calibration(low=0.0, high=2.0)
    f = fc.forecast_profile(start(), growth(), calibration=cal, horizon_km=100_000)
    th = f.threshold("order_level_alarm")
    assert th.distance_km is not None and th.band_km[1] is None
    assert "late end open: beyond the horizon of 100,000 km" in th.note
    assert f.recommended_reprofiling_band_km[1] is None
    assert "late end open" in f.recommended_reprofiling_text
    assert f.to_dict()["thresholds"][1]["note"] == th.note


def test_no_alarm_at_any_risk_is_null_everywhere_with_words():
    f = fc.forecast_profile(start(), growth(-0.2), calibration=calibration(), speed_kmh=300.0)
    assert f.recommended_reprofiling_km is None
    assert f.recommended_reprofiling_band_km == (None, None)
    assert f.recommended_reprofiling_central_km is None
    assert f.recommended_reprofiling_text.startswith("no alarm within the horizon")


def test_no_alarm_reaches_only_as_far_as_the_band_is_verified():
    """d_none = min(H, D_v) for a null recommendation (H with the model band, None when the
    recommendation is not null); the words say how far and ask for a new measurement."""
    from wheelpoly_core.prognosis.recommendation import (
        AlarmBand,
        no_alarm_reach,
        recommendation_text,
    )

    none = AlarmBand(None, None, None, None, None, None)
    assert no_alarm_reach(none, 200_000.0, 45_000.0) == 45_000.0
    assert no_alarm_reach(none, 200_000.0, None) == 200_000.0
    assert no_alarm_reach(none, 200_000.0, 350_000.0) == 200_000.0
    some = AlarmBand(80_000.0, 120_000.0, None, "order_level_alarm", "order_level_alarm", None)
    assert no_alarm_reach(some, 200_000.0, 45_000.0) is None
    t = recommendation_text(none, 0.1, 200_000.0, 30_000.0, 45_000.0)
    assert t.startswith("no alarm within 45,000 km of the latest profile, even at the 10 % risk")
    assert t.endswith("measure again by 75,000 km")  # 30 000 + 45 000 since re-profiling
    assert "horizon of 200,000 km" in t
    # verified beyond the horizon: the old words
    assert recommendation_text(none, 0.1, 200_000.0, 0.0, 250_000.0).startswith(
        "no alarm within the horizon of 200,000 km"
    )
    # a recommendation that is not null is not changed by D_v
    assert recommendation_text(some, 0.1, 200_000.0, 0.0, 45_000.0) == recommendation_text(
        some, 0.1, 200_000.0, 0.0
    )


def test_forecast_states_how_far_no_alarm_reaches():
    """A decaying wheel (no alarm at any risk) with a conformal band from held-out forecasts
    at horizons 1 000 … 30 000 km: the forecast's no_alarm_within_km is the band's D_v
    (11 000 km, the 20th longest), in its JSON, and its words ask for a measurement by then;
    without a conformal band (the model's own) it is the horizon."""
    from wheelpoly_core.prognosis.model_choice import SHAPES, ShapePlan, ShapeWeights, SkillRecords

    f0 = fc.forecast_profile(start(), growth(-0.2), calibration=calibration(), speed_kmh=300.0)
    assert f0.no_alarm_within_km == f0.horizon_km and f0.band_verified_km is None
    h = 1000.0 * np.arange(1, 31)
    e = np.full((30, len(SHAPES)), np.nan)
    e[:, 0] = 0.3  # the physics shape's held-out errors [dB]
    w = ShapeWeights({"physics": 1.0}, {"physics": 0.09}, 0, 30, "fleet", {"physics": 1.0})
    plan = ShapePlan(w, {}, SkillRecords(np.zeros(0), np.zeros((0, len(SHAPES)))),
                     SkillRecords(h, e))  # fmt: skip
    f = fc.forecast_profile(start(), growth(-0.2), calibration=calibration(), speed_kmh=300.0,
                            shapes=plan, start_mileage_km=5_000.0)  # fmt: skip
    assert f.recommended_reprofiling_km is None
    assert f.band_verified_km == 11_000.0 and f.no_alarm_within_km == 11_000.0
    d = f.to_dict()
    assert d["no_alarm_within_km"] == 11_000.0 and d["band_verified_km"] == 11_000.0
    assert d["shapes"]["band"]["conformal"]["verified_km"] == 11_000.0
    assert f.recommended_reprofiling_text.endswith("measure again by 16,000 km")


def _th(name, early, mid, late):
    return Threshold(name, 1.0, "x", mid, mid, None, (early, late), (early, late))


def test_first_alarm_is_taken_per_scenario_over_the_alarm_thresholds():
    """Two alarms A (10, 20, 60) and B (15, 18, 30), a watch (1, 2, 3) that does not count:
    the first alarm of the upper curves is A's 10, of the central ones B's 18, of the lower
    ones B's 30; the recommendation names A, the late end B."""
    ts = [
        _th("order_level_watch", 1.0, 2.0, 3.0),
        _th("order_level_alarm", 10.0, 20.0, 60.0),
        _th("en15313_oor", 15.0, 18.0, 30.0),
    ]
    a = first_alarm(ts)
    assert (a.early, a.central, a.late) == (10.0, 18.0, 30.0)
    assert a.limiting == "order_level_alarm" and a.central_by == a.late_by == "en15313_oor"
    # None = beyond the horizon; an alarm beyond it at every curve does not count
    b = first_alarm([_th("order_level_alarm", 5.0, None, None), _th("en15313_oor", *[None] * 3)])
    assert (b.early, b.central, b.late) == (5.0, None, None)


@pytest.mark.parametrize("seed", range(12))
def test_recommendation_band_and_alarm_rows_always_agree(seed):
    """Random growth, multiplier band, noise, horizon and risk: rec = band's early end ≤
    central ≤ late (null last); rec null only when the early end is; every alarm row's band
    contains its own central crossing; a finite centre with an open late end is said."""
    rng = np.random.default_rng(seed)
    g = np.zeros(40)
    g[ORDER - 1] = rng.uniform(-0.5, 1.5)
    g[rng.integers(10, 30)] = rng.uniform(-0.5, 1.5)
    m = rng.uniform(-1, 3)
    cal = calibration(m=m, low=m - rng.uniform(0, 2), high=m + rng.uniform(0, 2),
                      noise_um=rng.uniform(0, 1), noise_db=rng.uniform(0, 1))  # fmt: skip
    f = fc.forecast_profile(start(amplitude=rng.uniform(2, 40)), g, calibration=cal,
                            speed_kmh=300.0, horizon_km=rng.uniform(5e3, 3e5),
                            risk=rng.uniform(0.01, 0.4))  # fmt: skip

    def key(v):
        return math.inf if v is None else v

    e, c, la = (*f.recommended_reprofiling_band_distance_km[:1],
                f.recommended_reprofiling_central_distance_km,
                f.recommended_reprofiling_band_distance_km[1])  # fmt: skip
    assert key(e) <= key(c) <= key(la)
    assert f.recommended_reprofiling_distance_km == e
    assert (f.recommended_reprofiling_km is None) == (e is None)
    assert f.recommended_reprofiling_band_km[0] == f.recommended_reprofiling_km
    for t in f.thresholds:
        lo, hi = t.band_km
        assert key(lo) <= key(t.distance_km) <= key(hi)
        if lo is not None and hi is None:
            assert "late end open" in t.note
    if c is not None and la is None:
        assert "late end open" in f.recommended_reprofiling_text
    if e is not None and c is None:
        assert "beyond the horizon" in f.recommended_reprofiling_text


def test_risk_outside_zero_to_a_half_is_refused_naming_the_field():
    for bad in (0.0, 0.5, -0.1, float("nan")):
        with pytest.raises(InvalidParameter) as exc:
            fc.forecast_profile(start(), growth(), calibration=calibration(), risk=bad)
        assert exc.value.field == "risk"


def test_multiplier_band_at_another_risk_is_exact_for_normal_and_log_normal():
    d = cb.default_calibration()  # log10 m ~ N(0, 0.608²)
    lo, hi = multiplier_band(d, 0.10)
    assert hi == pytest.approx(10 ** (Z90 * cb.DEFAULT_LOG10_SD), rel=1e-12)
    assert lo == pytest.approx(10 ** (-Z90 * cb.DEFAULT_LOG10_SD), rel=1e-12)
    n = cb.Calibration(1.5, 1.5 - Z95 * 0.2, 1.5 + Z95 * 0.2, 0.2, 5, "wheel", 0.5)
    lo, hi = multiplier_band(n, 0.10)
    assert (lo, hi) == pytest.approx((1.5 - Z90 * 0.2, 1.5 + Z90 * 0.2), rel=1e-12)


def test_cli_prints_how_far_no_alarm_reaches(capsys):
    """The CLI's summary line of a null recommendation names d_none when it is short of the
    horizon (and keeps "beyond the horizon" otherwise)."""
    from app.cli.forecast import _print_forecast
    from wheelpoly_core.prognosis.model_choice import SHAPES, ShapePlan, ShapeWeights, SkillRecords

    e = np.full((30, len(SHAPES)), np.nan)
    e[:, 0] = 0.3
    w = ShapeWeights({"physics": 1.0}, {"physics": 0.09}, 0, 30, "fleet", {"physics": 1.0})
    plan = ShapePlan(w, {}, SkillRecords(np.zeros(0), np.zeros((0, len(SHAPES)))),
                     SkillRecords(1000.0 * np.arange(1, 31), e))  # fmt: skip
    short = ("recommended re-profiling: none within 11,000 km, as far as the band is verified "
             "(horizon 200,000 km)")  # fmt: skip
    full = "recommended re-profiling: beyond the horizon (200,000 km)"
    for shapes, line in ((plan, short), (None, full)):
        f = fc.forecast_profile(start(), growth(-0.2), calibration=calibration(),
                                speed_kmh=300.0, shapes=shapes)  # fmt: skip
        _print_forecast(f.to_dict())
        assert line in capsys.readouterr().out.splitlines()
