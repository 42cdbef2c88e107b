"""analyze_profile: revolution check, partial and over-long records, options, JSON shape."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wheelpoly_core.analysis import analyze_profile
from wheelpoly_core.errors import InvalidParameter, InvalidProfile, PartialRevolution
from wheelpoly_core.profiles import make_profile, revolution_coverage

C = 2880.0
R_M = C / (2000 * np.pi)


def tone(n_samples, order, amp, c=C, phase=0.0, dx=1.0):
    x = np.arange(n_samples) * dx
    return x, amp * np.cos(2 * np.pi * order * x / c + phase)


def test_required_json_keys_and_types():
    x, r = tone(2880, 20, 47.0)
    d = analyze_profile(make_profile(x, r + 5 * np.cos(2 * np.pi * x / C)), radius_m=R_M).to_dict()
    for key in ("n_samples", "mean_radius_m", "orders", "dominant_order", "order1",
                "peak_to_peak_um", "peak_to_peak_without_order1_um", "flats", "third_octave",
                "oor_mm", "oor_definition", "partial", "warnings"):  # fmt: skip
        assert key in d, key
    assert set(d["orders"][0]) >= {"order", "amplitude_um", "rms_um", "level_db", "wavelength_mm"}
    assert set(d["third_octave"][0]) == {"wavelength_mm", "level_db"}
    assert len(d["orders"]) == 40 and d["dominant_order"] == 20
    assert d["order1"]["order"] == 1 and d["order1"]["amplitude_um"] == pytest.approx(5.0)
    assert d["mean_radius_m"] == pytest.approx(R_M)
    assert d["partial"] is False and d["warnings"] == []
    assert "peak-to-peak" in d["oor_definition"]
    json.dumps(d, allow_nan=False)


def test_band_chooses_the_dominant_order():
    x = np.arange(2880.0)
    r = 30 * np.cos(2 * np.pi * 3 * x / C) + 10 * np.cos(2 * np.pi * 18 * x / C)
    assert analyze_profile(make_profile(x, r)).dominant_order == 3
    assert analyze_profile(make_profile(x, r), band=(10, 30)).dominant_order == 18
    assert analyze_profile(make_profile(x, r), max_order=10).orders.order[-1] == 10


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"max_order": 0}, "max_order"),
        ({"max_order": 1000}, "max_order"),
        ({"band": (5, 50)}, "band"),
        ({"band": (0, 5)}, "band"),
        ({"radius_m": 920.0}, "radius_m"),
        ({"circumference_mm": 5000.0}, "circumference_mm"),
    ],
)
def test_bad_parameters(kwargs, field):
    x, r = tone(2880, 20, 10.0)
    with pytest.raises(InvalidParameter) as exc:
        analyze_profile(make_profile(x, r), **kwargs)
    assert exc.value.field == field


def test_revolution_coverage_rules():
    x, r = tone(2880, 20, 10.0)
    p = make_profile(x, r)
    assert revolution_coverage(p).status == "unverified"
    assert revolution_coverage(p, R_M).status == "full"
    assert revolution_coverage(p, R_M * 1.049).status == "full"  # worn wheel vs nominal
    assert revolution_coverage(p, R_M * 1.06).status == "partial"
    assert revolution_coverage(p, R_M / 1.06).status == "over"
    meta = make_profile(x, r, metadata={"nominal_radius_m": R_M * 1.2})
    assert revolution_coverage(meta).status == "partial"
    w = analyze_profile(p).warnings
    assert len(w) == 1 and "not verified" in w[0]


def test_partial_revolution_is_refused_unless_allowed():
    x, r = tone(2304, 20, 30.0)  # 80 % of the circle
    p = make_profile(x, r)
    with pytest.raises(PartialRevolution) as exc:
        analyze_profile(p, radius_m=R_M)
    assert "80.0 %" in str(exc.value) and isinstance(exc.value, InvalidProfile)
    res = analyze_profile(p, radius_m=R_M, allow_partial=True)
    assert res.partial is True and res.to_dict()["partial"] is True
    assert res.mean_radius_m == pytest.approx(R_M)
    # Hann-windowed, zero-padded arc: a pure integer-order tone is recovered to ≈ 1 %
    assert res.orders.amplitude_um[19] == pytest.approx(30.0, rel=0.01)
    assert res.dominant_order == 20
    assert any("partial revolution" in w for w in res.warnings)


def test_over_long_record_is_trimmed_to_one_circumference():
    c = 2000 * np.pi * 0.43  # 2701.77 mm
    x = np.arange(2900.0)
    r = 20 * np.cos(2 * np.pi * 17 * x / c + 0.5) + 8 * np.cos(2 * np.pi * x / c)
    with pytest.raises(PartialRevolution):
        analyze_profile(make_profile(x, r), radius_m=0.43)
    res = analyze_profile(make_profile(x, r), radius_m=0.43, allow_partial=True)
    assert res.revolution.status == "over" and res.partial is False
    assert res.circumference_mm == pytest.approx(c) and res.n_angles == 2702
    assert 20 * np.log10(res.orders.amplitude_um[16] / 20) == pytest.approx(0.0, abs=0.01)
    assert any("trimmed" in w for w in res.warnings)


def test_curvature_processing_option_is_recorded():
    x, r = tone(2880, 20, 10.0)
    res = analyze_profile(make_profile(x, r), curvature_radius_mm=460.0)
    assert res.processing["curvature_processing"] == {"radius_mm": 460.0}
    plain = analyze_profile(make_profile(x, r))
    # a smooth polygon is not changed by curvature processing: same band levels (0.01 dB)
    a, b = res.third_octave.level_db, plain.third_octave.level_db
    fin = np.isfinite(b) & (b > -20)
    assert np.allclose(a[fin], b[fin], atol=0.01)


def test_flats_per_track_carry_their_track():
    from wheelpoly_core.defects import haversine_depth_mm, haversine_flat

    x = np.arange(2880.0)
    base = 20 * np.cos(2 * np.pi * 3 * x / C)
    flat = haversine_flat(x, 60.0, haversine_depth_mm(60.0, 458.4), 700.0)
    res = analyze_profile(make_profile(x, np.vstack([base, base + flat]), track_mm=[-20, 20]))
    assert [f.track_mm for f in res.flats] == [20.0]
    assert res.flats[0].length_mm == pytest.approx(60.0, abs=1.0)
    d = res.to_dict()
    assert d["flats"][0]["track_mm"] == 20.0 and d["tracks"][0]["flats"] == []


def test_partial_arc_with_a_step_at_the_join_gives_no_false_flat():
    x = np.arange(2304.0)
    # 100 µm of order 2 on an 80 % arc: the ends are 180 µm apart, which a least-squares
    # detrend leaves as a step at the join (and a false flat); the end-line detrend does not
    r = 100 * np.cos(2 * np.pi * 2 * x / C) + 60 * x / 2304
    res = analyze_profile(make_profile(x, r), radius_m=R_M, allow_partial=True)
    assert res.flats == []
