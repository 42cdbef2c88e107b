"""Profile formats: the 30 real device records, round trips, and every malformed case.

Real records are read from ``shared/reference`` (skipped when absent; never copied here).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wheelpoly_core.analysis import analyze_profile
from wheelpoly_core.errors import InvalidProfile, PartialRevolution
from wheelpoly_core.formats import (
    read_profile,
    write_profile_csv,
    write_profile_dat,
    write_profile_json,
)
from wheelpoly_core.profiles import make_profile

FIXTURES = Path(__file__).resolve().parents[1] / "data" / "profiles"


@pytest.fixture(scope="module")
def real_records(shared_reference):
    files = sorted((shared_reference / "wheel_roughness_dat").glob("*.dat"))
    assert len(files) == 30
    return {f.name: f.read_bytes() for f in files}


def test_all_real_records_parse_and_round_trip_byte_for_byte(real_records):
    for name, raw in real_records.items():
        p = read_profile(raw, filename=name)
        rows = sum(1 for ln in raw.split(b"\r\n")[16:] if ln.strip())
        assert p.n_samples == rows == p.metadata["declared_points"], name
        assert p.spacing_mm == 1.0
        assert p.position_mm[0] == 0.0
        assert p.metadata["base_distance_mm"] == 70.0
        assert p.metadata["trace_offset_mm"] == 0.0
        assert p.metadata["vehicle"] == "1" and p.metadata["wheelset"] == "1"
        assert p.metadata["measured_at"].startswith("2023-08-1")
        assert p.radius_deviation_um[0] == 0.0
        # the writer reproduces the device export exactly (GBK unit line, CRLF, commas)
        assert write_profile_dat(p) == raw, name


def test_all_real_records_analyse_and_the_partial_one_is_refused(real_records):
    profiles = {n: read_profile(b) for n, b in real_records.items()}
    # reference circumference: the median record length (≈ 2 881 mm, R ≈ 0.4585 m)
    c_ref = float(np.median([p.circumference_mm for p in profiles.values()]))
    radius = c_ref / (2000 * np.pi)
    partial = []
    for name, p in profiles.items():
        try:
            res = analyze_profile(p, radius_m=radius)
        except PartialRevolution:
            partial.append(name)
            res = analyze_profile(p, radius_m=radius, allow_partial=True)
            assert res.partial and res.revolution.coverage == pytest.approx(2325 / c_ref)
        d = res.to_dict()
        json.dumps(d, allow_nan=False)
        assert d["n_samples"] == p.n_samples
        assert 0.44 < d["mean_radius_m"] < 0.47
        assert 50 < d["peak_to_peak_um"] < 1000
        assert d["oor_mm"] == pytest.approx(d["peak_to_peak_um"] / 1000)
    assert partial == ["flat_0p6_05_dir0.6.dat"]


def test_synthetic_dat_round_trip_and_device_conventions():
    x = np.arange(300, dtype=float)
    r = np.round(40 * np.sin(2 * np.pi * 3 * x / 300) - 3.25, 1)
    meta = {"vehicle": "CR-7", "wheelset": "3", "measured_at": "2026-11-30T07:05:09",
            "base_distance_mm": 70.0, "trace_offset_mm": 2.5}  # fmt: skip
    raw = write_profile_dat(make_profile(x, r, metadata=meta))
    assert raw.startswith(b"[HEADER]\r\nH01=Project No.:\t")
    assert b"[mm] [\xa6\xccm]\r\n" in raw  # µ in GBK
    assert b"\r\n3\t" in raw and b",\t\r\n" not in raw and raw.endswith(b"\t\r\n")
    assert b"H11=Measurement points:\t300\r\n" in raw
    assert b"H04=Measurement Date:\t30.11.2026\r\n" in raw
    q = read_profile(raw)
    assert np.array_equal(q.radius_deviation_um, r)
    assert q.metadata["measured_at"] == "2026-11-30T07:05:09"
    assert q.metadata["trace_offset_mm"] == 2.5 and q.metadata["vehicle"] == "CR-7"


def test_csv_and_json_round_trips():
    x = np.arange(0, 2880, 4.0)
    r = 12.5 * np.cos(2 * np.pi * 7 * x / 2880)
    p = make_profile(x, r, metadata={"vehicle": "V1", "nominal_radius_m": 0.46})
    for writer, fmt in ((write_profile_csv, "csv"), (write_profile_json, "json")):
        q = read_profile(writer(p))
        assert q.metadata["format"] == fmt
        assert np.allclose(q.radius_deviation_um, r, atol=1e-4)
        assert q.spacing_mm == 4.0 and q.metadata["nominal_radius_m"] == 0.46
    two = make_profile(x, np.vstack([r, 2 * r]), track_mm=[-10, 10])
    q = read_profile(write_profile_csv(two))
    assert q.radius_deviation_um.shape == (2, 720) and list(q.track_mm) == [-10, 10]


def test_fixtures_parse():
    p = read_profile((FIXTURES / "polygon_o20_flat.dat").read_bytes())
    assert p.n_samples == 2880 and p.metadata["vehicle"] == "SYN-01"
    assert read_profile((FIXTURES / "two_tracks.csv").read_bytes()).n_tracks == 2
    j = read_profile((FIXTURES / "smooth_reprofiled.json").read_bytes(), filename="a.json")
    assert j.n_samples == 720 and j.metadata["source_name"] == "a.json"


def test_csv_with_semicolons_and_decimal_commas():
    text = "position_mm;radius_deviation_um\n" + "\n".join(f"{i};{i % 3},5" for i in range(20))
    p = read_profile(text)
    assert p.radius_deviation_um[1] == 1.5 and p.n_samples == 20


def test_sniffing_and_forced_format():
    text = "position_mm,radius_deviation_um\n" + "\n".join(f"{i},{i % 3}" for i in range(20))
    assert read_profile(text).metadata["format"] == "csv"
    assert read_profile(text, fmt="csv").n_samples == 20
    with pytest.raises(InvalidProfile) as exc:
        read_profile(text, fmt="json")
    assert "invalid JSON" in str(exc.value)
    with pytest.raises(InvalidProfile) as exc:
        read_profile(text, fmt="xml")
    assert exc.value.field == "fmt"


def dat(rows, declared=None, unit=b"[mm] [\xa6\xccm]", date=b"10.08.2023"):
    head = [b"[HEADER]", b"H04=Measurement Date:\t" + date, b"H05=Measurement Time:\t14:18:33"]
    if declared is not None:
        head.append(b"H11=Measurement points:\t" + str(declared).encode())
    body = [b"[MeasurementData]", unit] + [r.encode() for r in rows]
    return b"\r\n".join(head + body) + b"\r\n"


GOOD = [f"{i}\t{(i % 7) - 3},5\t" for i in range(40)]


def with_row(i, text):
    rows = list(GOOD)
    rows[i] = text
    return rows


# row i of `dat()` is on line 7 + i (4 header lines incl. H11, [MeasurementData], units)
BAD = [
    ("nan value", dat(with_row(5, "5\tnan\t"), 40), "radius_deviation_um", 12),
    ("inf value", dat(with_row(7, "7\t-inf\t"), 40), "radius_deviation_um", 14),
    ("text value", dat(with_row(3, "3\tabc\t"), 40), "radius_deviation_um", 10),
    ("not monotonic", dat(with_row(10, "8\t1,0\t"), 40), "position_mm", 17),
    ("gap", dat(with_row(39, "45\t1,0\t"), 40), "position_mm", 46),
    ("declared count", dat(GOOD, 41), "H11", 4),
    ("absurd magnitude", dat(with_row(2, "2\t25000,0\t"), 40), "radius_deviation_um", 9),
    ("unit line", dat(GOOD, 40, unit=b"[mm] [mm]"), "units", 6),
    ("one column", dat(with_row(4, "4"), 40), None, 11),
    ("1 + 3 columns", dat([*GOOD[:4], "4", "5\t1,0\t2,0", *GOOD[6:]], 40), None, 11),
    ("bad date", dat(GOOD, 40, date=b"2023-08-10"), "H04", 2),
    ("too few", dat(GOOD[:5], 5), "radius_deviation_um", None),
    ("no data section", b"[HEADER]\r\nH01=Project No.:\t1\r\n", "[MeasurementData]", None),
    ("csv column", b"position_mm,value\n0,1\n", "radius_deviation_um", 1),
    ("csv value", b"position_mm,radius_deviation_um\n0,1\n1,x\n", "radius_deviation_um", 3),
    ("json field", b'{"position_mm": [1, 2]}', "radius_deviation_um", None),
    ("json type", b'{"position_mm": [1], "radius_deviation_um": "x"}', "radius_deviation_um", None),
    ("json spacing", b'{"spacing_mm": -1, "radius_deviation_um": [1, 2]}', "spacing_mm", None),
    ("json syntax", b'{"position_mm": [1,\n 2', None, 2),
]


@pytest.mark.parametrize(("case", "raw", "field", "line"), BAD, ids=[b[0] for b in BAD])
def test_bad_inputs_name_field_and_line(case, raw, field, line):
    with pytest.raises(InvalidProfile) as exc:
        read_profile(raw)
    assert exc.value.field == field, str(exc.value)
    assert exc.value.line == line, str(exc.value)
    if field:
        assert field in str(exc.value)


def test_tracks_must_share_positions():
    text = "position_mm,radius_deviation_um,track_mm\n" + "\n".join(
        [f"{i},1,0" for i in range(20)] + [f"{i + 1},1,5" for i in range(20)]
    )
    with pytest.raises(InvalidProfile) as exc:
        read_profile(text)
    assert exc.value.field == "track_mm" and exc.value.line == 22
