"""Backtest over histories (issue 15, item 1): truth, scores and summaries against
hand-worked cases; the product and the baselines on a few synthetic wheels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelpoly_core.errors import InsufficientData, InvalidParameter
from wheelpoly_core.prognosis import skill
from wheelpoly_core.prognosis import synthetic as sy


def test_hidden_truth_interpolates_the_first_hidden_crossing():
    d = [0.0, 10_000.0, 20_000.0, 30_000.0, 40_000.0]
    lv = [20.0, 24.0, 28.0, 32.0, 29.0]  # crosses 30 between 20 000 and 30 000 km
    dom = [12, 12, 15, 15, 15]
    # start at profile 2 (20 000 km, 28 dB): 28 → 32 over 10 000 km: 30 dB at +5 000 km
    tr = skill.hidden_truth(d, lv, dom, 3, 30.0)
    assert tr == skill.Truth(5_000.0, None, 15, "hidden")
    # start at profile 1 (24 dB): the crossing is still at 25 000 km, 15 000 km away
    assert skill.hidden_truth(d, lv, dom, 2, 30.0).distance_km == pytest.approx(15_000.0)
    # censored: nothing hidden reaches 35 dB: the truth is "beyond 20 000 km"
    assert skill.hidden_truth(d, lv, dom, 3, 35.0) == skill.Truth(None, 20_000.0, 15, "hidden")
    with pytest.raises(InvalidParameter):
        skill.hidden_truth(d, lv, dom, 5, 30.0)


def test_score_outcomes_by_hand():
    tr = skill.Truth(50_000.0, None, 20, "law")
    a = skill.score(65_000.0, tr, 200_000.0, band_km=(40_000.0, None), dominant_order=20)
    assert (a.outcome, a.error_km, a.error_pct) == ("hit", 15_000.0, 30.0)
    assert a.inside_band and a.dominant_hit
    a = skill.score(45_000.0, tr, 200_000.0, band_km=(55_000.0, 90_000.0), dominant_order=21)
    assert (a.error_km, a.error_pct, a.inside_band, a.dominant_hit) == (-5000.0, -10.0, False,
                                                                        False)  # fmt: skip
    # "not within the horizon" while the truth crosses: a miss, its error at least H − D
    a = skill.score(None, tr, 200_000.0)
    assert (a.outcome, a.error_km) == ("missed", 150_000.0)
    # an answer past the horizon is "not within the horizon"
    assert skill.score(250_000.0, tr, 200_000.0).outcome == "missed"
    beyond = skill.Truth(None, math.inf, None, "law")
    assert skill.score(None, beyond, 200_000.0, band_km=(None, None)).inside_band is True
    assert skill.score(9.0, beyond, 200_000.0).outcome == "false_alarm"
    assert skill.score(None, skill.Truth(260_000.0, None, 3, "law"), 200_000.0).outcome == "beyond"
    cens = skill.Truth(None, 30_000.0, 20, "hidden")
    assert skill.score(10_000.0, cens, 200_000.0).outcome == "early"
    assert skill.score(40_000.0, cens, 200_000.0).outcome == "unverifiable"
    assert skill.score(None, cens, 200_000.0).outcome == "unverifiable"


def _wheel(key, errs):
    tr = skill.Truth(100_000.0, None, 20, "law")
    return skill.WheelSkill(key, 5, 3, 0.0, 20.0, tr, {
        n: skill.score(None if e is None else 100_000.0 + e, tr, 200_000.0, dominant_order=20)
        for n, e in errs.items()
    })  # fmt: skip


def test_summary_by_hand():
    ws = [
        _wheel("a", {"x": 10_000.0, "last_two_points": -30_000.0}),
        _wheel("b", {"x": -20_000.0, "last_two_points": 5_000.0}),
        _wheel("c", {"x": 30_000.0, "last_two_points": 40_000.0}),
        _wheel("d", {"x": None, "last_two_points": 0.0}),  # miss: 100 000 km late
    ]
    s = skill.summarise(ws)["x"]
    assert (s.n_hit, s.n_missed) == (3, 1)
    assert s.median_abs_error_km == pytest.approx(25_000.0)  # |e| = 10, 20, 30, 100 (1000 km)
    assert s.median_error_km == pytest.approx(20_000.0)
    assert s.late_share == pytest.approx(0.5)  # +30 % and the miss (+100 %)
    assert s.beyond_correct_share == 0.0  # its one "beyond" answer was wrong
    assert s.n_closer_than_last_two_points == 2  # a and c (of the 4 with both errors)
    assert s.n_compared_with_last_two_points == 4
    assert s.dominant_hit_share == 1.0


@pytest.fixture(scope="module")
def fleet():
    ws = sy.synthetic_wheels(1, seed=2, past_alarm=True)
    hs = [sy.history_of(w) for w in ws]
    law = {}
    for w in ws:
        c = w.crossing_mileage_km()
        law[w.key] = skill.LawCrossing(c, w.dominant_order(c) if c is not None else None)
    return ws, hs, law


GROWTH = np.full(40, 0.1)  # a flat growth source [dB/1000 km]: the multiplier does the rest


def test_backtest_on_synthetic_wheels(fleet):
    ws, hs, law = fleet
    r = skill.backtest_histories(hs, GROWTH, keep_first=3, truth=law, risk=0.1)
    assert r.truth_source == "law" and len(r.wheels) + len(r.skipped) == len(ws)
    assert r.band == (0.1, 0.9)
    assert set(r.forecasters) == {"wheelpoly", "wheelpoly_recommended", "last_two_points",
                                  "least_squares_db", "exponential_um"}  # fmt: skip
    for row in r.wheels:
        w = next(w for w in ws if w.key == row.key)
        assert row.n_shown == 3 and row.start_mileage_km == w.mileage_km[2]
        c = w.crossing_mileage_km()
        assert row.truth.distance_km == pytest.approx(c - w.mileage_km[2])
        # the baselines are the baselines module's answers on the shown band maxima
        a = row.answers["last_two_points"]
        bmax = [np.max(x.orders.level_db[9:30]) for x in hs[ws.index(w)].analyses[:3]]
        p = skill.bl.last_two_points(w.mileage_km[:3], bmax, 30.0)
        assert a.distance_km == p
        if p is not None:
            assert a.error_km == pytest.approx(p - row.truth.distance_km)


def test_hidden_truth_agrees_with_the_law(fleet):
    # with the profiles going past the crossing, the hidden profiles' interpolated crossing is
    # the law's within the repeatability (0.5 dB) over the profile spacing's slope
    _ws, hs, law = fleet
    by_law = skill.backtest_histories(hs, GROWTH, keep_first=3, truth=law)
    hidden = skill.backtest_histories(hs, GROWTH, keep_first=3)
    assert hidden.truth_source == "hidden"
    rel = []
    for a, b in zip(by_law.wheels, hidden.wheels, strict=True):
        if b.truth.distance_km is not None:
            rel.append(abs(b.truth.distance_km - a.truth.distance_km) / a.truth.distance_km)
    assert rel and float(np.median(rel)) < 0.1


def test_splits_and_skips(fleet):
    _ws, hs, law = fleet
    h = hs[0]
    assert skill.n_shown(h, hide_last=2) == h.n_profiles - 2
    assert skill.n_shown(h, keep_first=99) == h.n_profiles
    assert skill.n_shown(h, hide_after_km=h.mileage_km[1]) == 2
    with pytest.raises(InvalidParameter, match="exactly one"):
        skill.n_shown(h, hide_last=1, keep_first=2)
    with pytest.raises(InvalidParameter, match="risk"):
        skill.backtest_histories(hs, GROWTH, keep_first=3, risk=0.5)
    with pytest.raises(InsufficientData, match="at least 2"):
        skill.backtest_histories(hs, GROWTH, keep_first=1)
    # all profiles shown and no law: nothing to score
    plain = [sy.history_of(w) for w in sy.synthetic_wheels(1, seed=2)[:2]]
    with pytest.raises(InsufficientData, match="nothing hidden and no known law"):
        skill.backtest_histories(plain, GROWTH, hide_last=0)
    # the past-alarm histories end over the alarm: all shown → skipped as "already at"
    r = skill.backtest_histories(hs, GROWTH, hide_last=0, truth=law)
    assert any("already at" in reason for _, reason in r.skipped)


def test_product_answers_are_the_fleet_forecasts(fleet):
    # the product's answer of a wheel is forecast_fleet's on the shown profiles (the same
    # fleet), with and without the growth shapes
    from wheelpoly_core.prognosis.forecast import forecast_fleet

    _ws, hs, law = fleet
    for shapes in (True, False):
        r = skill.backtest_histories(hs, GROWTH, keep_first=3, truth=law, shapes=shapes)
        shown = [h.head(3) for h in hs if any(w.key == h.key for w in r.wheels)]
        fcs, _ = forecast_fleet(shown, GROWTH, quantiles=(0.05, 0.95), risk=0.05, shapes=shapes)
        for w in r.wheels:
            th = fcs[w.key].threshold("order_level_alarm")
            assert w.answers["wheelpoly"].distance_km == th.distance_km
            assert w.answers["wheelpoly"].band_km == tuple(th.band_km)


def test_null_recommendations_are_judged_against_the_distance_they_state(fleet):
    """A null recommendation says "no alarm within no_alarm_within_km" (d_none ≤ H): its
    answer is judged against d_none — right (``beyond``) when the truth lies beyond it, a miss
    with e = d_none − D otherwise; the central crossing keeps H."""
    from wheelpoly_core.prognosis.forecast import forecast_fleet

    _ws, hs, law = fleet
    r = skill.backtest_histories(hs, GROWTH, keep_first=3, truth=law, horizon_km=150_000.0)
    shown = [h.head(3) for h in hs if any(w.key == h.key for w in r.wheels)]
    fcs, _ = forecast_fleet(shown, GROWTH, quantiles=(0.05, 0.95), risk=0.05,
                            horizon_km=150_000.0)  # fmt: skip
    for w in r.wheels:
        f, a = fcs[w.key], w.answers[skill.PRODUCT_RECOMMENDED]
        assert w.answers[skill.PRODUCT].horizon_km == 150_000.0
        if f.recommended_reprofiling_distance_km is None:
            assert a.horizon_km == min(f.no_alarm_within_km, 150_000.0)
        else:
            assert a.horizon_km == 150_000.0
    # by hand: truth 75 000 km, "no alarm within 40 000 km" is right; within 100 000 km wrong
    tr = skill.Truth(75_000.0, None, 18, "law")
    assert skill.score(None, tr, 40_000.0).outcome == "beyond"
    a = skill.score(None, tr, 100_000.0)
    assert (a.outcome, a.error_km, a.horizon_km) == ("missed", 25_000.0, 100_000.0)
