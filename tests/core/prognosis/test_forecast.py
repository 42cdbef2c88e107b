"""Forecast of one wheel (issue 9, capability 3): threshold crossings of a known exponential
growth, computed by hand, and the backtest's reproducibility on the demo fleet."""

from __future__ import annotations

import math
from datetime import date, timedelta

import numpy as np
import pytest

from wheelpoly_core import prognosis as fc
from wheelpoly_core.analysis import analyze_profile
from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.profiles import make_profile
from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.prognosis import trajectory
from wheelpoly_core.standards import en15313

N = 2700  # samples (1 mm), a multiple of 2·18 so the sampled cosine reaches ±a exactly
R = N / (2e3 * math.pi)
ORDER = 18
A0 = 20.0  # µm, 0-peak
RATE = 0.4  # dB per 1000 km at multiplier 1
M = 1.5


def start(amplitude=A0, order=ORDER, extra=None):
    x = np.arange(N) * 1.0
    r = amplitude * np.cos(2 * np.pi * order * x / N)
    if extra is not None:
        r = r + extra(x)
    return fc.start_profile(analyze_profile(make_profile(x, r), radius_m=R))


def growth(rate=RATE, order=ORDER):
    g = np.zeros(40)
    g[order - 1] = rate
    return g


def calibration(m=M, low=None, high=None, noise_um=0.0, noise_db=0.0):
    return cb.Calibration(
        multiplier=m, low=m if low is None else low, high=m if high is None else high,
        sd=0.0, n_profiles=5, source="wheel", noise_um=noise_um, noise_db=noise_db,
    )  # fmt: skip


def test_crossings_of_a_known_exponential_growth():
    """L(d) = L0 + m·g·d: watch and alarm at (T − L0)/(m·g); EN 15313 where 2·a(d) reaches the
    limit; dates at km_per_day; recommended = the earliest alarm."""
    f = fc.forecast_profile(
        start(), growth(), calibration=calibration(), speed_kmh=300.0, start_mileage_km=40_000,
        start_date=date(2026, 11, 1), km_per_day=1_500.0,
    )  # fmt: skip
    l0 = 20 * math.log10(A0 / math.sqrt(2))
    rate = M * RATE / 1e3  # dB per km
    watch, alarm = (24 - l0) / rate, (30 - l0) / rate
    limit_mm = en15313.oor_limit(speed_kmh=300.0, diameter_m=2 * R)
    assert limit_mm == 0.5
    oor = 20 * math.log10(limit_mm * 1e3 / (2 * A0)) / rate  # peak-to-peak 2a reaches the limit
    t = {th.name: th for th in f.thresholds}
    assert set(t) == {"order_level_watch", "order_level_alarm", "en15313_oor"}
    assert t["order_level_watch"].distance_km == pytest.approx(watch, abs=0.01)
    assert t["order_level_alarm"].distance_km == pytest.approx(alarm, abs=0.01)
    assert t["en15313_oor"].distance_km == pytest.approx(oor, abs=0.5)
    assert t["order_level_alarm"].mileage_km == pytest.approx(40_000 + alarm, abs=0.01)
    assert (
        t["order_level_alarm"].date
        == (date(2026, 11, 1) + timedelta(days=alarm / 1500)).isoformat()
    )
    # no uncertainty given: the band collapses onto the central value
    lo, hi = t["order_level_alarm"].band_km
    assert lo == pytest.approx(alarm, abs=0.01) and hi == pytest.approx(alarm, abs=0.01)
    assert f.limiting_threshold == "order_level_alarm"
    assert f.recommended_reprofiling_km == pytest.approx(40_000 + alarm, abs=0.01)
    assert f.recommended_reprofiling_distance_km == pytest.approx(alarm, abs=0.01)
    assert f.dominant_order == ORDER
    # the trajectory is the same straight line in dB
    traj = f.trajectory
    i = list(traj.orders).index(ORDER)
    np.testing.assert_allclose(traj.level_db[:, i], l0 + rate * traj.distance_km, atol=1e-9)
    np.testing.assert_allclose(traj.oor_mm, 2 * A0 * 10 ** (rate * traj.distance_km / 20) / 1e3,
                               rtol=1e-9)  # fmt: skip


def test_band_crossings_are_the_hand_solved_quadratic():
    """Upper curve L0 + m g d + √((Δm g d)² + 2(zσ)²) = T: (A − b d)² = (c d)² + s² with
    A = T − L0, b = m·g, c = Δm·g, s² = 2(zσ)², σ² = σ_r² + (8.686 σ_a/a)²."""
    noise_db, noise_um, low, high = 0.5, 0.3, 1.0, 2.0
    cal = calibration(low=low, high=high, noise_um=noise_um, noise_db=noise_db)
    f = fc.forecast_profile(start(), growth(), calibration=cal, horizon_km=500_000)
    z = 1.6448536269514722
    sigma = math.hypot(noise_db, 20 / math.log(10) * noise_um / A0)
    s2 = 2 * (z * sigma) ** 2
    l0 = 20 * math.log10(A0 / math.sqrt(2))
    b = M * RATE / 1e3

    def early(c, big_a):  # smallest root of (b² − c²) d² − 2 A b d + A² − s² = 0
        qa, qb, qc = b * b - c * c, -2 * big_a * b, big_a * big_a - s2
        return (-qb - math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)

    def late(c, big_a):  # lower curve: (b d − A)² = (c d)² + s², the root with b d > A
        qa, qb, qc = b * b - c * c, -2 * big_a * b, big_a * big_a - s2
        return (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)

    th = f.threshold("order_level_alarm")
    big_a = 30 - l0
    assert th.band_km[0] == pytest.approx(early((high - M) * RATE / 1e3, big_a), abs=0.01)
    assert th.band_km[1] == pytest.approx(late((M - low) * RATE / 1e3, big_a), abs=0.01)
    assert th.band_km[0] < th.distance_km < th.band_km[1]
    mid, _, hi = f.band_max_at(10_000.0)
    assert mid == pytest.approx(l0 + b * 10_000, abs=1e-9)
    assert hi - mid == pytest.approx(math.sqrt(((high - M) * RATE * 10) ** 2 + s2), abs=1e-9)


def test_axlebox_thresholds_from_a_correlation():
    """y = −20 g + 2 g/dB · L_max: 50 g at L_max = 35 dB, 20 g at 20 dB (already reached)."""
    ab = fc.AxleboxModel(slope_g_per_db=2.0, intercept_g=-20.0, n=12, r_squared=0.9)
    f = fc.forecast_profile(start(), growth(), calibration=calibration(), axlebox=ab)
    l0 = 20 * math.log10(A0 / math.sqrt(2))
    rate = M * RATE / 1e3
    assert f.threshold("axlebox_rms_alarm").distance_km == pytest.approx((35 - l0) / rate, abs=0.01)
    assert f.threshold("axlebox_rms_watch").distance_km == 0.0
    assert f.threshold("axlebox_rms_alarm").limit == 50.0
    # the order-level alarm (30 dB) comes before the axle-box alarm (35 dB)
    assert f.limiting_threshold == "order_level_alarm"
    no_ab = fc.forecast_profile(start(), growth(), calibration=calibration())
    assert no_ab.threshold("axlebox_rms_alarm") is None


def test_not_crossed_within_the_horizon_is_null_and_a_decaying_order_never_crosses():
    f = fc.forecast_profile(start(), growth(-0.2), calibration=calibration(), speed_kmh=300.0)
    for th in f.thresholds:
        assert th.distance_km is None and th.mileage_km is None and th.date is None
    assert f.recommended_reprofiling_km is None and f.limiting_threshold is None
    d = f.to_dict()
    assert d["recommended_reprofiling_km"] is None
    assert d["thresholds"][0]["band_km"] == [None, None]


def test_already_above_a_limit_crosses_at_zero():
    f = fc.forecast_profile(start(amplitude=60.0), growth(), calibration=calibration())
    assert f.threshold("order_level_alarm").distance_km == 0.0  # 32.5 dB ≥ 30 dB now


def test_growth_outside_the_band_moves_the_profile_not_the_order_level():
    """Order 3 grows, the band 10–30 is flat: the order-level thresholds never cross but the
    out-of-round value of the predicted profile does (the profile is rebuilt from all orders)."""
    f = fc.forecast_profile(
        start(amplitude=5.0, order=3), growth(order=3), calibration=calibration(), speed_kmh=300.0
    )
    assert f.threshold("order_level_alarm").distance_km is None
    rate = M * RATE / 1e3
    assert f.threshold("en15313_oor").distance_km == pytest.approx(
        20 * math.log10(500 / 10.0) / rate, abs=0.5
    )


def test_growth_source_callable_and_validation():
    calls = []

    def source(orders, radius_m):
        calls.append(radius_m)
        return np.where(orders == ORDER, RATE, 0.0)

    a = fc.forecast_profile(start(), source, calibration=calibration(), radius_m=0.43)
    b = fc.forecast_profile(start(), growth(), calibration=calibration(), radius_m=0.43)
    assert calls == [0.43]
    assert (
        a.threshold("order_level_alarm").distance_km == b.threshold("order_level_alarm").distance_km
    )
    with pytest.raises(InvalidParameter, match="growth"):
        fc.forecast_profile(start(), np.ones(10), calibration=calibration())
    with pytest.raises(InvalidParameter, match="horizon_km"):
        fc.forecast_profile(start(), growth(), horizon_km=-1.0)


def test_backtest_on_the_demo_fleet_is_reproducible_with_the_seed():
    """Car 1 of the demo fleet (8 wheels, 7 profiles each), constructed growth rates: the same
    seed gives the same figures to the bit, another seed other figures."""
    from app import demo
    from wheelpoly_core.prognosis import backtest as bt

    g = np.full(40, -0.05)
    g[14:22] = 0.35  # a constructed growth spectrum (orders 15–22 grow)
    keys = [w.key for w in demo.fleet_model().wheels if w.car == 1]

    def run(seed):
        hs, truth = demo.fleet_histories(demo.fleet_model(seed), wheels=keys)
        return bt.backtest(hs, g, speed_kmh=300.0, km_per_day=1500.0, truth=truth)

    one, two = run(demo.DEFAULT_SEED), run(demo.DEFAULT_SEED)
    assert one.to_dict() == two.to_dict()
    assert one.n_wheels == 8 and all(w.n_profiles_used == 6 for w in one.wheels)
    assert all(w.hidden_mileage_km == 110_000.0 and w.start_mileage_km == 95_000.0
               for w in one.wheels)  # fmt: skip
    assert 0.0 <= one.coverage_of_band <= 1.0 and one.km_error_basis == "truth"
    assert one.p90_abs_error_db >= one.median_abs_error_db > 0
    assert run(7).to_dict() != one.to_dict()
    # the same per-wheel level errors by hand: predicted band maximum at 110 Mm − measured
    for w in one.wheels:
        assert w.error_db == pytest.approx(w.predicted_db - w.measured_db, abs=1e-12)
        assert w.inside_band == (w.low_db <= w.measured_db <= w.high_db)
    errs = np.abs([w.error_db for w in one.wheels])
    assert one.median_abs_error_db == pytest.approx(np.median(errs), abs=1e-12)


def test_backtest_without_truth_interpolates_straddled_crossings():
    """Without the generating law, a true crossing is known only where the hidden interval
    straddles the limit: linear in dB between the last two measured band maxima."""
    from app import demo
    from wheelpoly_core.prognosis import backtest as bt

    g = np.full(40, -0.05)
    g[14:22] = 0.35
    keys = [w.key for w in demo.fleet_model().wheels if w.car in (1, 7)]
    hs, _ = demo.fleet_histories(demo.fleet_model(), wheels=keys)
    res = bt.backtest(hs, g, speed_kmh=300.0)
    assert res.km_error_basis == "interpolated"
    by_key = {h.key: h for h in hs}
    n = 0
    for w in res.wheels:
        h = by_key[w.key]
        l0 = float(np.max(h.analyses[-2].orders.level_db[9:30]))
        l1 = float(np.max(h.analyses[-1].orders.level_db[9:30]))
        if l0 < 30.0 <= l1:
            n += 1
            expect = 95_000 + (30.0 - l0) / (l1 - l0) * 15_000
            assert w.true_alarm_km == pytest.approx(expect, abs=1e-6)
        else:
            assert w.true_alarm_km is None
    assert n >= 1 and res.n_km_to_alarm + res.n_missed == n


def test_forecast_fleet_is_calibrate_fleet_then_forecast_history():
    from app import demo

    keys = ["CR400-0101/7/3/L", "CR400-0101/7/3/R", "CR400-0101/1/1/L"]
    hs, _ = demo.fleet_histories(demo.fleet_model(), wheels=keys)
    assert [h.key for h in hs] == [keys[2], keys[0], keys[1]]  # fleet order
    hs[0] = hs[0].head(2)  # too short for an own fit: the fleet prior alone
    g = np.zeros(40)
    g[18] = 0.4
    out, prior = fc.forecast_fleet(hs, g, speed_kmh=300.0, km_per_day=1500.0)
    cals, prior2 = cb.calibrate_fleet(hs, g)
    assert prior == prior2 and prior.n_wheels == 2
    assert [out[k].calibration.source for k in keys] == ["wheel", "wheel", "fleet"]
    # the held-out errors of every wheel, pooled for the others (prognosis.model_choice)
    from wheelpoly_core.prognosis.history import band_amplitudes
    from wheelpoly_core.prognosis.model_choice import SkillRecords, skill_records

    recs = {h.key: skill_records(h.mileage_km, band_amplitudes(h, (10, 30)), g[9:30],
                                 prior=prior) for h in hs}  # fmt: skip
    assert recs[keys[2]].n == 0 and recs[keys[0]].n > 0
    for h in hs:
        fleet = SkillRecords.concat([r for k, r in recs.items() if k != h.key])
        ref = fc.forecast_history(h, g, calibration=cals[h.key], speed_kmh=300.0,
                                  km_per_day=1500.0, fleet_records=fleet)  # fmt: skip
        assert out[h.key].to_dict() == ref.to_dict()
    # without shapes: calibrate_fleet, then the physics forecast of each wheel
    plain, _ = fc.forecast_fleet(hs, g, speed_kmh=300.0, km_per_day=1500.0, shapes=False)
    for h in hs:
        ref = fc.forecast_history(h, g, calibration=cals[h.key], speed_kmh=300.0,
                                  km_per_day=1500.0, shapes=False)  # fmt: skip
        assert plain[h.key].to_dict() == ref.to_dict() and ref.shapes is None


def test_axlebox_model_fit_is_the_least_squares_line():
    lv = np.array([18.0, 22.0, 25.0, 28.0, 31.0])
    ab = fc.AxleboxModel.fit(lv, 4.0 + 1.5 * (lv - 10.0))  # exact line: slope 1.5, icpt −11
    assert ab.slope_g_per_db == pytest.approx(1.5, rel=1e-12)
    assert ab.intercept_g == pytest.approx(-11.0, rel=1e-12)
    assert ab.r_squared == pytest.approx(1.0) and ab.n == 5
    assert ab.level_for(50.0) == pytest.approx(61.0 / 1.5)


def test_screening_source_is_the_screening_model():
    """The source returns screening.growth_rates (one speed) and growth_rates_distribution
    (a distribution) of the model it was given, at the wheel's radius."""
    from wheelpoly_core.wear import screening as scr

    f = np.arange(1.0, 2501.0)
    t = np.zeros((f.size, 8, 8), dtype=complex)
    t[:, range(8), range(8)] = (2e9 * np.exp(1j * (0.5 + f / 400.0)))[:, None]
    wear = scr.WearLinearisation(
        wear_m=1e-12,
        d_wear_d_load=3e-16,
        d_wear_d_creepage_x=0.0,
        d_wear_d_creepage_y=0.0,
        semi_axis_a_m=6e-3,
        load_n=6e4,
    )
    model = scr.ScreeningModel(frequencies_hz=f, transfer=t, contact_stiffness=1.4e9,
                               nominal_radius_m=0.43, wear=wear)  # fmt: skip
    orders = np.arange(1, 41)
    src = fc.screening_growth(250.0, model=model)
    ref = scr.growth_rates(orders, 250.0, radius_m=0.44, model=model)
    np.testing.assert_array_equal(src(orders, 0.44), ref.growth_db_per_1000km)
    dist = [(200.0, 0.3), (280.0, 0.7)]
    src_d = fc.screening_growth(speed_distribution=dist, model=model)
    ref_d = scr.growth_rates_distribution(orders, dist, radius_m=0.44, model=model)
    np.testing.assert_array_equal(src_d(orders, 0.44), ref_d.growth_db_per_1000km)
    with pytest.raises(InvalidParameter, match="speed"):
        fc.screening_growth()


def test_growth_from_a_wear_loop_run_is_the_level_slope():
    """Levels made linear in distance with known slopes on wheel 3R (index 5): the rates are
    those slopes per 1000 km; an order that never reaches 0.1 µm gets 0."""
    from types import SimpleNamespace

    d = np.array([550.0, 1100.0, 1650.0, 2200.0])
    slope = np.linspace(-2.0, 3.0, 40) * 1e-3  # dB per km
    lv0 = np.full((8, 40), 10.0)
    lv0[5, 39] = -30.0  # 0.045 µm: dust
    levels = lv0[None, :, :] + slope[None, None, :] * d[:, None, None]

    def amp(lv):
        return np.sqrt(2) * 10 ** (lv / 20)

    state = SimpleNamespace(
        iteration=4,
        history={"cumulative_distance_km": d, "level_db": levels, "amplitude_um": amp(levels)},
        initial_spectrum=lambda: {"level_db": lv0, "amplitude_um": amp(lv0)},
    )
    rates = fc.growth_from_wear_loop(state, "3R")
    np.testing.assert_allclose(rates[:39], slope[:39] * 1e3, rtol=1e-10)
    assert rates[39] == 0.0
    with pytest.raises(InvalidParameter):
        fc.growth_from_wear_loop(SimpleNamespace(iteration=0), 0)


def test_predicted_profile_is_the_inverse_dft_of_the_scaled_spectrum():
    """The OOR trajectory equals max − min of irfft(X_n·10^(m g_n d/20)) computed here."""
    rng = np.random.default_rng(2)
    x = np.arange(N) * 1.0
    r = rng.normal(0, 3, N) + 8 * np.cos(2 * np.pi * 3 * x / N + 1.0)
    st = fc.start_profile(analyze_profile(make_profile(x, r), radius_m=R))
    g = rng.normal(0.1, 0.3, 40)
    f = fc.forecast_profile(st, g, calibration=calibration(), n_points=11, horizon_km=30_000)
    spec = st.track_spectra[0]
    for d, oor in zip(f.trajectory.distance_km, f.trajectory.oor_mm, strict=True):
        xs = spec.copy()
        xs[1:41] *= 10 ** (M * g * d / 1e3 / 20)
        p = np.fft.irfft(xs, n=st.n_angles)
        assert oor == pytest.approx((p.max() - p.min()) / 1e3, rel=1e-9)


def test_a_finely_sampled_profile_is_evaluated_on_a_subset_with_the_same_crossing():
    """A 36 000-sample profile (0.075 mm spacing) is evaluated at every 9th angle
    (≤ 4 096 angles, bounded memory): its EN 15313 crossing equals the hand value
    20·log10(limit/2a)/rate within the same 0.5 km as the 2 700-sample profile, since the
    kept angles still include the cosine's crests (36 000 / 9 = 4 000, a multiple of 2·18)."""
    n = 36_000
    x = np.arange(n) * (2e3 * math.pi * R / n)
    r = A0 * np.cos(2 * np.pi * ORDER * np.arange(n) / n)
    s = fc.start_profile(analyze_profile(make_profile(x, r), radius_m=R))
    assert s.n_angles == n and -(-n // trajectory._MAX_OOR_ANGLES) == 9
    f = fc.forecast_profile(s, growth(), calibration=calibration(), speed_kmh=300.0)
    rate = M * RATE / 1e3
    oor = 20 * math.log10(0.5e3 / (2 * A0)) / rate
    assert f.threshold("en15313_oor").distance_km == pytest.approx(oor, abs=0.5)


def test_the_oor_grid_values_are_computed_once_per_scenario_and_unchanged(monkeypatch):
    """The predicted profiles' OOR on the trajectory grid serves the crossing search and the
    trajectory (issue 17: it was computed twice per scenario): the three scenarios' grid rows
    in one call (fc18; three grid products before, six before that), and the same forecast,
    bit for bit, as with nothing kept (each grid OOR of a scenario computed anew at every
    ask, the formulation before), with and without an uncertainty band."""
    import wheelpoly_core.prognosis.forecast as fmod

    n_points = 41
    grid_rows = []
    real_of_offsets = trajectory.oor_of_offsets

    def counting(ob, level0, offsets):
        if offsets.shape[0] % n_points == 0:
            grid_rows.append(offsets.shape[0])
        return real_of_offsets(ob, level0, offsets)

    monkeypatch.setattr(trajectory, "oor_of_offsets", counting)
    monkeypatch.setattr(fmod, "oor_of_offsets", counting)

    def anew(self, ob, which):  # nothing kept
        return fmod.oor_of_offsets(ob, self.level0, self.offsets(self.grid, which))

    cals = (calibration(), calibration(low=1.2, high=1.9, noise_um=0.3, noise_db=0.4))
    for cal in cals:
        kw = dict(calibration=cal, speed_kmh=300.0, n_points=n_points, horizon_km=300_000.0)
        grid_rows.clear()
        new = fc.forecast_profile(start(), growth(), **kw)
        assert grid_rows == [3 * n_points]
        assert new.threshold("en15313_oor").distance_km is not None
        with monkeypatch.context() as m:
            m.setattr(fmod._GridOffsets, "grid_oor", anew)
            grid_rows.clear()
            old = fc.forecast_profile(start(), growth(), **kw)
        assert grid_rows == [n_points] * 6
        assert new.to_dict() == old.to_dict()
        for name in ("oor_mm", "oor_low_mm", "oor_high_mm"):
            a, b = getattr(new.trajectory, name), getattr(old.trajectory, name)
            assert a.tobytes() == b.tobytes()
