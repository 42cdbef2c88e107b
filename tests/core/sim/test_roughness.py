"""Wheel roughness and rail irregularity inputs."""

from __future__ import annotations

import numpy as np
import pytest

from wheelpoly_core.errors import InvalidParameter, InvalidProfile
from wheelpoly_core.sim import (
    from_profile,
    from_samples,
    harmonic,
    haversine_flat,
    wheel_roughness,
)


def test_haversine_depth_is_l2_over_16r():
    # D = L²/(16R): 50 mm on R = 0.43 m -> 0.3634 mm (rel 1e-6 on a 36 000-point grid)
    r = haversine_flat(0.05, 0.43, n_points=36000)
    assert -r.min() == pytest.approx(0.05**2 / (16 * 0.43), rel=1e-6)
    arc = np.count_nonzero(r) * 2 * np.pi * 0.43 / 36000
    assert arc == pytest.approx(0.05, abs=2 * 2 * np.pi * 0.43 / 36000)


def test_harmonic_and_resampling():
    r = harmonic(3, 1e-5)
    assert r.max() == pytest.approx(1e-5) and r[0] == pytest.approx(1e-5)
    # periodic linear resampling of a 720-point cosine: error bound (N·Δθ)²/8 = 8.6e-5 relative
    ang = 2 * np.pi * np.arange(720) / 720
    back = from_samples(10 * np.cos(3 * ang), unit="um")
    np.testing.assert_allclose(back, harmonic(3, 1e-5), atol=9e-5 * 1e-5)


def test_from_profile_uses_position_along_circumference():
    class P:  # the attributes of wheelpoly_core.profiles.RoughnessProfile used here
        position_mm = np.arange(0, 2700, 1.0)
        radius_deviation_um = 20 * np.sin(2 * np.pi * 5 * np.arange(0, 2700, 1.0) / 2700)
        circumference_mm = 2700.0
        spacing_mm = 1.0

    r = from_profile(P())
    th = 2 * np.pi * np.arange(r.size) / r.size
    np.testing.assert_allclose(r, 20e-6 * np.sin(5 * th), atol=1e-9)


def test_wheel_mapping_and_errors():
    w = wheel_roughness({"1L": harmonic(2, 1e-6), "2r": harmonic(4, 1e-6)})
    assert np.ptp(w.radius_deviation[0]) > 0 and np.ptp(w.radius_deviation[3]) > 0
    assert np.all(w.radius_deviation[[1, 2, 4, 5, 6, 7]] == 0)
    with pytest.raises(InvalidParameter, match="5L"):
        wheel_roughness({"5L": harmonic(2, 1e-6)})
    with pytest.raises(InvalidParameter, match="order"):
        harmonic(0, 1e-6)
    with pytest.raises(InvalidProfile, match="radius_deviation"):
        from_samples([1.0, np.nan, 2.0, 3.0])


def test_from_analysed_profile():
    # A synthetic 2 700-point profile (orders 5 and 12) through the profile analysis: the
    # analysed profile and its order-band reconstruction reproduce it (abs 0.2 µm).
    # Plain imports: the profile analysis is part of the package, a broken import must fail.
    from wheelpoly_core import analysis, profiles

    n = 2700
    x = np.arange(n) * 1.0
    th = 2 * np.pi * x / n
    dev = 20 * np.cos(5 * th + 0.3) + 5 * np.cos(12 * th - 1.0)
    prof = profiles.RoughnessProfile(
        position_mm=x, radius_deviation_um=dev, spacing_mm=1.0, metadata={}
    )
    res = analysis.analyze_profile(prof, radius_m=n / (2000 * np.pi))
    grid = 2 * np.pi * np.arange(3600) / 3600
    expect = 1e-6 * (20 * np.cos(5 * grid + 0.3) + 5 * np.cos(12 * grid - 1.0))
    np.testing.assert_allclose(from_profile(res), expect, atol=0.2e-6)
    np.testing.assert_allclose(from_profile(res, orders=(2, 40)), expect, atol=0.2e-6)
    np.testing.assert_allclose(
        from_profile(res, orders=[5]), expect - 5e-6 * np.cos(12 * grid - 1.0), atol=0.2e-6
    )
