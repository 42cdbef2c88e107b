"""Flat detection on polygonised wheels (orders 17–40, up to 60 µm).

A polygon is periodic (spectral lines), a flat is local (a spectral continuum): the baseline
holds orders 0–20 and the polygon's lines, so no polygon trough is reported as a flat and a
flat's depth is measured from the polygon under it.

References: the synthetic profiles are built from their parts (harmonics, the haversine flat
r(x) = −(D/2)(1 − cos 2πx/L), Gaussian noise), so the true position (start + L/2), depth D and
length L are known exactly.  Tolerances (the task's): position within one sample (1 mm),
depth within 10 %, length within 2 samples; no flat at all on profiles without one.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wheelpoly_core import defects
from wheelpoly_core.analysis import analyze_profile
from wheelpoly_core.profiles import make_profile

N = 2880
X = np.arange(N, dtype=float)
TH = 2 * np.pi * X / N
R_MM = 460.0


def polygon(harmonics: dict[int, tuple[float, float]]) -> np.ndarray:
    """Σ a·cos(nθ + φ) [µm] for {n: (a, φ)}."""
    return sum(a * np.cos(n * TH + ph) for n, (a, ph) in harmonics.items())


def flat(length: float, depth_mm: float, start: float) -> np.ndarray:
    """Haversine flat [µm] starting at *start* [mm], wrapped around the circle."""
    return defects.haversine_flat((X - start) % N, length, depth_mm, 0.0)


def noise(sigma: float, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, sigma, N)


def circular_distance(a: float, b: float) -> float:
    d = abs(a - b) % N
    return min(d, N - d)


def assert_flat(f, length: float, depth_mm: float, start: float) -> None:
    assert circular_distance(f.position_mm, start + length / 2) <= 1.0
    assert f.depth_mm == pytest.approx(depth_mm, rel=0.10)
    assert f.length_mm == pytest.approx(length, abs=2.0)


# --- no false flats on polygons --------------------------------------------------------------


@pytest.mark.parametrize("order", range(17, 41))
def test_no_false_flats_on_a_60um_polygon_of_any_order_17_to_40(order):
    """A 60 µm polygon (troughs 10 µm below the 50 µm threshold of the old order-20 baseline),
    its neighbours at 30 µm, 20 µm of eccentricity and 3 µm noise: no flat."""
    harmonics = {1: (20.0, 0.4), order: (60.0, 0.3 * order)}
    if order > 17:
        harmonics[order - 1] = (30.0, 1.0)
    if order < 40:
        harmonics[order + 1] = (30.0, -2.0)
    r = polygon(harmonics) + noise(3.0, order)
    assert analyze_profile(make_profile(X, r)).flats == []


def test_no_false_flats_on_a_broad_polygon_band():
    """Five adjacent orders 22–26 at 40 µm (troughs down to −200 µm where they align)."""
    r = polygon({1: (20.0, 0.0), **{n: (40.0, 0.7 * n) for n in range(22, 27)}}) + noise(3.0, 5)
    assert -r.min() > 100  # deeper than any flat threshold: only the line fit keeps it out
    assert analyze_profile(make_profile(X, r)).flats == []


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    n1=st.integers(17, 40),
    a1=st.floats(0.0, 60.0),
    n2=st.integers(17, 40),
    a2=st.floats(0.0, 60.0),
    phases=st.tuples(*[st.floats(-np.pi, np.pi)] * 3),
    sigma=st.floats(0.0, 4.0),
    seed=st.integers(0, 2**16),
)
def test_no_false_flats_property(n1, a1, n2, a2, phases, sigma, seed):
    """Any two polygon orders 17–40 up to 60 µm each, order 1 at 20 µm, noise ≤ 4 µm."""
    harmonics = {1: (20.0, phases[0]), n1: (a1, phases[1])}
    if n2 != n1:
        harmonics[n2] = (a2, phases[2])
    r = polygon(harmonics) + noise(sigma, seed)
    assert analyze_profile(make_profile(X, r)).flats == []


# --- flats on polygons -----------------------------------------------------------------------


@pytest.mark.parametrize("start", [300.0, 1000.0, 1712.5, 2500.0])
@pytest.mark.parametrize("phase", [0.0, 1.3, 2.9])
def test_40mm_015mm_flat_on_a_50um_order_24_polygon(start, phase):
    """The task's case: 40 mm long, 0.15 mm deep, on 50 µm at order 24 (+20 µm order 1, 2 µm
    noise).  The polygon trough under the flat adds up to 50 µm to the raw dip; the depth must
    be the flat's own."""
    r = polygon({1: (20.0, 0.5), 24: (50.0, phase)}) + flat(40.0, 0.15, start) + noise(2.0, 3)
    res = analyze_profile(make_profile(X, r), radius_m=R_MM / 1000)
    assert len(res.flats) == 1
    assert_flat(res.flats[0], 40.0, 0.15, start)


@pytest.mark.parametrize("order", [17, 21, 24, 30, 35, 40])
@pytest.mark.parametrize("length", [30.0, 50.0, 80.0])
def test_haversine_flats_on_polygons_of_orders_17_to_40(order, length):
    """Rounded flats of 30–80 mm (D = L²/16R: 0.12–0.87 mm) on a 55 µm polygon with a 25 µm
    neighbour order, 20 µm of order 1 and 3 µm noise."""
    depth = defects.haversine_depth_mm(length, R_MM)
    harmonics = {1: (20.0, 1.0), order: (55.0, 0.2), order + 1: (25.0, 2.0)}
    start = 400.0 + 37.0 * order
    r = polygon(harmonics) + flat(length, depth, start) + noise(3.0, order)
    res = analyze_profile(make_profile(X, r), radius_m=R_MM / 1000)
    assert len(res.flats) == 1
    assert_flat(res.flats[0], length, depth, start)


def test_two_flats_on_one_polygonised_wheel_are_both_found():
    """A 40 mm / 0.15 mm and a 70 mm rounded flat (0.67 mm) on a 50 µm order-24 polygon."""
    d70 = defects.haversine_depth_mm(70.0, R_MM)
    r = (
        polygon({1: (20.0, 0.5), 24: (50.0, 1.1), 25: (20.0, 0.0)})
        + flat(40.0, 0.15, 600.0)
        + flat(70.0, d70, 2100.0)
        + noise(2.0, 8)
    )
    res = analyze_profile(make_profile(X, r), radius_m=R_MM / 1000)
    assert len(res.flats) == 2
    deep, shallow = res.flats  # deepest first
    assert_flat(deep, 70.0, d70, 2100.0)
    assert_flat(shallow, 40.0, 0.15, 600.0)


def test_flat_output_keys_unchanged():
    r = polygon({24: (50.0, 0.0)}) + flat(40.0, 0.15, 1000.0)
    (f,) = analyze_profile(make_profile(X, r), radius_m=R_MM / 1000).to_dict()["flats"]
    assert {"position_mm", "depth_mm", "length_mm", "width_at_fraction_mm"} <= set(f)


# --- the line search itself ------------------------------------------------------------------


@pytest.mark.parametrize(("length", "depth_mm"), [(30.0, 0.1), (50.0, 0.5), (80.0, 1.0)])
def test_a_flat_alone_has_no_spectral_line(length, depth_mm):
    """The design assumption: a flat's spectrum is a continuum over orders 21–60 (its main
    lobe spans 2C/L ≥ 72 orders), so the line search takes none of its orders."""
    spec = np.fft.rfft(flat(length, depth_mm, 1234.0))
    assert defects.polygon_lines(spec, N).size == 0


def test_polygon_lines_finds_the_polygon_under_a_deep_flat():
    """Orders 24 (50 µm) and 33 (12 µm) under a 1 mm / 80 mm flat, whose continuum (≈ D·L/C
    = 28 µm per order) can hide them on the raw spectrum: the lines are searched again on the
    spectrum without the dips, so both end up in the baseline and the residual away from the
    flat is the noise alone (1 µm rms: |residual| < 5 µm), not the 50 µm polygon."""
    poly = polygon({24: (50.0, 0.3), 33: (12.0, 1.0)})
    assert defects.polygon_lines(np.fft.rfft(poly), N).tolist() == [24, 33]
    r = poly + flat(80.0, 1.0, 900.0) + noise(1.0, 2)
    (f,), resid = defects.detect_flats(r, 1.0)
    assert_flat(f, 80.0, 1.0, 900.0)
    away = np.abs(X - 940.0) > 60.0
    assert np.abs(resid[away]).max() < 5.0


def test_shallow_flat_beside_a_deep_flat_that_hides_the_polygon_line():
    """A 1 mm × 80 mm flat's continuum hides the 45 µm order-24 line on the raw spectrum
    (checked), so the first pass leaves the polygon in the residual; after the lines and the
    noise scale are re-estimated outside the dips, the 0.15 mm × 40 mm flat is found too."""
    r = (
        polygon({1: (20.0, 0.5), 24: (45.0, 0.0)})
        + flat(80.0, 1.0, 2000.0)
        + flat(40.0, 0.15, 700.0)
        + noise(2.0, 4)
    )
    assert 24 not in defects.polygon_lines(np.fft.rfft(r), N)
    res = analyze_profile(make_profile(X, r), radius_m=R_MM / 1000)
    assert len(res.flats) == 2
    assert_flat(res.flats[0], 80.0, 1.0, 2000.0)
    assert_flat(res.flats[1], 40.0, 0.15, 700.0)


@pytest.mark.parametrize(
    ("option", "value"),
    [("depth_fraction", 0.0), ("depth_fraction", 1.0), ("iterations", -1), ("line_ratio", 0.0)],
)
def test_bad_options_name_the_field(option, value):
    from wheelpoly_core.errors import InvalidParameter

    with pytest.raises(InvalidParameter, match=option):
        defects.detect_flats(np.zeros(N), 1.0, **{option: value})


@pytest.mark.parametrize(("amp", "order"), [(50.0, 24), (60.0, 33), (40.0, 38)])
@pytest.mark.parametrize(("length", "depth_mm"), [(80.0, 1.0), (72.0, 0.81)])
def test_a_90um_flat_is_not_lost_beside_a_deep_one(amp, order, length, depth_mm):
    """The first residual still holds the polygon's weaker neighbour order (hidden by the deep
    flat's continuum), so its 5σ is 80–220 µm, above the 90 µm flat; the threshold comes from
    the residual outside the dips after the first masked fit, and the shallow flat is found."""
    harmonics = {1: (20.0, 0.5), order: (amp, 0.3), order + 1: (25.0, 1.0)}
    r = (
        polygon(harmonics)
        + flat(length, depth_mm, 2000.0)
        + flat(33.0, 0.09, 700.0)
        + noise(3.0, 4)
    )
    res = analyze_profile(make_profile(X, r), radius_m=R_MM / 1000)
    assert len(res.flats) == 2
    assert_flat(res.flats[0], length, depth_mm, 2000.0)
    assert_flat(res.flats[1], 33.0, 0.09, 700.0)
