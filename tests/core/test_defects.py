"""Flat detection and out-of-roundness measures.

References: the haversine flat r(x) = −(D/2)(1 − cos 2πx/L) with D = L²/(16R) and the chord
flat d = R − √(R² − L²/4) ≈ L²/(8R).  Tolerances: position and length within one sample
(1 mm), depth within 3 % (0.3 µm rms noise and the baseline fitted around the dip).
"""

from __future__ import annotations

import numpy as np
import pytest

from wheelpoly_core import defects
from wheelpoly_core.analysis import analyze_profile
from wheelpoly_core.profiles import make_profile

R_MM = 460.0
N = 2880


def profile_with_flat(length, start, harmonics, seed=0, noise=0.3):
    x = np.arange(N, dtype=float)
    th = 2 * np.pi * x / N
    r = sum(a * np.cos(n * th + ph) for n, (a, ph) in harmonics.items())
    depth = defects.haversine_depth_mm(length, R_MM)
    # wrap the flat around the circle when it straddles 0
    u = (x - start) % N
    r = r + defects.haversine_flat(u, length, depth, 0.0)
    r = r + np.random.default_rng(seed).normal(0, noise, N)
    return x, r, depth


POLY = {1: (25.0, 0.3), 3: (10.0, 1.1), 20: (47.0, -0.4)}


@pytest.mark.parametrize(
    ("length", "start"), [(30.0, 500.0), (50.0, 1200.0), (80.0, 2000.0), (60.0, 2850.0)]
)
def test_haversine_flat_found_within_one_sample(length, start):
    x, r, depth = profile_with_flat(length, start, POLY)
    res = analyze_profile(make_profile(x, r), radius_m=R_MM / 1000)
    assert len(res.flats) == 1
    f = res.flats[0]
    centre = (start + length / 2) % N
    d = min(abs(f.position_mm - centre), N - abs(f.position_mm - centre))
    assert d <= 1.0
    assert f.length_mm == pytest.approx(length, abs=1.0)
    assert f.depth_mm == pytest.approx(depth, rel=0.03)
    assert f.width_at_fraction_mm == pytest.approx(length / 2, abs=0.5)
    assert f.convention == "haversine"
    # the depth→length conventions, with the radius given
    assert f.length_from_depth_haversine_mm == pytest.approx(length, rel=0.02)
    assert f.length_from_depth_chord_mm == pytest.approx(length / np.sqrt(2), rel=0.02)


def test_depth_fraction_option_gives_the_same_length():
    x, r, _ = profile_with_flat(50.0, 1000.0, POLY)
    res = analyze_profile(make_profile(x, r), flat_options={"depth_fraction": 0.25})
    f = res.flats[0]
    assert f.depth_fraction == 0.25
    # width at a quarter depth of a haversine: L·(1 − arccos(0.5)/π) = 2L/3
    assert f.width_at_fraction_mm == pytest.approx(50.0 * 2 / 3, abs=1.0)
    assert f.length_mm == pytest.approx(50.0, abs=1.0)


def test_flat_conventions():
    assert defects.haversine_depth_mm(40.0, 460.0) == pytest.approx(1600 / 7360)
    # chord: exact sagitta, ≈ L²/(8R) to second order in L/R
    d = defects.chord_depth_mm(40.0, 460.0)
    assert d == pytest.approx(1600 / 3680, rel=(40 / 460) ** 2)
    x = np.linspace(0, 40, 401)
    shape = defects.haversine_flat(x, 40.0, 0.2)
    assert shape.min() == pytest.approx(-200.0)  # µm at the centre
    assert shape[0] == shape[-1] == 0.0


@pytest.mark.parametrize(
    "harmonics",
    [
        {1: (100.0, 0.0), 17: (47.0, 0.3), 18: (47.0, 1.3), 19: (47.0, 2.0)},  # worn polygon
        {1: (15.0, 0.4), 25: (45.0, 0.0)},  # high order, just below the depth threshold
        {2: (120.0, 0.0), 3: (80.0, 1.0), 4: (60.0, 2.0)},  # strong low-order ovality
    ],
)
def test_no_false_flats_on_smooth_harmonic_profiles(harmonics):
    x = np.arange(N, dtype=float)
    th = 2 * np.pi * x / N
    r = sum(a * np.cos(n * th + ph) for n, (a, ph) in harmonics.items())
    r = r + np.random.default_rng(1).normal(0, 0.5, N)
    res = analyze_profile(make_profile(x, r))
    assert res.flats == []


def test_no_false_flats_on_random_reprofiled_wheels():
    rng = np.random.default_rng(11)
    x = np.arange(N, dtype=float)
    th = 2 * np.pi * x / N
    for _ in range(20):
        amps = rng.uniform(0, 5, 40)
        amps[0] = rng.uniform(5, 20)
        phases = rng.uniform(-np.pi, np.pi, 40)
        r = sum(amps[k] * np.cos((k + 1) * th + phases[k]) for k in range(40))
        r = r + rng.normal(0, 1.0, N)
        assert analyze_profile(make_profile(x, r)).flats == []


def test_two_flats_are_reported_deepest_first():
    x, r, _ = profile_with_flat(40.0, 400.0, POLY)
    r = r + defects.haversine_flat(x, 70.0, defects.haversine_depth_mm(70.0, R_MM), 1800.0)
    res = analyze_profile(make_profile(x, r))
    assert [round(f.length_mm) for f in res.flats] == [70, 40]


def test_peak_to_peak_and_deviation_from_mean():
    x = np.arange(N, dtype=float)
    th = 2 * np.pi * x / N
    r = 40 * np.cos(th) + 10 * np.cos(20 * th)
    res = analyze_profile(make_profile(x, r))
    # closure and mean removal change nothing here: p-p is that of the samples themselves;
    # without order 1 it is 2·10 µm exactly (2880 samples hit the crests of order 20)
    expected = r.max() - r.min()
    assert res.peak_to_peak_um == pytest.approx(expected, abs=1e-9)
    assert res.peak_to_peak_without_order1_um == pytest.approx(20.0, abs=1e-9)
    assert res.oor_mm == pytest.approx(expected / 1000)
    assert defects.max_deviation_from_mean_um(r) <= defects.peak_to_peak_um(r)
    assert defects.max_deviation_from_mean_um(r) == pytest.approx(50.0, abs=1e-9)


def test_real_records_one_flat_at_the_deepest_dip(shared_reference):
    """The 30 device records (wheels with one artificial flat each): a dip deeper than 100 µm
    below the order-1-removed profile is found once, at its lowest sample (within 5 mm), with
    a depth within 15 % of that sample's; records without such a dip give no flat."""
    from wheelpoly_core import spectra
    from wheelpoly_core.formats import read_profile

    files = sorted((shared_reference / "wheel_roughness_dat").glob("*.dat"))
    assert len(files) == 30
    for f in files:
        res = analyze_profile(read_profile(f.read_bytes()), radius_m=0.4585, allow_partial=True)
        t = res.tracks[0]
        q = t.profile_um
        if not res.partial:
            q = q - spectra.reconstruct(t.orders, [1], q.shape[0])
        lowest, i = -float(q.min()), int(np.argmin(q))
        if lowest > 100:
            assert len(res.flats) == 1, f.name
            fl = res.flats[0]
            c = q.shape[0]
            d = abs(fl.deepest_position_mm - i) % c
            assert min(d, c - d) <= 5, f.name
            assert fl.depth_mm * 1000 == pytest.approx(lowest, rel=0.15), f.name
        elif lowest < 50:
            assert res.flats == [], f.name
