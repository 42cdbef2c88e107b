"""Per-order model error of the growth calibration (prognosis/order_error.py): the
DerSimonian–Laird meta-regression estimator against a hand computation and the fleet prior's
own DL estimator, τ_o² = 0 leaving the one-multiplier calibration as it was, and a hand case
with one order off the model."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.prognosis import order_error as oe


def test_dl_tau2_against_a_hand_computation_in_fractions():
    # b = [1, 3, 2], v = [1/2, 1/4, 1], g = [1, 2, 3]: u = [2, 4, 1], Σug² = 27, Σugb = 32
    b, v, g = [1, 3, 2], [Fraction(1, 2), Fraction(1, 4), Fraction(1)], [1, 2, 3]
    u = [1 / x for x in v]
    m = sum(ui * gi * bi for ui, gi, bi in zip(u, g, b, strict=True)) / sum(
        ui * gi * gi for ui, gi in zip(u, g, strict=True)
    )
    assert m == Fraction(32, 27)
    q = sum(ui * (bi - m * gi) ** 2 for ui, gi, bi in zip(u, g, b, strict=True))
    c = sum(u) - Fraction(4 + 64 + 9, 27)  # Σu − Σu²g²/Σug²
    tau2 = (q - 2) / c
    assert tau2 > 0
    got = oe.dl_tau2(b, [float(x) for x in v], g)
    assert got[0] == pytest.approx(float(tau2), rel=1e-13)
    assert got[1] == pytest.approx(float(q), rel=1e-13)
    assert got[2] == 2
    assert got[3] == pytest.approx(float(m), rel=1e-14)
    # homogeneous slopes: Q ≤ J − 1, τ² = 0 (the truncation at zero)
    assert oe.dl_tau2([1.0, 2.0, 3.1], [1.0, 1.0, 1.0], [1, 2, 3])[0] == 0.0


def test_dl_tau2_with_g_one_is_the_fleet_priors_dersimonian_laird():
    # g ≡ 1: the meta-regression is the plain random-effects mean, as calibration.fleet_prior
    rng = np.random.default_rng(3)
    b = rng.normal(1.0, 0.6, 9)
    s = rng.uniform(0.1, 0.4, 9)
    fits = [cb.WheelFit(float(x), float(e), 0.1, 0.1, 5, 21, 80) for x, e in zip(b, s, strict=True)]
    prior = cb.fleet_prior(fits)
    tau2, _, _, _ = oe.dl_tau2(b, s**2, np.ones(9))
    assert tau2 > 0
    assert math.sqrt(tau2) == pytest.approx(prior.tau, rel=1e-12)
    m, se = oe.random_effects_multiplier(b, s**2, np.ones(9), tau2)
    assert m == pytest.approx(prior.mean, rel=1e-12)
    assert se == pytest.approx(prior.mean_stderr, rel=1e-12)


def _exact_history(g, m, *, amp0, off=None, delta=0.0, d_km=(0.0, 10_000.0, 20_000.0, 30_000.0)):
    """Amplitudes (K, J) growing exactly at m·g_j dB per 1 000 km (order *off*: + *delta*)."""
    d = np.asarray(d_km) / 1e3
    rate = m * np.asarray(g, dtype=float)
    if off is not None:
        rate[off] += delta
    return np.asarray(d_km), np.asarray(amp0)[None, :] * 10.0 ** (np.outer(d, rate) / 20.0)


def test_blup_and_random_effects_with_one_order_off_the_model():
    """21 orders with known g_j, slopes exactly m·g_j except one large order off by Δ (the
    trailer case: the order that grows carries most of the weight): with τ_o² = 0 that order
    would set m; with the per-order error m is the others' (m_RE − m = g_o Δ w_o / Σ g² w
    exactly, b_j = m g_j elsewhere) and the order's rate is its own slope."""
    g = np.linspace(-0.2, 0.2, 21) + 0.013
    m, off, delta = 1.5, 10, 0.4
    amp0 = np.full(21, 0.3)
    amp0[off] = 12.0
    d, a = _exact_history(g, m, amp0=amp0, off=off, delta=delta)
    lv = cb.DB_PER_NEPER_AMPLITUDE * np.log(a / math.sqrt(2.0))
    om = oe.order_model(d / 1e3, lv, a, g, noise_db=0.1, noise_um=0.05)
    b_true = m * g
    b_true[off] += delta
    np.testing.assert_allclose(om.slope, b_true, rtol=0, atol=1e-12)  # exponential: exact
    assert om.tau2 > 0
    w = 1.0 / (om.var + om.tau2)
    assert om.multiplier - m == pytest.approx(g[off] * delta * w[off] / (g**2 * w).sum(), rel=1e-9)
    assert abs(om.multiplier - m) < 0.05 * m
    r, lam = oe.blup_rates(om.multiplier, g, om.slope, om.var, om.tau2)
    assert lam[off] > 0.99
    assert abs(r[off] - b_true[off]) < 0.01 * delta
    # the fixed-effect (one-multiplier) fit is pulled by the large order
    w0 = 1.0 / om.var
    m_fe = (g * om.slope * w0).sum() / (g**2 * w0).sum()
    assert abs(m_fe - m) > 5 * abs(om.multiplier - m)
    # through fit_wheel: the random-effects m replaces the one-multiplier fit's, and the
    # calibration forecasts each band order at its BLUP rate
    fit = cb.fit_wheel(d, a, g, order_error=True)
    assert fit.order_tau > 0 and fit.multiplier != fit.common_multiplier
    assert abs(fit.multiplier - m) < abs(fit.common_multiplier - m)
    rates, lam_fit, _ = cb.calibrate(fit).order_rates(g)
    assert abs(rates[off] - b_true[off]) < 0.01 * delta
    assert lam_fit[off] > 0.99
    # off (the default): the one-multiplier fit, every order at m̂·g
    plain = cb.fit_wheel(d, a, g)
    assert plain.multiplier == fit.common_multiplier and plain.order_slope is None
    assert np.array_equal(cb.calibrate(plain).order_rates(g)[0], plain.multiplier * g)


def test_tau_zero_leaves_the_one_multiplier_calibration_as_it_was():
    """Every order on the model (b_j = m g_j exactly): Q = 0, τ_o² = 0, and the calibration is
    the one-multiplier fit bit for bit: m, its sandwich s.e., rates m·g (λ = 0)."""
    g = np.linspace(-0.2, 0.2, 21) + 0.013
    amp0 = np.linspace(1.0, 8.0, 21)
    d, a = _exact_history(g, 1.5, amp0=amp0)
    fit = cb.fit_wheel(d, a, g, order_error=True)
    plain = cb.fit_wheel(d, a, g)
    assert fit.order_tau == 0.0
    assert fit.multiplier == fit.common_multiplier == plain.multiplier
    assert fit.stderr == plain.stderr and fit.noise_db == plain.noise_db
    assert fit.multiplier == pytest.approx(1.5, rel=1e-9)
    cal = cb.calibrate(fit)
    r, lam, _ = cal.order_rates(g)
    assert np.array_equal(r, cal.multiplier * g) and not lam.any()
    r0, lam0 = oe.blup_rates(1.5, g, g, np.ones(21), 0.0)
    assert np.array_equal(r0, 1.5 * g) and not lam0.any()
    # a fit with a model error but τ_o = 0 stored (a fit of before this model): m·g
    old = cb.WheelFit(1.2, 0.1, 0.1, 0.1, 4, 21, 62)
    assert np.array_equal(oe.fit_order_rates(old, 1.2, g)[0], 1.2 * g)


def test_background_level_variance_is_log_rayleigh():
    # var ln|Rayleigh| = π²/24; in dB (20/ln 10)²·π²/24 ≈ (5.57 dB)²
    rng = np.random.default_rng(0)
    a = np.abs(rng.normal(size=400_000) + 1j * rng.normal(size=400_000))
    assert np.var(20 * np.log10(a)) == pytest.approx(oe.BACKGROUND_LEVEL_VAR_DB2, rel=0.01)
    assert math.sqrt(oe.BACKGROUND_LEVEL_VAR_DB2) == pytest.approx(5.57, abs=0.005)
