"""Calibration of the growth multiplier and the empirical law (issue 9, capability 4).

References: synthetic histories generated here, independently of the fitting code, by
exponential growth of complex order amplitudes with a known multiplier, additive complex
noise and a multiplicative repeatability; the empirical law from data made with α, β.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelpoly_core.errors import InsufficientData
from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.prognosis.history import WheelHistory, order_values
from wheelpoly_core.prognosis.shapes import fit_empirical_law

ORDERS = np.arange(10, 31)
#: A growth spectrum at multiplier 1 [dB per 1000 km]: a peak at order 19, decay elsewhere.
GROWTH = 0.3 * np.exp(-(((ORDERS - 19) / 3.0) ** 2)) - 0.05


def synthetic_history(rng, m_true, mileage_km, *, a0_um=1.0, noise_um=0.2, repeat_db=0.5):
    """Measured 0-peak amplitudes (K, J) of orders whose complex amplitude grows as
    a0·exp(m·g·d / 8.686) (d in 1000 km), plus complex noise of rms noise_um/√2 per
    component and a log-normal repeatability of repeat_db."""
    d = np.asarray(mileage_km, dtype=float)[:, None] / 1e3
    phase = rng.uniform(0, 2 * np.pi, ORDERS.size)
    true = a0_um * np.exp(m_true * GROWTH * d / (20 / math.log(10))) * np.exp(1j * phase)
    rep = np.exp(rng.normal(0, repeat_db / (20 / math.log(10)), true.shape))
    noise = rng.normal(0, noise_um / math.sqrt(2), true.shape) * (1 + 0j)
    noise += 1j * rng.normal(0, noise_um / math.sqrt(2), true.shape)
    return np.abs(true * rep + noise)


MILEAGES = (1_000.0, 15_000.0, 30_000.0, 45_000.0, 60_000.0, 75_000.0)


def test_own_fit_recovers_a_known_multiplier_and_its_band_covers_it():
    """Within 10 % in every trial; the 5–95 % band covers the truth in ≥ 80 % of 200 seeded
    trials (nominal 90 %)."""
    m_true = 1.7
    covered, errors = 0, []
    for seed in range(200):
        rng = np.random.default_rng([9, seed])
        amp = synthetic_history(rng, m_true, MILEAGES, repeat_db=0.4)
        cal = cb.calibrate(cb.fit_wheel(MILEAGES, amp, GROWTH))
        assert cal.source == "wheel" and cal.n_profiles == 6
        errors.append(cal.multiplier / m_true - 1)
        covered += cal.low <= m_true <= cal.high
    assert np.max(np.abs(errors)) < 0.10
    assert covered / 200 >= 0.80
    assert abs(np.mean(errors)) < 0.02  # no bias beyond 2 %


def test_own_fit_noise_components_are_recovered():
    rng = np.random.default_rng(3)
    fits = [
        cb.fit_wheel(MILEAGES, synthetic_history(rng, 1.0, MILEAGES, repeat_db=0.8), GROWTH)
        for _ in range(20)
    ]
    # repeatability 0.8 dB, additive noise 0.2 µm (amplitude scatter ≈ rms/√2 per component)
    assert np.median([f.noise_db for f in fits]) == pytest.approx(0.8, rel=0.25)
    assert np.median([f.noise_um for f in fits]) == pytest.approx(0.2 / math.sqrt(2), rel=0.4)


def _fleet(seed, mu=1.5, tau=0.3, n=40):
    rng = np.random.default_rng([21, seed])
    truth, fits, lengths = [], [], []
    for i in range(n):
        m = rng.normal(mu, tau)
        k = 3 if i % 2 else 6
        miles = np.linspace(1_000, 12_500 * (k - 1), k)
        amp = synthetic_history(rng, m, miles, a0_um=2.0, repeat_db=1.5)
        truth.append(m)
        fits.append(cb.fit_wheel(miles, amp, GROWTH))
        lengths.append(k)
    return np.array(truth), fits, np.array(lengths)


def test_fleet_pooling_leans_on_the_fleet_with_few_profiles():
    """Empirical Bayes over 5 seeded fleets of 40 wheels (m ~ N(1.5, 0.3²)): the prior recovers
    the fleet's mean and spread; a wheel with 3 profiles is shrunk more than one with 6;
    pooling lowers the error over the fleet and its band still covers the truth; a wheel with
    fewer than 3 profiles takes the fleet prior."""
    own_se, pooled_se, covered, n = 0.0, 0.0, 0, 0
    for seed in range(5):
        truth, fits, lengths = _fleet(seed)
        prior = cb.fleet_prior(fits)
        assert prior.n_wheels == 40
        assert prior.mean == pytest.approx(1.5, abs=0.15)
        assert 0.1 < prior.tau < 0.5
        cals = [cb.calibrate(f, prior) for f in fits]
        b = np.array([c.shrinkage for c in cals])
        assert b[lengths == 3].mean() > b[lengths == 6].mean()
        own_se += np.sum((np.array([f.multiplier for f in fits]) - truth) ** 2)
        pooled_se += np.sum((np.array([c.multiplier for c in cals]) - truth) ** 2)
        covered += sum(c.low <= t <= c.high for c, t in zip(cals, truth, strict=True))
        n += len(truth)
        for c in cals:  # between the wheel's own value and the fleet mean, and narrower
            lo, hi = sorted((c.own.multiplier, prior.mean))
            assert lo - 1e-12 <= c.multiplier <= hi + 1e-12
            assert c.sd < c.own.stderr and c.source == "wheel"
    assert pooled_se < 0.85 * own_se
    assert covered / n >= 0.8
    fleet = cb.calibrate(None, prior)
    assert fleet.source == "fleet" and fleet.multiplier == prior.mean and fleet.n_profiles == 0
    assert fleet.high - fleet.low == pytest.approx(2 * 1.6448536 * prior.sd, rel=1e-6)


def test_default_calibration_is_an_order_of_magnitude():
    c = cb.calibrate(None, None)
    assert c.source == "default" and c.multiplier == 1.0
    assert c.low == pytest.approx(0.1, rel=1e-9) and c.high == pytest.approx(10.0, rel=1e-9)


def test_fit_refuses_too_few_profiles():
    with pytest.raises(InsufficientData, match="at least 3"):
        cb.fit_wheel([1_000, 2_000], np.ones((2, ORDERS.size)), GROWTH)


def test_empirical_law_recovers_alpha_beta():
    """RM_dB = α·β^d with the source study's α = 0.312, β = 1.167 (d in Mm)."""
    d = np.linspace(0, 30, 31)
    exact = fit_empirical_law(d, 0.312 * 1.167**d)
    assert exact.alpha == pytest.approx(0.312, rel=1e-6)
    assert exact.beta == pytest.approx(1.167, rel=1e-7)
    assert exact.r_squared == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(5)
    noisy = fit_empirical_law(d, 0.312 * 1.167**d + rng.normal(0, 0.3, d.size))
    assert noisy.alpha == pytest.approx(0.312, rel=0.1)
    assert noisy.beta == pytest.approx(1.167, rel=0.005)
    assert noisy.r_squared > 0.99
    assert abs(noisy.alpha - 0.312) < 3 * noisy.alpha_stderr


def test_stored_analysis_json_calibrates_like_the_analysis():
    """The service stores ``ProfileAnalysis.to_dict()``: a history of those JSON documents
    gives the same fit as the analyses themselves."""
    from app import demo

    (h,), _ = demo.fleet_histories(demo.fleet_model(), wheels=["CR400-0101/7/3/R"])
    stored = WheelHistory(h.key, h.mileage_km, tuple(a.to_dict() for a in h.analyses),
                             h.radius_m, h.measured_at)  # fmt: skip
    g = np.zeros(40)
    g[18] = 0.4
    assert cb.fit_history(stored, g) == cb.fit_history(h, g)
    np.testing.assert_array_equal(order_values(stored.analyses[0], "level_db"),
                                  h.analyses[0].orders.level_db)  # fmt: skip


def test_a_kept_fit_is_the_fit_of_the_same_inputs_and_only_of_those(monkeypatch):
    """The fit cache (an upload's held-out records refit the prefixes its previous refresh
    fitted): a call with the same inputs returns the fit computed from them, equal to the
    uncached computation; other inputs (one amplitude, the growth, a parameter, the same
    numbers in another shape) are fitted anew; failures are not kept; the cache is bounded."""
    monkeypatch.setattr(cb, "_FIT_CACHE", type(cb._FIT_CACHE)())
    monkeypatch.setattr(cb, "_FIT_CACHE_SIZE", 3)
    a = synthetic_history(np.random.default_rng(7), 1.4, MILEAGES)
    d = list(MILEAGES)
    ref = cb._fit_wheel(np.array(d), a.copy(), GROWTH.copy(), cb.MIN_PROFILES, 1.0, 3.0)
    first = cb.fit_wheel(d, a, GROWTH)
    assert first == ref
    assert cb.fit_wheel(np.array(d), a.copy(), list(GROWTH)) is first  # same numbers: kept
    assert len(cb._FIT_CACHE) == 1
    b = a.copy()
    b[-1, 9] *= 1.5
    others = [
        (d, b, GROWTH, {}),
        (d, a, GROWTH * 1.1, {}),
        (d, a, GROWTH, {"signal_ratio": 2.0}),
    ]
    for dd, aa, gg, kw in others:
        got = cb.fit_wheel(dd, aa, gg, **kw)
        want = cb._fit_wheel(
            np.asarray(dd, float), np.asarray(aa, float), np.asarray(gg, float),
            cb.MIN_PROFILES, 1.0, kw.get("signal_ratio", 3.0),
        )  # fmt: skip
        assert got == want and got != first
    assert len(cb._FIT_CACHE) == 3  # bounded: the oldest (first) went
    assert cb.fit_wheel(d, a, GROWTH) == ref
    with pytest.raises(InsufficientData):
        cb.fit_wheel(d[:2], a[:2], GROWTH)
    with pytest.raises(Exception, match="shape"):  # (K, J) read as another shape
        cb.fit_wheel(d, a.reshape(a.shape[1], a.shape[0]), GROWTH)
    assert len(cb._FIT_CACHE) == 3
    # prefixes of a history, as the held-out records fit them: each its own fit
    for t in range(3, len(d) + 1):
        assert cb.fit_wheel(d[:t], a[:t], GROWTH) == cb._fit_wheel(
            np.array(d[:t]), a[:t].copy(), GROWTH, cb.MIN_PROFILES, 1.0, 3.0
        )
