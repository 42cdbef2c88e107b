"""Growth shapes, model choice and the conformal band (issue 15, items 2 and 3): each shape
reproduces its own generating law (hand-computed level changes), the weights select the
generating shape on a noise-free history, the conformal quantile is the finite-sample order
statistic, forecasts stay finite for absurd inputs, and 1–2 profiles fall back to physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.core.prognosis.test_forecast import N, R
from wheelpoly_core import prognosis as fc
from wheelpoly_core.analysis import analyze_profile
from wheelpoly_core.profiles import make_profile
from wheelpoly_core.prognosis import conformal
from wheelpoly_core.prognosis.history import WheelHistory
from wheelpoly_core.prognosis.model_choice import (
    SHAPES,
    SkillRecords,
    choose_weights,
    plan_shapes,
    skill_records,
)
from wheelpoly_core.prognosis.shapes import fit_order_shapes

X = np.array([0.0, 1.0, 2.0, 3.0])  # Mm
KM = X * 1e3


def _delta(shape, x, levels, u_mm):
    f = fit_order_shapes(x * 1e3, np.asarray(levels, dtype=float)[:, None], [shape])[shape]
    return f(np.atleast_1d(np.asarray(u_mm, dtype=float)) * 1e3)[:, 0]


def test_rate_is_the_least_squares_line():
    assert _delta("rate", X, 5 + 2 * X, [0, 1, 2.5]) == pytest.approx([0, 2, 5], abs=1e-12)


def test_quadratic_accelerates_and_holds_at_its_vertex():
    """L = 5 + x + 0.5x²: from x = 3, Δ(u) = (1 + 2·0.5·3)u + 0.5u² = 4u + 0.5u².
    L = 5 + 4x − 0.5x²: Δ(u) = u − 0.5u², vertex at u = 1, then held at 0.5 dB."""
    acc = _delta("quadratic", X, 5 + X + 0.5 * X**2, [1, 2])
    assert acc == pytest.approx([4.5, 10.0], abs=1e-9)
    sat = _delta("quadratic", X, 5 + 4 * X - 0.5 * X**2, [0.5, 1.0, 3.0])
    assert sat == pytest.approx([0.375, 0.5, 0.5], abs=1e-9)
    # three profiles: the parabola through them
    three = _delta("quadratic", X[:3], (5 + X + 0.5 * X**2)[:3], [1])
    assert three == pytest.approx([3.5], abs=1e-9)  # from x = 2: (1 + 2)·1 + 0.5


def test_rm_law_is_alpha_beta_to_the_x():
    """L = 4·1.5^x: from x = 2, Δ(u) = 4·1.5²·(1.5^u − 1) = 9·(1.5^u − 1)."""
    d = _delta("rm_law", X[:3], 4 * 1.5 ** X[:3], [1, 2])
    assert d == pytest.approx([4.5, 11.25], rel=1e-9)


def test_recent_is_the_line_through_the_last_two_profiles():
    """L = 5 + x + 0.5x²: the last two profiles (x = 2: 9 dB, x = 3: 12.5 dB) give 3.5 dB/Mm;
    the earlier ones do not count (the least-squares line of all four has 2.5 dB/Mm)."""
    lv = 5 + X + 0.5 * X**2
    assert _delta("recent", X, lv, [0, 1, 2]) == pytest.approx([0, 3.5, 7.0], abs=1e-12)
    assert _delta("rate", X, lv, [1]) == pytest.approx([2.5], abs=1e-12)


def test_recent_takes_repeat_measurements_as_one_group():
    """A re-measurement 1 km after the last profile (0.4 dB lower: repeatability) does not
    make a slope of −400 dB per 1 000 km: the two are one group, and the line is the
    least-squares line of the last two groups, by hand: points (2, 9), (3, 12.5), (3.001,
    12.1) → slope 3.3 dB/Mm (to 1e-3)."""
    x = np.array([0.0, 1.0, 2.0, 3.0, 3.001])
    lv = np.array([5.0, 6.5, 9.0, 12.5, 12.1])
    xs, ys = x[2:], lv[2:]
    want = ((xs - xs.mean()) * (ys - ys.mean())).sum() / ((xs - xs.mean()) ** 2).sum()
    assert want == pytest.approx(3.3, abs=2e-3)
    assert _delta("recent", x, lv, [1]) == pytest.approx([want], rel=1e-12)
    # one group only (each profile within 100 km of the one before): no recent shape
    assert "recent" not in fit_order_shapes([0.0, 60.0, 150.0], np.ones((3, 1)), ["recent"])


def test_recent_alone_crosses_where_the_last_two_points_baseline_does():
    """One signal order: the level L_K + Δ_recent(u) reaches T where the baseline of
    :func:`~wheelpoly_core.prognosis.baselines.last_two_points` (written independently, on
    the band maximum) puts the crossing."""
    from wheelpoly_core.prognosis import baselines
    from wheelpoly_core.prognosis.model_choice import shape_deltas

    km = np.array([0.0, 9_000.0, 21_000.0, 30_500.0])
    lv = np.array([8.0, 11.0, 12.5, 16.0])  # dB re 1 µm rms
    a = np.full((4, 21), 0.2)
    a[:, 8] = math.sqrt(2) * 10 ** (lv / 20)
    f = shape_deltas(km, a, np.zeros(21), shapes=("recent",))["recent"]
    u = np.linspace(0.0, 200_000.0, 400_001)  # 0.5 km steps
    band_max = (20 * np.log10(a[-1] / math.sqrt(2)) + f(u)).max(axis=1)
    crossing = u[np.argmax(band_max >= 30.0)]
    want = baselines.last_two_points(km, lv, 30.0, 200_000.0)
    assert want == pytest.approx((30.0 - 16.0) / (3.5 / 9_500.0), rel=1e-12)  # by hand
    assert crossing == pytest.approx(want, abs=0.5)


def test_shape_set_names_the_candidates_or_refuses():
    from wheelpoly_core.errors import InvalidParameter
    from wheelpoly_core.prognosis.model_choice import shape_set

    assert shape_set(True) == shape_set("all") == shape_set(None) == SHAPES
    assert shape_set(False) == ("physics",)
    assert shape_set(" recent ,physics") == ("physics", "recent")  # records' order, once
    assert shape_set(["rm_law", "rm_law"]) == ("rm_law",)
    assert shape_set("Recent, PHYSICS") == ("physics", "recent")  # as a user types it
    for bad, text in (("sawtooth", "unknown growth shape(s) 'sawtooth'"), (",", "no growth")):
        with pytest.raises(
            InvalidParameter, match=text.replace("(", r"\(").replace(")", r"\)")
        ) as e:
            shape_set(bad)
        assert e.value.field == "shapes"


def test_candidates_restrict_the_weights():
    """The RM-law history: with every shape the RM law wins (above); restricted to physics and
    the own rate only those two get weight; restricted to the RM law alone it gets all of it;
    with two profiles the physics alone whatever the candidates."""
    km, a = _history_amplitudes(LAWS["rm_law"])
    g = np.zeros(21)
    g[8] = 1.0
    two = plan_shapes(km, a, g, 1.0, candidates=("physics", "rate")).weights.weights
    assert set(two) <= {"physics", "rate"} and sum(two.values()) == pytest.approx(1.0)
    assert plan_shapes(km, a, g, 1.0, candidates=("rm_law",)).weights.weights == {"rm_law": 1.0}
    short = plan_shapes(km[:2], a[:2], g, 1.0, candidates=("rm_law",))
    assert short.weights.weights == {"physics": 1.0} and short.weights.source == "physics only"


def test_thinned_fleet_records_are_an_even_sample_that_keeps_the_band():
    """A fleet pool of 100 000 records is read as 2 000 evenly spread ones (first and last
    kept, no row twice, order kept); small pools are read whole. The 90 % conformal quantile
    of the sample covers the whole pool's scores to within 3 binomial standard deviations of
    2 000 draws (±3·√(0.9·0.1/2000) = ±2.0 %)."""
    from wheelpoly_core.prognosis.model_choice import MAX_FLEET_RECORDS, thin_positions

    rng = np.random.default_rng(11)
    n = 100_000
    h = rng.uniform(1e3, 6e4, n)
    e = rng.standard_t(4, size=(n, len(SHAPES)))  # heavy tails: the quantile matters
    rec = SkillRecords(h, e)
    thin = rec.thinned()
    pos = thin_positions(n)
    assert thin.n == MAX_FLEET_RECORDS == pos.size
    assert pos[0] == 0 and pos[-1] == n - 1 and np.all(np.diff(pos) > 0)
    assert thin.error_db.tobytes() == e[pos].tobytes()
    small = SkillRecords(h[:50], e[:50])
    assert small.thinned() is small
    scores = np.abs(e[:, 0]) / conformal.scale(h)
    q = conformal.conformal_quantile(scores[pos], 0.90)
    coverage = float(np.mean(scores <= q))
    assert abs(coverage - 0.90) <= 3 * math.sqrt(0.9 * 0.1 / MAX_FLEET_RECORDS)


def test_linear_um_is_a_straight_line_in_amplitude():
    """A = 2 + 3x µm rms: from x = 2 (A = 8), Δ(u) = 20·log10((8 + 3u)/8)."""
    lv = 20 * np.log10(2 + 3 * X[:3])
    d = _delta("linear_um", X[:3], lv, [1, 4])
    assert d == pytest.approx([20 * math.log10(11 / 8), 20 * math.log10(20 / 8)], rel=1e-9)


def test_absurd_extrapolations_stay_finite():
    lv = 1e3 * 1.9 ** np.arange(4)  # a thousand dB and growing
    for s in ("rate", "quadratic", "rm_law", "linear_um", "recent"):
        d = _delta(s, X, lv, [0, 1e3, 1e6])
        assert np.all(np.isfinite(d)), s


def _history_amplitudes(law, k=6, orders=21, signal=(8,)):
    """(km, amplitudes (K, J) µm 0-peak): the signal orders at the law's level, the others at
    0.2 µm (below the background threshold of the shapes)."""
    x = np.linspace(0.5, 0.5 + 0.6 * (k - 1), k)  # Mm
    a = np.full((k, orders), 0.2)
    for j in signal:
        a[:, j] = math.sqrt(2) * 10 ** (law(x) / 20)
    return x * 1e3, a


LAWS = {
    "quadratic": lambda x: 5 + 1.0 * x + 1.2 * x**2,
    "rm_law": lambda x: 6 * 1.6**x,
    "linear_um": lambda x: 20 * np.log10(2 + 6 * x),
}


@pytest.mark.parametrize("shape", sorted(LAWS))
def test_weights_select_the_generating_shape_on_a_noise_free_history(shape):
    km, a = _history_amplitudes(LAWS[shape])
    g = np.zeros(21)
    g[8] = 1.0  # physics: a straight line in dB (the multiplier calibrates its slope)
    rec = skill_records(km, a, g)
    i = SHAPES.index(shape)
    assert np.nanmax(np.abs(rec.error_db[:, i])) < 1e-6  # its own law: no held-out error
    w = choose_weights(rec).weights
    assert max(w, key=w.get) == shape and w[shape] > 0.9


def test_a_straight_line_in_db_keeps_physics_by_its_prior():
    """Physics, own rate and quadratic all fit a line exactly; physics has the larger prior."""
    km, a = _history_amplitudes(lambda x: 5 + 3 * x)
    g = np.zeros(21)
    g[8] = 3.0  # the physics rate itself (multiplier 1 before 3 profiles)
    w = choose_weights(skill_records(km, a, g)).weights
    assert max(w, key=w.get) == "physics"
    # physics, own rate, quadratic and the last two points' line fit it exactly
    assert w["physics"] == pytest.approx(0.4 / (0.4 + 3 * 0.15), rel=1e-6)


def test_order_switch_follows_the_faster_order():
    """Two orders: A at 20 dB growing 1 dB/Mm, B at 10 dB growing 6 dB/Mm (overtakes at
    x = 2 Mm beyond the start); physics predicts both at 1 dB/Mm. The rate shape wins, and the
    forecast's dominant order at the alarm is B."""
    k = 5
    x = np.linspace(0.0, 2.0, k)
    a = np.full((k, 21), 0.2)
    a[:, 3] = math.sqrt(2) * 10 ** ((20 + x) / 20)
    a[:, 12] = math.sqrt(2) * 10 ** ((10 + 6 * x) / 20)
    g = np.zeros(21)
    g[[3, 12]] = 1.0
    plan = plan_shapes(x * 1e3, a, g, 1.0)
    w = plan.weights.weights
    assert w["rate"] > w["physics"]
    d = plan.deltas["rate"](np.array([3000.0]))[0]
    assert d[12] == pytest.approx(18.0, abs=1e-9) and d[3] == pytest.approx(3.0, abs=1e-9)


def test_one_or_two_profiles_are_physics_only():
    km, a = _history_amplitudes(LAWS["rm_law"], k=2)
    plan = plan_shapes(km, a, np.ones(21), 1.0)
    assert plan.weights.weights == {"physics": 1.0} and plan.weights.source == "physics only"
    assert skill_records(km, a, np.ones(21)).n == 0


def test_fleet_records_act_as_a_prior_of_ten_records():
    """Own: no record; fleet: physics error 2 dB, rate 1 dB at h = 0 (scaled error = error):
    MSE 4 and 1 with N = 10: w_rate/w_phys = (0.15/0.4)·(1/4)^(−5) = 384."""
    e = np.full((30, len(SHAPES)), np.nan)
    e[:, 0], e[:, 1] = 2.0, 1.0
    fleet = SkillRecords(np.zeros(30), e)
    w = choose_weights(None, fleet, available=("physics", "rate")).weights
    assert w["rate"] / w["physics"] == pytest.approx(0.15 / 0.4 * (4.0025 / 1.0025) ** 5, rel=1e-9)


def test_records_survive_their_json():
    km, a = _history_amplitudes(LAWS["quadratic"])
    rec = skill_records(km, a, np.ones(21))
    back = SkillRecords.from_dict(rec.to_dict())
    np.testing.assert_array_equal(back.horizon_km, rec.horizon_km)  # stored as computed
    np.testing.assert_array_equal(back.error_db, rec.error_db)
    assert SkillRecords.from_dict({"shapes": ["physics"], "horizon_km": [], "error_db": []}) is None


def test_conformal_quantile_is_the_finite_sample_order_statistic():
    s = np.arange(1.0, 11.0)  # 1 … 10
    assert conformal.conformal_quantile(s, 0.8) == 9.0  # ⌈11·0.8⌉ = 9
    assert conformal.conformal_quantile(s, 0.9) == 10.0  # ⌈11·0.9⌉ = 10
    assert conformal.conformal_quantile(s[:8], 0.9) is None  # ⌈9·0.9⌉ = 9 > 8
    # scores |e|/(1 + h/H0): errors 1 … 10 dB at h = H0 give scores 0.5 … 5
    h = np.full(10, conformal.HORIZON_SCALE_KM)
    band = conformal.conformal_band(h, -np.arange(1.0, 11.0), 0.8)
    assert band.quantile[0] == pytest.approx(4.5)
    assert band.half_width([0.0, 30_000.0]) == pytest.approx([4.5, 4.5 * 4.0])
    assert conformal.conformal_band(h[:9], np.ones(9), 0.8) is None  # < MIN_SCORES
    assert band.verified_km == conformal.HORIZON_SCALE_KM  # ten scores, all at H0


def test_verified_distance_is_the_twentieth_longest_held_out_horizon():
    """D_v: at least MIN_BUCKET_SCORES (20) held-out forecasts at or beyond it (by hand:
    horizons 1 000 … 30 000 km → the 20th longest is 11 000 km); with fewer scores the
    shortest; none → None. The band carries it and says it in its JSON."""
    h = 1000.0 * np.arange(1, 31)
    assert conformal.MIN_BUCKET_SCORES == 20
    assert conformal.verified_distance_km(h[::-1]) == 11_000.0
    assert conformal.verified_distance_km(h[:12]) == 1_000.0
    assert conformal.verified_distance_km([]) is None
    band = conformal.conformal_band(h, np.ones(30), 0.8)
    assert band.verified_km == 11_000.0 and band.to_dict()["verified_km"] == 11_000.0
    # horizons the band drops (not finite, ≤ 0) do not count
    h2 = np.concatenate([h, [np.nan, -5.0, 0.0, 1e9]])
    e2 = np.concatenate([np.ones(30), [1.0, 1.0, 1.0, np.nan]])
    assert conformal.conformal_band(h2, e2, 0.8).verified_km == 11_000.0


def _analysis(amplitude_um, order=18, extra_um=0.3):
    x = np.arange(N) * 1.0
    r = amplitude_um * np.cos(2 * np.pi * order * x / N) + extra_um * np.cos(2 * np.pi * 5 * x / N)
    return analyze_profile(make_profile(x, r), radius_m=R)


@pytest.mark.parametrize(
    "amplitudes,mileages",
    [
        ([1e-6, 1e-6, 1e-6, 1e-6], [0.0, 1.0, 2.0, 3.0]),  # nothing, 1 km apart
        ([1.0, 30.0, 900.0, 5_000.0], [0.0, 10.0, 20.0, 30.0]),  # 5 mm in 30 km
        ([50.0, 5.0, 0.5, 0.05], [0.0, 1e4, 2e4, 3e4]),  # steep decay
        ([3.0, 3.0001, 3.0, 3.0001], [0.0, 1e5, 2e5, 3e5]),  # flat
    ],
)
def test_forecasts_stay_finite_for_absurd_histories(amplitudes, mileages):
    h = WheelHistory("w", tuple(mileages), tuple(_analysis(a) for a in amplitudes), R)
    g = np.full(40, 1e4)  # 10 000 dB per 1 000 km
    f = fc.forecast_history(h, g, speed_kmh=300.0, horizon_km=2e6)
    t = f.trajectory
    for arr in (t.level_db, t.level_low_db, t.level_high_db, t.oor_mm, t.oor_high_mm):
        assert np.all(np.isfinite(arr))
    for th in f.thresholds:
        assert all(v is None or math.isfinite(v) for v in (th.distance_km, *th.band_km))
    assert abs(sum(f.shapes["weights"].values()) - 1.0) < 1e-5  # (rounded to 1e-6 each)


def test_conformal_band_covers_the_hidden_level_on_seeded_synthetic_histories():
    """Six growth families (prognosis.synthetic, seed 2027, 5 wheels each, 4–7 profiles), the
    last profile hidden (≥ 3 shown): the nominal 90 % band of the band-maximum level at the
    hidden mileage contains the measured one on ≥ 80 % of the wheels (measured: 27 of 30),
    and on more wheels than the physics-only model band (measured: 22 of 30)."""
    from wheelpoly_core.prognosis import synthetic as syn
    from wheelpoly_core.prognosis.history import band_levels

    hs = [syn.history_of(w) for w in syn.synthetic_wheels(5, seed=2027)]
    shown = [h.head(h.n_profiles - 1) for h in hs]
    full = {h.key: h for h in hs}
    cover = {}
    for shapes in (True, False):
        out, _ = fc.forecast_fleet(shown, np.full(40, 0.05), shapes=shapes)
        inside = []
        for t in shown:
            h, f = full[t.key], out[t.key]
            assert f.risk == 0.05  # the calibration's 5–95 % band
            measured = band_levels(h, (10, 30))[t.n_profiles].max()
            _, lo, hi = f.band_max_at(h.mileage_km[t.n_profiles] - t.mileage_km[-1])
            inside.append(lo <= measured <= hi)
        cover[shapes] = np.mean(inside)
        if shapes:
            assert all(out[t.key].shapes["band"]["source"] == "conformal" for t in shown)
    assert cover[True] >= 0.8
    assert cover[True] > cover[False]
