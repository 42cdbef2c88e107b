"""Order spectra and one-third-octave bands against analytic references.

Tolerances: levels within 0.01 dB (the issue's requirement), phases within 1e-6 rad,
Parseval to 1e-10 relative (round-off of an FFT of a few thousand points).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wheelpoly_core import profiles, spectra
from wheelpoly_core.analysis import analyze_profile
from wheelpoly_core.profiles import make_profile
from wheelpoly_core.standards import iso3095

HARMONICS = {
    1: (12.0, 0.3),
    3: (8.0, -1.2),
    17: (47.0, 0.9),
    18: (20.0, 2.5),
    19: (10.0, -2.9),
    40: (5.0, 1.7),
}


def harmonic_sum(x_mm, c_mm, harmonics=HARMONICS):
    theta = 2 * np.pi * np.asarray(x_mm) / c_mm
    return sum(a * np.cos(n * theta + ph) for n, (a, ph) in harmonics.items())


def expected_level(a_um):
    return 20 * np.log10(a_um / np.sqrt(2))


def assert_harmonics(result, harmonics=HARMONICS, db_tol=0.01, phase_tol=1e-6):
    o = result.orders
    for n, (a, ph) in harmonics.items():
        assert o.level_db[n - 1] == pytest.approx(expected_level(a), abs=db_tol), n
        dphi = np.angle(np.exp(1j * (o.phase_rad[n - 1] - ph)))
        assert abs(dphi) < phase_tol, n
    others = [n for n in range(1, o.order.shape[0] + 1) if n not in harmonics]
    # orders not in the input: at least 80 dB below the smallest input order
    assert np.all(
        o.amplitude_um[np.array(others) - 1] < 1e-4 * min(a for a, _ in harmonics.values())
    )


def test_47_um_sine_gives_30_4_db():
    n, c = 2880, 2880.0
    x = np.arange(n, dtype=float)
    r = 47.0 * np.sin(2 * np.pi * 20 * x / c)
    res = analyze_profile(make_profile(x, r))
    assert res.orders.amplitude_um[19] == pytest.approx(47.0, rel=1e-10)
    assert res.orders.level_db[19] == pytest.approx(30.4, abs=0.05)  # the design note's figure
    assert res.orders.level_db[19] == pytest.approx(20 * np.log10(47 / np.sqrt(2)), abs=1e-9)
    assert spectra.level_db(47 / np.sqrt(2)) == pytest.approx(30.4317, abs=1e-4)  # by hand
    assert res.dominant_order == 20


def test_harmonic_sum_integer_samples_per_revolution():
    x = np.arange(2880, dtype=float)
    res = analyze_profile(make_profile(x, harmonic_sum(x, 2880.0)))
    assert_harmonics(res)
    assert res.orders.wavelength_mm[16] == pytest.approx(2880.0 / 17)


def test_harmonic_sum_with_closure_drift():
    x = np.arange(2880, dtype=float)
    drift = 25.0  # µm over one circumference (end − start mismatch)
    res = analyze_profile(make_profile(x, harmonic_sum(x, 2880.0) + drift * x / 2880.0))
    assert_harmonics(res)
    assert res.tracks[0].closure_drift_um == pytest.approx(drift, abs=1e-6)


def test_harmonic_sum_non_integer_samples_per_revolution_with_drift():
    c = 2880.37  # mm: 2880.37 samples per revolution at 1 mm
    x = np.arange(2881, dtype=float)  # the record covers [0, C)
    r = harmonic_sum(x, c) - 18.0 * x / c
    res = analyze_profile(make_profile(x, r), circumference_mm=c)
    assert res.n_angles == 2880
    assert res.circumference_mm == c
    assert res.mean_radius_m == pytest.approx(c / (2000 * np.pi))
    # spline resampling error: ≤ 1e-5 dB up to order 40 at 72 samples per wavelength
    assert_harmonics(res, db_tol=0.01, phase_tol=1e-5)
    assert res.tracks[0].closure_drift_um == pytest.approx(-18.0, abs=1e-3)


def test_non_integer_with_finer_spacing_and_radius():
    r_m = 0.4301
    c = 2000 * np.pi * r_m
    dx = 0.7
    x = np.arange(0.0, c + dx, dx)
    res = analyze_profile(make_profile(x, harmonic_sum(x, c)), radius_m=r_m, allow_partial=True)
    # longer than one circumference by one sample: within tolerance -> 'full', measured C used,
    # so pass the circumference explicitly for the exact period
    assert res.revolution.status == "full"
    res = analyze_profile(make_profile(x, harmonic_sum(x, c)), radius_m=r_m, circumference_mm=c)
    assert_harmonics(res, phase_tol=1e-5)


@pytest.mark.parametrize("n", [2880, 2881])
def test_parseval_order_mean_squares_equal_variance(n):
    rng = np.random.default_rng(3)
    r = rng.normal(0, 5, n) + harmonic_sum(np.arange(n), n)
    res = analyze_profile(make_profile(np.arange(n, dtype=float), r))
    p = res.tracks[0].profile_um
    ms = res.tracks[0].mean_squares_um2
    assert ms[0] == pytest.approx(0.0, abs=1e-20)
    assert ms[1:].sum() == pytest.approx(np.var(p), rel=1e-10)
    # the reported rms per order is the same quantity
    assert np.allclose(res.orders.rms_um**2, ms[1:41], rtol=1e-12)


def test_reconstruction_from_chosen_orders():
    x = np.arange(2880, dtype=float)
    res = analyze_profile(make_profile(x, harmonic_sum(x, 2880.0)))
    sub = {n: HARMONICS[n] for n in (17, 18, 19)}
    assert np.allclose(res.reconstruct([17, 18, 19]), harmonic_sum(x, 2880.0, sub), atol=1e-8)
    with pytest.raises(ValueError):
        spectra.reconstruct(res.orders, [41], 2880)


def test_closure_ramp_response_is_the_dft_of_the_ramp():
    n = 64
    u = np.fft.rfft(np.arange(n) / n)
    assert np.allclose(profiles.ramp_response(n), u, atol=1e-12)


def test_energetic_mean_of_tracks():
    x = np.arange(2880, dtype=float)
    r1 = 10 * np.cos(2 * np.pi * 20 * x / 2880)
    r2 = 30 * np.cos(2 * np.pi * 20 * x / 2880)
    res = analyze_profile(make_profile(x, np.vstack([r1, r2]), track_mm=[-5, 5]))
    assert res.orders.rms_um[19] ** 2 == pytest.approx((10**2 / 2 + 30**2 / 2) / 2, rel=1e-10)
    assert len(res.to_dict()["tracks"]) == 2


def test_band_centres_base_ten_and_iso3095_labels():
    exact, nominal = spectra.band_centres_mm(400, 3.15)
    assert np.allclose(exact, 10 ** (np.arange(26, 4, -1) / 10))
    wl, lv = iso3095.limit_curve()
    assert np.array_equal(nominal, wl)  # the ISO 3095 curve sits on the same bands
    assert lv.shape == wl.shape == (22,)
    assert (np.diff(lv) < 0).all()  # the limit falls towards short wavelengths


def _tone_spectrum(n_samples, order, amp):
    k = np.arange(n_samples)
    return np.fft.rfft(amp * np.cos(2 * np.pi * order * k / n_samples))


def test_third_octave_tone_in_band_centre():
    lam = 10**1.6  # 39.8 mm: exact centre of the 40 mm band
    n_order = 72
    c = n_order * lam
    res = spectra.third_octave(_tone_spectrum(4096, n_order, 20.0), 4096, c)
    j = int(np.flatnonzero(res.wavelength_mm == 40.0)[0])
    assert res.level_db[j] == pytest.approx(expected_level(20.0), abs=0.01)
    assert (
        np.isneginf(np.delete(res.level_db, j)).all()
        or (np.delete(res.mean_square_um2, j) < 1e-20).all()
    )


def test_third_octave_tone_on_band_edge_is_shared():
    # a tone exactly on the edge between the 40 and 31.5 mm bands: half its energy in each
    edge = 10**1.6 / 10**0.05
    n_order = 90
    c = n_order * edge
    res = spectra.third_octave(_tone_spectrum(4096, n_order, 20.0), 4096, c)
    i40 = int(np.flatnonzero(res.wavelength_mm == 40.0)[0])
    i31 = int(np.flatnonzero(res.wavelength_mm == 31.5)[0])
    half = expected_level(20.0) - 10 * np.log10(2)
    assert res.level_db[i40] == pytest.approx(half, abs=0.01)
    assert res.level_db[i31] == pytest.approx(half, abs=0.01)


def test_third_octave_energy_is_conserved():
    rng = np.random.default_rng(5)
    n, c = 2880, 2880.0
    _, _, spec = profiles.remove_closure(rng.normal(0, 3, n))
    res = spectra.third_octave(spec, n, c)
    ms = spectra.mean_squares(spec, n)
    k = np.arange(ms.shape[0]) / c
    lo = 1 / (res.centre_mm[0] * 10**0.05)
    hi = 10**0.05 / res.centre_mm[-1]
    inside = (k > lo + 0.5 / c) & (k < hi - 0.5 / c)
    assert res.mean_square_um2.sum() >= ms[inside].sum()
    assert res.mean_square_um2.sum() <= ms[1:].sum() + 1e-12
    # default range: up to the 630 mm band for a 2.88 m circle, down to 2.5 mm at 1 mm spacing
    assert res.wavelength_mm[0] == 630.0 and res.wavelength_mm[-1] == 2.5


def test_curvature_processing_bridges_a_notch_by_the_chord_depth():
    dx, rho = 0.5, 460.0
    r = np.zeros(400)
    r[101:120] = -1000.0  # notch between the samples 100 and 120 (w = 10 mm)
    out = profiles.curvature_process(r, dx, rho)
    w = 20 * dx
    sag_um = 1000 * (rho - np.sqrt(rho**2 - (w / 2) ** 2))  # 27.2 µm
    assert out[110] == pytest.approx(-sag_um, rel=1e-9)
    assert (out >= r - 1e-9).all()
    smooth = 20 * np.cos(2 * np.pi * np.arange(400) / 400)  # curvature ≪ 1/ρ
    assert np.allclose(profiles.curvature_process(smooth, dx, rho), smooth, atol=1e-9)


def test_spike_removal():
    x = np.arange(2880, dtype=float)
    smooth = 30 * np.cos(2 * np.pi * 5 * x / 2880)
    out, n = profiles.remove_spikes(smooth)
    assert n == 0 and np.array_equal(out, smooth)
    spiky = smooth.copy()
    spiky[1000] += 150.0
    out, n = profiles.remove_spikes(spiky, threshold_um=20.0, window=5)
    # the local median is off by at most one sample step of the slope (0.33 µm here)
    assert n == 1 and abs(out[1000] - smooth[1000]) < 0.5
    res = analyze_profile(make_profile(x, spiky), spikes=True)
    assert res.orders.amplitude_um[4] == pytest.approx(30.0, abs=0.01)
    assert res.processing["spike_removal"] == {"threshold_um": 20.0, "window_samples": 5}


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=400, max_value=3000),
    drift=st.floats(min_value=-100, max_value=100),
    amps=st.lists(st.floats(min_value=0.5, max_value=60), min_size=3, max_size=3),
    orders=st.lists(st.integers(min_value=1, max_value=40), min_size=3, max_size=3, unique=True),
    phases=st.lists(st.floats(min_value=-3.1, max_value=3.1), min_size=3, max_size=3),
)
def test_property_levels_with_drift_any_n(n, drift, amps, orders, phases):
    """Any N (odd or even), any closure drift: input levels within 0.01 dB, Parseval 1e-9."""
    harm = {o: (a, ph) for o, a, ph in zip(orders, amps, phases, strict=True)}
    x = np.arange(n, dtype=float)
    r = harmonic_sum(x, float(n), harm) + drift * x / n
    res = analyze_profile(make_profile(x, r), max_order=min(40, n // 4))
    for o, (a, _) in harm.items():
        assert res.orders.level_db[o - 1] == pytest.approx(expected_level(a), abs=0.01)
    ms = res.tracks[0].mean_squares_um2
    assert ms[1:].sum() == pytest.approx(np.var(res.tracks[0].profile_um), rel=1e-9)
    assert res.tracks[0].closure_drift_um == pytest.approx(drift, abs=1e-6)
