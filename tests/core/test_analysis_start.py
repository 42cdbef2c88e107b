"""The forecast start's lean analysis (``analysis.analyze_start``, ``profiles.closure_profile``)
against the full analysis it replaces on the workers: ``start_profile(analyze_profile(...,
third_octave=False, flats=False))``, array for array bit for bit, and the same errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app import demo
from wheelpoly_core import defects, profiles
from wheelpoly_core.analysis import analyze_profile, analyze_start
from wheelpoly_core.formats import read_profile
from wheelpoly_core.profiles import RoughnessProfile, make_profile
from wheelpoly_core.prognosis.trajectory import start_profile

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "sample_data" / "examples"
NOMINAL_RADIUS_M = 0.46  # the reference exports' wheels (≈ 2 880 mm at 1 mm)
ARRAYS = ("order", "amplitude_um", "level_db", "track_spectra", "track_profiles_um")


def _old(profile, **kw):
    """The worker's start before: the full analysis, then start_profile."""
    return start_profile(analyze_profile(profile, third_octave=False, flats=False, **kw))


def _new(profile, **kw):
    return start_profile(analyze_start(profile, **kw))


def _outcome(fn, profile, **kw):
    try:
        return fn(profile, **kw), None
    except Exception as exc:  # the error itself is compared
        return None, (type(exc), str(exc))


def assert_same_start(profile, **kw) -> bool:
    """The two starts are identical (or raise the same error); True when they started."""
    old, old_err = _outcome(_old, profile, **kw)
    new, new_err = _outcome(_new, profile, **kw)
    assert new_err == old_err
    if old is None:
        return False
    for name in ARRAYS:
        a, b = getattr(old, name), getattr(new, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert np.array_equal(a, b), name
    assert type(new.n_angles) is int and new.n_angles == old.n_angles
    assert type(new.radius_m) is float and new.radius_m == old.radius_m
    return True


def _exports(shared_reference) -> list[tuple[str, RoughnessProfile]]:
    files = sorted((shared_reference / "wheel_roughness_dat").glob("*.dat"))
    assert len(files) == 30
    return [(p.name, read_profile(p.read_bytes())) for p in files]


def test_device_exports_start_identically(shared_reference):
    """The 30 real exports (with their tread flats: the robust closure re-fits δ on most),
    checked against a nominal radius (the partial record must fail alike) and unverified."""
    started = failed = 0
    for _, prof in _exports(shared_reference):
        for kw in ({"radius_m": NOMINAL_RADIUS_M}, {}):
            if assert_same_start(prof, **kw):
                started += 1
            else:
                failed += 1
    assert failed == 1  # the 2 325-point partial revolution, with a radius
    assert started == 59


def test_partial_revolution_raises_the_same_error(shared_reference):
    partial = [p for _, p in _exports(shared_reference) if p.n_samples < 2500]
    assert len(partial) == 1
    with pytest.raises(profiles.PartialRevolution) as new:
        analyze_start(partial[0], radius_m=NOMINAL_RADIUS_M)
    with pytest.raises(profiles.PartialRevolution) as old:
        analyze_profile(partial[0], radius_m=NOMINAL_RADIUS_M, third_octave=False, flats=False)
    assert str(new.value) == str(old.value)
    assert "less than one revolution" in str(new.value)


def test_tracks_of_the_exports_start_identically(shared_reference):
    """Three real records as the lateral tracks of one profile (energetic mean of the
    orders), and the same with an explicit circumference (the resampled path)."""
    full = [p for _, p in _exports(shared_reference) if p.n_samples >= 2500]
    n = min(p.n_samples for p in full[:3])
    r = np.stack([p.tracks()[0][:n] for p in full[:3]])
    prof = make_profile(full[0].position_mm[:n], r, track_mm=[10.0, 30.0, 50.0])
    assert prof.n_tracks == 3
    assert assert_same_start(prof, radius_m=NOMINAL_RADIUS_M)
    c = n * prof.spacing_mm - 0.4  # C/Δx not an integer: resampled to round(C/Δx) angles
    assert assert_same_start(prof, circumference_mm=c)
    new = _new(prof, circumference_mm=c)
    assert new.track_spectra.shape == (3, round(c / prof.spacing_mm) // 2 + 1)


def test_sample_data_profiles_start_identically():
    for name in ("profile_flat.dat", "profile_polygon.dat", "profile_polygon.csv"):
        prof = read_profile((EXAMPLES / name).read_bytes(), filename=name)
        radius = 1.01 * prof.circumference_mm / (2e3 * np.pi)  # a worn wheel's record
        for kw in ({"radius_m": radius}, {}, {"max_order": 60, "closure_from_order": 80}):
            assert assert_same_start(prof, **kw), name
        assert not assert_same_start(prof, radius_m=1.2 * radius)  # partial: the same error


def test_demo_fleet_latest_profiles_start_identically():
    """The demo fleet's 64 latest profiles (what the fleet job's workers analyse): the lean
    closure skips the robust fit's first pass on those without a flat (most of them)."""
    model = demo.fleet_model()
    last = len(model.mileages_km) - 1
    clear = 0
    for spec in model.wheels:
        x, r = demo.profile_samples(model, spec, last)
        prof = make_profile(x, r)
        assert assert_same_start(prof, radius_m=spec.radius_m)
        n = r.shape[0]
        spec_r = np.fft.rfft(r)
        top = min(60, n // 4)
        d0 = profiles.closure_drift(spec_r, n, from_order=top)
        clear += profiles._first_pass_clear(r, spec_r, d0, top, profiles.RobustClosureOptions())
    assert len(model.wheels) == 64
    assert clear >= 60  # 62: all but the two wheels with a flat


def test_errors_of_the_settings_are_the_same():
    x = np.arange(400.0)
    r = 20 * np.cos(2 * np.pi * 3 * x / 400)
    prof = make_profile(x, r)
    for kw in ({"max_order": 101}, {"radius_m": 2.0}, {"band": (5, 2)}, {"radius_m": 0.02}):
        assert not assert_same_start(prof, **kw)


def _first_pass_residual(r):
    """The robust fit's first pass as ``profiles._robust_drift`` computes it."""
    n = r.shape[0]
    spec = np.fft.rfft(r)
    top = min(60, n // 4)
    d0 = profiles.closure_drift(spec, n, from_order=top)
    first = defects.unmasked_baseline(
        spec - d0 * profiles.ramp_response(n),
        n,
        baseline_order=min(20, top),
        line_search=defects.LineSearch(top),
    )
    return spec, top, d0, first.residual_um


def test_first_pass_clear_is_a_bound_on_the_residual(shared_reference):
    """Where ``_first_pass_clear`` says no dip, the exact first-pass residual is above −25 µm
    (½ × 50 µm); every record whose residual dips below −25 µm is refused."""
    opt = profiles.RobustClosureOptions()
    rng = np.random.default_rng(17)
    n = 2719  # prime: the slow FFT the check avoids
    theta = 2 * np.pi * np.arange(n) / n
    records = [p.tracks()[0] for _, p in _exports(shared_reference)]
    for depth in (0.0, 10.0, 22.0, 24.0, 26.0, 30.0, 80.0):
        r = 40 * np.cos(18 * theta + 1.0) + 8 * np.cos(3 * theta) + rng.normal(0, 0.5, n)
        r += 0.03 * np.arange(n)  # a closure drift
        r[1000:1040] -= depth * np.hanning(40)  # a dip of that depth
        records.append(r)
    said_clear = 0
    for r in records:
        spec, top, d0, resid = _first_pass_residual(r)
        clear = profiles._first_pass_clear(r, spec, d0, top, opt)
        if resid.min() < -opt.first_pass * opt.min_depth_um:
            assert not clear
        if clear:
            said_clear += 1
            assert resid.min() >= -25.0
            assert profiles._robust_drift(r, spec, top, opt).drift_um == d0
    # 9: three exports whose flat leaves −12…−23 µm, the shallower synthetic dips (the
    # baseline's low orders take part of a 40 mm dip)
    assert said_clear >= 8


def test_closure_profile_equals_fit_closure(shared_reference):
    rng = np.random.default_rng(3)
    records = [p.tracks()[0] for _, p in _exports(shared_reference)]
    records += [rng.normal(0, 2.0, n) + 0.01 * np.arange(n) for n in (17, 64, 1001, 2792)]
    for r in records:
        for kw in ({}, {"from_order": 30}):
            p, spec = profiles.closure_profile(r, **kw)
            full = profiles.fit_closure(r, **kw)
            assert np.array_equal(p, full.profile_um) and p.dtype == full.profile_um.dtype
            assert np.array_equal(spec, full.spectrum)


def test_start_analysis_to_dict_is_the_full_analysis_part(shared_reference):
    """``StartAnalysis.to_dict`` gives what ``ProfileAnalysis.to_dict`` gives of the same
    record (N angles, mean radius, order rows) and each track's profile as the full analysis
    holds it."""
    _, prof = _exports(shared_reference)[0]
    full = analyze_profile(prof, third_octave=False, flats=False)
    d, f = analyze_start(prof).to_dict(), full.to_dict()
    assert (d["n_angles"], d["mean_radius_m"], d["orders"]) == (
        f["n_angles"], f["mean_radius_m"], f["orders"]
    )  # fmt: skip
    assert d["partial"] is False and len(d["tracks"]) == len(full.tracks)
    for t, ft in zip(d["tracks"], full.tracks, strict=True):
        assert t["profile_um"] == np.asarray(ft.profile_um, float).tolist()
