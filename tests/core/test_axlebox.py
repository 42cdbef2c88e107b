"""Axle-box analytics against analytic results and scipy.signal (tolerances stated inline)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal, stats

from wheelpoly_core import axlebox
from wheelpoly_core.axlebox import (
    STANDARD_GRAVITY,
    AxleboxRecording,
    analyze_recording,
    averaged_spectrum,
    moving_rms,
    order_track,
)
from wheelpoly_core.errors import InvalidParameter, InvalidRecording

FS = 5000.0
R = 0.43


def f_rot(v_kmh: float, radius_m: float = R) -> float:
    return v_kmh / 3.6 / (2 * math.pi * radius_m)


def naive_moving_rms(x, n_win, hop):
    """The obvious loop (reference for the cumulative-sum implementation)."""
    x = np.asarray(x, dtype=np.float64)
    mean = math.fsum(x) / x.size
    out = []
    for s in range(0, x.size - n_win + 1, hop):
        w = x[s : s + n_win] - mean
        out.append(math.sqrt(math.fsum(w * w) / n_win))
    return np.array(out)


# ------------------------------------------------------------------------------ moving RMS


def test_moving_rms_equals_naive_loop_even_with_a_large_offset():
    rng = np.random.default_rng(1)
    # 1e4 m/s² offset (an undetrended DC channel) on a 1e-3 m/s² signal: a cumulative sum of
    # raw squares would lose every digit; after removing the mean it agrees to 1e-9.
    x = 1.0e4 + 1.0e-3 * rng.standard_normal(20_000)
    got = moving_rms(x, 1000.0, window_s=0.5, hop_s=0.01)
    ref = naive_moving_rms(x, 500, 10)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_moving_rms_default_hop_and_window_count():
    x = np.random.default_rng(2).standard_normal(50_000)
    got = moving_rms(x, 5000.0, window_s=2.0)  # N = 10 000, hop N/20 = 500
    assert got.size == (50_000 - 10_000) // 500 + 1
    np.testing.assert_allclose(got, naive_moving_rms(x, 10_000, 500), rtol=1e-10)


@pytest.mark.parametrize("freq", [617.0, 123.4567])
def test_moving_rms_of_a_sine_is_amplitude_over_root_two(freq):
    a = 7.5
    t = np.arange(int(10 * FS)) / FS
    rms = moving_rms(a * np.sin(2 * np.pi * freq * t), FS, window_s=2.0)
    # a window of T_w holds f·T_w periods; the fractional period changes the mean square by
    # at most A²/(4πfT_w), i.e. the RMS by at most 1/(4πfT_w) relative (3e-4 at 123 Hz)
    bound = 1.0 / (4 * math.pi * freq * 2.0) + 1e-9
    np.testing.assert_allclose(rms, a / math.sqrt(2), rtol=bound)


def test_moving_rms_of_gaussian_noise_follows_the_chi_distribution():
    sigma = 3.0
    n_win = 16
    w = 125_000
    x = sigma * np.random.default_rng(3).standard_normal(n_win * w)
    # non-overlapping windows are independent: N·rms²/σ² ~ χ²_N
    rms = moving_rms(x, 1000.0, window_s=n_win / 1000.0, hop_s=n_win / 1000.0)
    assert rms.size == w
    summary = axlebox.summarize_rms(rms, window_s=0.016, hop_s=0.016)
    # mean of a χ_N variable: σ·√(2/N)·Γ((N+1)/2)/Γ(N/2) (0.984 σ for N = 16)
    mean_exact = (
        sigma
        * math.sqrt(2 / n_win)
        * math.exp(math.lgamma((n_win + 1) / 2) - math.lgamma(n_win / 2))
    )
    # standard error of the mean of w values: σ_rms/√w ≈ 0.18σ/354 ≈ 5e-4 relative ⇒ 0.5 %
    # (10 standard errors) is a loose but discriminating bound (the mean differs from σ by
    # 1.6 %, so a plain "mean RMS = σ" would fail it)
    assert summary.mean == pytest.approx(mean_exact, rel=5e-3)
    q = stats.chi2.ppf(0.9985, n_win)
    p_exact = sigma * math.sqrt(q / n_win)
    # the empirical 99.85 % quantile has standard error √(p(1−p)/w)/f(q) in χ² units;
    # convert to RMS units and accept 4 standard errors (≈ 1.1 % here)
    se_chi2 = math.sqrt(0.9985 * 0.0015 / w) / stats.chi2.pdf(q, n_win)
    se_rms = sigma * 0.5 / math.sqrt(q * n_win) * se_chi2
    assert 4 * se_rms / p_exact < 0.015  # the test can tell χ from a normal approximation
    assert summary.p99_85 == pytest.approx(p_exact, abs=4 * se_rms)
    assert summary.max >= summary.p99_85 > summary.mean
    assert summary.n_windows == w


def test_two_second_rms_of_noise_is_sigma():
    sigma = 20.0
    x = sigma * np.random.default_rng(4).standard_normal(int(60 * FS))
    rec = AxleboxRecording(x, FS, unit="m/s2")
    res = analyze_recording(rec, radius_m=R)
    # N = 10 000 samples: E[rms] = σ(1 − 1/(4N)) and sd σ/√(2N) = 0.7 % per window
    assert res.moving_rms.mean == pytest.approx(sigma, rel=3e-3)
    assert res.moving_rms.window_s == 2.0
    assert res.moving_rms.hop_s == pytest.approx(0.1)


# ------------------------------------------------------------------------------ spectra


def test_averaged_spectrum_is_scipy_welch_and_obeys_parseval():
    sigma = 2.0
    x = sigma * np.random.default_rng(5).standard_normal(int(60 * FS))
    f, psd, _ = averaged_spectrum(x, FS, window_s=2.0, overlap=0.5)
    f_ref, p_ref = signal.welch(x, FS, window="hann", nperseg=10_000, noverlap=5_000)
    np.testing.assert_allclose(f, f_ref)
    np.testing.assert_allclose(psd, p_ref, rtol=1e-12)
    # Parseval: ∫PSD df = variance; for a 300 000-sample realisation the Hann-weighted
    # estimate differs from np.var by ~0.3 % (1 sd) — allow 1.5 %
    assert np.sum(psd) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=0.015)


def test_psd_of_a_sine_integrates_to_half_amplitude_squared():
    a, freq = 3.0, 217.3  # off a bin centre (0.5 Hz bins)
    t = np.arange(int(20 * FS)) / FS
    f, psd, amp = averaged_spectrum(a * np.sin(2 * np.pi * freq * t), FS, window_s=2.0)
    # the Hann window's spectral leakage sums to exactly its energy: ∫PSD = A²/2 (1e-3 for
    # the fractional period at the record ends)
    assert np.sum(psd) * (f[1] - f[0]) == pytest.approx(a * a / 2, rel=1e-3)
    # the amplitude spectrum at the peak bin reads A within the Hann scalloping loss (≤ 1.42 dB)
    assert 10 ** (-1.43 / 20) * a <= amp.max() <= a * 1.001


def test_analysis_psd_equals_welch_and_peak_is_at_the_right_frequency_and_order():
    v = 300.0
    fr = f_rot(v)
    t = np.arange(int(40 * FS)) / FS
    rng = np.random.default_rng(6)
    x_g = 6.0 * np.sin(2 * np.pi * 20 * fr * t) + 2.0 * np.sin(2 * np.pi * 40 * fr * t)
    x_g = x_g + rng.normal(0, 1.0, t.size)
    rec = AxleboxRecording(x_g * STANDARD_GRAVITY, FS, speed_kmh=v, unit="g")
    res = analyze_recording(rec, radius_m=R)
    _, p_ref = signal.welch(x_g, FS, window="hann", nperseg=10_000, noverlap=5_000)
    np.testing.assert_allclose(res.psd, p_ref, rtol=1e-9)
    d = res.to_dict()
    assert d["unit"] == "g"
    assert d["spectrum"]["constant_speed"] is True
    top, second = d["peaks"][0], d["peaks"][1]
    # parabolic interpolation on 0.5 Hz bins: within 0.05 Hz; order n = f/f_rot within 0.01
    assert top["frequency_hz"] == pytest.approx(20 * fr, abs=0.05)
    assert top["order"] == pytest.approx(20.0, abs=0.01)
    assert second["order"] == pytest.approx(40.0, abs=0.01)
    # scalloping-corrected level: within 2 % of the amplitude (noise adds ≲ 0.3 %)
    assert top["level"] == pytest.approx(6.0, rel=0.02)
    assert second["level"] == pytest.approx(2.0, rel=0.02)
    # the order-tracked spectrum agrees at integer orders (resampling loss ≤ 1 % at order 20)
    os_ = {o["order"]: o["level"] for o in d["order_spectrum"]}
    assert os_[20] == pytest.approx(6.0, rel=0.015)
    assert d["order_peaks"][0]["order"] == pytest.approx(20.0, abs=0.01)
    assert d["warnings"] == []


def ramp_signal(v0=200.0, v1=300.0, duration_s=20.0, order=20, amplitude=5.0, radius=R):
    t = np.arange(int(duration_s * FS)) / FS
    acc = (v1 - v0) / 3.6 / duration_s
    s = v0 / 3.6 * t + 0.5 * acc * t * t  # exact distance of a linear ramp
    theta = s / (2 * math.pi * radius)  # revolutions
    v = v0 + (v1 - v0) * t / duration_s
    rng = np.random.default_rng(8)
    x = amplitude * np.sin(2 * np.pi * order * theta) + rng.normal(0, 0.5, t.size)
    return x, v, theta


def test_order_tracking_recovers_the_order_of_a_speed_ramp_where_a_plain_fft_smears():
    x, v, _ = ramp_signal()
    rec = AxleboxRecording(x, FS, speed_kmh=v, unit="m/s2")
    res = analyze_recording(rec, radius_m=R)
    d = res.to_dict()
    # order tracking: peak at order 20 within ±0.1 (resolution 1/16 order, interpolated)
    top = d["order_peaks"][0]
    assert top["order"] == pytest.approx(20.0, abs=0.1)
    assert top["level"] == pytest.approx(5.0, rel=0.03)
    # the plain averaged FFT spreads the line over 411–617 Hz: no bin reaches even a third
    # of the amplitude, and no window is at constant speed so no order is claimed
    assert res.amplitude.max() < 5.0 / 3
    assert d["spectrum"]["constant_speed"] is False
    assert all(p["order"] is None for p in d["peaks"])
    # the central 90 % of the line's power spans ≥ 150 Hz (≈ 5 orders at the mean speed),
    # so even the mean speed cannot place it within ±0.1 order
    f, p = res.frequency_hz, res.psd * ((res.frequency_hz > 350) & (res.frequency_hz < 700))
    c = np.cumsum(p) / np.sum(p)
    f05, f95 = f[np.searchsorted(c, 0.05)], f[np.searchsorted(c, 0.95)]
    assert f95 - f05 > 150.0
    assert (f95 - f05) / f_rot(250.0) > 4.0


def test_order_track_direct_call_axis_and_resolution():
    x, v, _ = ramp_signal(order=17, amplitude=2.0)
    os_ = order_track(x, FS, v, R, block_revs=10)
    assert os_.order[1] - os_.order[0] == pytest.approx(0.1)
    assert os_.at_orders([17])[0] == pytest.approx(2.0, rel=0.03)
    # Parseval in the order domain: ∫PSD d(order) = variance of the resampled signal ≈ A²/2 + σ²
    total = np.sum(os_.psd) * (os_.order[1] - os_.order[0])
    assert total == pytest.approx(2.0**2 / 2 + 0.5**2, rel=0.05)


def test_resample_at_is_nearly_exact_for_a_sine_at_eight_samples_per_cycle():
    n = 40_000
    x = np.sin(2 * np.pi * 0.125 * np.arange(n))
    u = np.random.default_rng(9).uniform(1, n - 2, 50_000)
    y = axlebox.resample_at(x, u)
    ref = np.sin(2 * np.pi * 0.125 * u)
    lin = np.interp(u, np.arange(n), x)
    # coherent gain: linear 0.950 (sinc²(1/8)), corrected ≥ 0.995
    assert 2 * np.mean(lin * ref) == pytest.approx(np.sinc(0.125) ** 2, abs=0.005)
    assert 2 * np.mean(y * ref) > 0.995


def test_constant_speed_stretch_selects_the_steady_part():
    t = np.arange(int(30 * FS)) / FS
    v = np.where(t < 15, 200.0, 200.0 + 100.0 * (t - 15) / 15)
    s = np.cumsum(v / 3.6) / FS
    x = 4.0 * np.sin(2 * np.pi * 20 * s / (2 * math.pi * R))
    rec = AxleboxRecording(x, FS, speed_kmh=v, unit="m/s2")
    d = analyze_recording(rec, radius_m=R).to_dict()
    sp = d["spectrum"]
    assert sp["constant_speed"] is True
    assert sp["speed_kmh"] == pytest.approx(200.0, rel=0.01)
    # the steady 15 s hold 14 two-second windows at 50 % overlap (the first ramp windows
    # change by < 2 % too, so the stretch may run a little into the ramp)
    assert sp["stretch_start_s"] == 0.0
    assert 14 <= sp["n_averages"] < 20
    assert d["peaks"][0]["order"] == pytest.approx(20.0, abs=0.05)
    assert any("longest constant-speed stretch" in w for w in d["warnings"])


def test_no_speed_gives_frequencies_without_orders_or_refuses_when_asked():
    t = np.arange(int(10 * FS)) / FS
    rec = AxleboxRecording(np.sin(2 * np.pi * 300 * t), FS)
    d = analyze_recording(rec, radius_m=R).to_dict()
    assert d["order_spectrum"] is None
    assert d["peaks"][0]["frequency_hz"] == pytest.approx(300.0, abs=0.05)
    assert d["peaks"][0]["order"] is None
    assert any("no speed" in w for w in d["warnings"])
    with pytest.raises(InvalidRecording) as exc:
        analyze_recording(rec, radius_m=R, require_orders=True)
    assert exc.value.field == "speed_kmh"


def test_unit_conversion_of_the_report():
    t = np.arange(int(10 * FS)) / FS
    rec = AxleboxRecording(STANDARD_GRAVITY * np.sin(2 * np.pi * 300 * t), FS, unit="g")
    assert analyze_recording(rec, radius_m=R).moving_rms.mean == pytest.approx(
        1 / math.sqrt(2), rel=1e-6
    )
    res = analyze_recording(rec, radius_m=R, unit="m/s2")
    assert res.unit == "m/s2"
    assert res.moving_rms.mean == pytest.approx(STANDARD_GRAVITY / math.sqrt(2), rel=1e-6)


def test_clipping_is_flagged_and_a_clean_signal_is_not():
    t = np.arange(int(10 * FS)) / FS
    x = 5.0 * np.sin(2 * np.pi * 50 * t)
    clipped = np.clip(x, -4.0, 4.0)
    res = analyze_recording(AxleboxRecording(clipped, FS, speed_kmh=250.0), radius_m=R)
    # |sin| ≥ 0.8 for 1 − (2/π)·asin 0.8 = 41 % of the time; every such sample is a flat top
    assert res.clipped_samples == np.count_nonzero(np.abs(x) >= 4.0)
    assert res.clipped_samples / x.size == pytest.approx(1 - 2 / np.pi * np.arcsin(0.8), abs=0.02)
    assert any("clipping" in w for w in res.warnings)
    clean = np.random.default_rng(10).standard_normal(x.size)
    res = analyze_recording(AxleboxRecording(clean, FS, speed_kmh=250.0), radius_m=R)
    assert res.clipped_samples == 0
    assert not any("clipping" in w for w in res.warnings)
    # a declared sensor range catches a flat top below the largest sample too
    n, level = axlebox.detect_clipping(np.array([0, 1, 3, 3, 3, 1, 0, 5.0]), full_scale=3.0)
    assert (n, level) == (3, 3.0)


def test_gaps_split_the_record_and_windows_never_span_them():
    fs = 1000.0
    t = np.concatenate([np.arange(5000), np.arange(7000, 13000)]) / fs
    x = np.sin(2 * np.pi * 40 * t)
    rec = AxleboxRecording(x, fs, time_s=t, speed_kmh=120.0)
    assert rec.segments() == [(0, 5000), (5000, 11000)]
    res = analyze_recording(rec, radius_m=R, window_s=1.0)
    # hop 50 samples: (5000−1000)/50+1 + (6000−1000)/50+1 windows
    assert res.moving_rms.n_windows == 81 + 101
    np.testing.assert_allclose(res.moving_rms.max, 1 / math.sqrt(2), rtol=1e-3)
    assert any("gap" in w for w in res.warnings)


@pytest.mark.parametrize("given_over_true", [0.98, 1.0, 1.03])
def test_circumference_estimate_from_the_synchronous_average(given_over_true):
    true_r = 0.44
    v = 250.0
    t = np.arange(int(20 * FS)) / FS
    theta = v / 3.6 * t / (2 * math.pi * true_r)
    rng = np.random.default_rng(11)
    # a strong order 20 with its 2nd harmonic and a weak eccentricity (order 1): a plain
    # power criterion cannot tell C from 19/20·C (orders 20, 40 → 19, 38); the weak line can
    x = (
        0.3 * np.sin(2 * np.pi * theta + 0.3)
        + 8.0 * np.sin(2 * np.pi * 20 * theta)
        + 2.0 * np.sin(2 * np.pi * 40 * theta)
        + rng.normal(0, 3.0, t.size)
    )
    given_r = true_r * given_over_true
    c = axlebox.estimate_circumference(x, FS, v, given_r)
    # 20 s at 250 km/h ≈ 500 revolutions: grid step 1/(2·500·40) = 2.5e-5; accept 5e-5
    assert c == pytest.approx(2 * math.pi * true_r, rel=5e-5)
    if given_over_true != 1.0:
        rec = AxleboxRecording(x, FS, speed_kmh=v)
        res = analyze_recording(rec, radius_m=given_r, estimate_circumference_from_signal=True)
        assert res.circumference_m == pytest.approx(2 * math.pi * true_r, rel=5e-5)
        # with the estimated circumference the orders land on integers again …
        assert res.order_peaks[0].order == pytest.approx(20.0, abs=0.01)
        assert res.peaks[0].order == pytest.approx(20.0, abs=0.01)
        # … and without it they are off by the radius error
        plain = analyze_recording(rec, radius_m=given_r)
        assert plain.order_peaks[0].order == pytest.approx(20 * given_over_true, abs=0.02)


def test_circumference_estimate_refuses_standstill_and_short_records():
    x = np.random.default_rng(16).standard_normal(int(2 * FS))
    with pytest.raises(InvalidRecording):
        axlebox.estimate_circumference(x, FS, 0.0, R)
    with pytest.raises(InvalidRecording, match="fewer than 8"):
        axlebox.estimate_circumference(x[:2000], FS, 50.0, R)


# ------------------------------------------------------------------------------ bad input


def test_recording_validation():
    with pytest.raises(InvalidRecording, match="non-finite") as exc:
        AxleboxRecording(np.array([0.0, np.nan, 1.0]), FS)
    assert exc.value.field == "acceleration"
    with pytest.raises(InvalidRecording) as exc:
        AxleboxRecording(np.zeros(100), 20.0)
    assert exc.value.field == "sample_rate_hz"
    with pytest.raises(InvalidRecording) as exc:
        AxleboxRecording(np.zeros(100), FS, speed_kmh=np.zeros(99))
    assert exc.value.field == "speed_kmh"
    with pytest.raises(InvalidParameter) as exc:
        AxleboxRecording(np.zeros(100), FS, unit="furlong/fortnight²")
    assert exc.value.field == "unit"


def test_too_short_record_and_bad_parameters():
    rec = AxleboxRecording(np.zeros(int(1.5 * FS)), FS, speed_kmh=200.0)
    with pytest.raises(InvalidRecording, match="shorter than one 2 s window"):
        analyze_recording(rec, radius_m=R)
    with pytest.raises(InvalidParameter) as exc:
        analyze_recording(rec, radius_m=43.0)
    assert exc.value.field == "radius_m"
    with pytest.raises(InvalidParameter) as exc:
        analyze_recording(rec, radius_m=R, window_s=-1)
    assert exc.value.field == "window_s"
    with pytest.raises(InvalidParameter) as exc:
        analyze_recording(rec, radius_m=R, window_s=1.0, overlap=1.0)
    assert exc.value.field == "overlap"
    for name in ("n_peaks", "max_order", "block_revs"):
        with pytest.raises(InvalidParameter) as exc:
            analyze_recording(rec, radius_m=R, window_s=1.0, **{name: 0})
        assert exc.value.field == name
    with pytest.raises(InvalidParameter) as exc:
        analyze_recording(rec, radius_m=R, window_s=1.0, speed_tolerance=0.0)
    assert exc.value.field == "speed_tolerance"


def test_to_dict_is_plain_json():
    import json

    x, v, _ = ramp_signal(duration_s=6.0)
    d = analyze_recording(AxleboxRecording(x, FS, speed_kmh=v), radius_m=R).to_dict()
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text) == d
    for key in ("moving_rms", "unit", "peaks", "order_spectrum", "warnings"):
        assert key in d
    assert set(d["moving_rms"]) >= {"window_s", "hop_s", "mean", "max", "p99_85", "n_windows"}


@pytest.mark.parametrize(("nperseg", "noverlap"), [(1000, 500), (777, 100), (256, 0)])
def test_window_psds_average_to_scipy_welch(nperseg, noverlap):
    # a large offset and a trend: the frequency-domain detrend must match welch's
    rng = np.random.default_rng(12)
    x = 50.0 + 1e-3 * np.arange(20_000) + rng.standard_normal(20_000)
    f, p = axlebox.window_psds(x, 1000.0, nperseg, noverlap)
    f_ref, p_ref = signal.welch(
        x, 1000.0, window="hann", nperseg=nperseg, noverlap=noverlap, detrend="constant"
    )
    np.testing.assert_allclose(f, f_ref)
    # equal to rounding: 1e-9 relative, 1e-12 of the largest value absolute (bins near DC)
    np.testing.assert_allclose(p.mean(axis=0), p_ref, rtol=1e-9, atol=1e-12 * p_ref.max())
    assert p.shape[0] == 1 + (x.size - nperseg) // (nperseg - noverlap)


def test_order_track_equals_welch_on_the_angle_resampled_signal_at_constant_speed():
    # at constant speed θ is linear in t, so the resampling can be written out directly
    v, fs = 180.0, 2000.0
    x = np.random.default_rng(13).standard_normal(int(30 * fs))
    os_ = order_track(x, fs, v, R, block_revs=8)
    m = os_.samples_per_rev
    samples_per_rev_time = fs / f_rot(v)
    u = np.arange(int((x.size - 1) / samples_per_rev_time * m) + 1) * samples_per_rev_time / m
    u = u[u <= x.size - 1]
    y = axlebox.resample_at(x, u)
    order, p_ref = signal.welch(y, m, window="hann", nperseg=8 * m, noverlap=4 * m)
    np.testing.assert_allclose(os_.order, order)
    np.testing.assert_allclose(os_.psd, p_ref, rtol=1e-6, atol=1e-9 * p_ref.max())


def test_ramp_read_from_csv_with_a_slow_speed_channel_tracks_the_order():
    from wheelpoly_core.formats import read_axlebox

    x, v, _ = ramp_signal(duration_s=12.0, order=18, amplitude=3.0)
    t = np.arange(x.size) / FS
    # the speed channel at 10 Hz (every 500th row), as a train's odometry would give it
    lines = ["# sample_rate_hz: 5000", "time_s,accel_m_s2,speed_kmh"]
    lines += [
        f"{t[i]:.6f},{x[i]:.9g},{v[i]:.4f}" if i % 500 == 0 else f"{t[i]:.6f},{x[i]:.9g},"
        for i in range(x.size)
    ]
    rec = read_axlebox(("\n".join(lines) + "\n").encode())
    # the interpolated channel reproduces the linear ramp up to the last given value
    last = (x.size - 1) // 500 * 500
    np.testing.assert_allclose(rec.speed_kmh[: last + 1], v[: last + 1], atol=1e-4)
    d = analyze_recording(rec, radius_m=R).to_dict()
    assert d["order_peaks"][0]["order"] == pytest.approx(18.0, abs=0.1)
    assert d["order_peaks"][0]["level"] == pytest.approx(3.0, rel=0.05)


def test_order_tracking_skips_standstill():
    # 3 s standing (speed 0, sensor noise only), then 10 s at 150 km/h with order 12
    t = np.arange(int(13 * FS)) / FS
    v = np.where(t < 3, 0.0, 150.0)
    s = np.cumsum(v / 3.6) / FS
    rng = np.random.default_rng(14)
    x = np.where(t < 3, 0.0, 2.0 * np.sin(2 * np.pi * 12 * s / (2 * math.pi * R)))
    x = x + rng.normal(0, 0.2, t.size)
    res = analyze_recording(AxleboxRecording(x, FS, speed_kmh=v), radius_m=R)
    assert res.order_spectrum is not None
    assert res.order_peaks[0].order == pytest.approx(12.0, abs=0.02)
    assert res.order_peaks[0].level == pytest.approx(2.0, rel=0.03)
    # the steady stretch is the part at 150 km/h (standstill windows have no mean speed > 0)
    assert res.spectrum_info["speed_kmh"] == pytest.approx(150.0, rel=1e-6)
    assert res.peaks[0].order == pytest.approx(12.0, abs=0.02)


@pytest.mark.parametrize("seed", range(5))
def test_moving_rms_random_shapes_against_naive(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(50, 3000))
    n_win = int(rng.integers(2, n + 1))
    hop = int(rng.integers(1, n_win + 5))
    x = rng.normal(rng.uniform(-100, 100), rng.uniform(0.01, 10), n)
    got = moving_rms(x, 1000.0, window_s=n_win / 1000.0, hop_s=hop / 1000.0)
    np.testing.assert_allclose(got, naive_moving_rms(x, n_win, hop), rtol=1e-9)
    assert moving_rms(x[: n_win - 1], 1000.0, window_s=n_win / 1000.0).size == 0


def test_moving_rms_hop_of_one_sample_and_bad_hop():
    x = np.random.default_rng(15).standard_normal(500)
    got = moving_rms(x, 1000.0, window_s=0.05, hop_s=0.001)
    np.testing.assert_allclose(got, naive_moving_rms(x, 50, 1), rtol=1e-9)
    with pytest.raises(InvalidParameter) as exc:
        moving_rms(x, 1000.0, window_s=0.05, hop_s=0.0)
    assert exc.value.field == "hop_s"


def test_compiled_angle_resampling_equals_the_numpy_formulation():
    x, v, _ = ramp_signal(duration_s=3.0)
    theta = axlebox.wheel_angle_revs(v, FS, 2 * math.pi * R)
    m = 200
    n_out = int(theta[-1] * m) + 1
    got = axlebox.angle_resample(x, theta, m, n_out)
    u = np.interp(np.arange(n_out) / m, theta, np.arange(x.size, dtype=float))
    ref = axlebox.resample_at(x, u)
    # the sample index u ≈ 10⁴ is formed in a different order than numpy.interp's: ε·u ≈ 2e-12
    # samples, times a slope of ≲ 5 per sample ⇒ ≲ 1e-11 absolute
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10)
    with pytest.raises(InvalidParameter):
        axlebox.angle_resample(x, theta, m, n_out + 10)
    with pytest.raises(InvalidParameter):
        axlebox.angle_resample(x, theta[::-1].copy(), m, 10)


def test_chunked_psd_sum_equals_all_windows_at_once():
    x = 3.0 + np.random.default_rng(17).standard_normal(10_000)
    f, p = axlebox.window_psds(x, 1000.0, 400, 200)
    f2, total, n = axlebox._psd_sum(x, 1000.0, 400, 200, chunk=7)
    np.testing.assert_array_equal(f, f2)
    assert n == p.shape[0] == 49
    np.testing.assert_allclose(total, p.sum(axis=0), rtol=1e-10, atol=1e-13 * total.max())


def test_standstill_recording_says_so():
    rec = AxleboxRecording(np.random.default_rng(18).standard_normal(20_000), FS, speed_kmh=0.0)
    d = analyze_recording(rec, radius_m=R).to_dict()
    assert d["order_spectrum"] is None
    assert all(p["order"] is None for p in d["peaks"])
    assert any("standstill" in w for w in d["warnings"])
    with pytest.raises(InvalidRecording) as exc:
        analyze_recording(rec, radius_m=R, require_orders=True)
    assert exc.value.field == "speed_kmh"


def test_band_level_keeps_an_order_that_a_wrong_radius_moves_off_its_bin():
    x, v, _ = ramp_signal(order=20, amplitude=5.0, radius=R * 1.01)  # wheel 1 % larger
    d = analyze_recording(AxleboxRecording(x, FS, speed_kmh=v), radius_m=R).to_dict()
    o20 = next(o for o in d["order_spectrum"] if o["order"] == 20)
    # the line sits at 20/1.01 = 19.80 (3 bins of 1/16 off 20): the exact bin misses it …
    assert d["order_peaks"][0]["order"] == pytest.approx(20 / 1.01, abs=0.02)
    assert o20["bin_level"] < 0.1 * 5.0
    # … the band [19.5, 20.5] holds its whole power: A within 3 % (noise adds < 0.5 %)
    assert o20["level"] == pytest.approx(5.0, rel=0.03)
    # and with the right radius band and bin agree
    d = analyze_recording(AxleboxRecording(x, FS, speed_kmh=v), radius_m=R * 1.01).to_dict()
    o20 = next(o for o in d["order_spectrum"] if o["order"] == 20)
    assert o20["level"] == pytest.approx(o20["bin_level"], rel=0.02)
    assert o20["level"] == pytest.approx(5.0, rel=0.03)
