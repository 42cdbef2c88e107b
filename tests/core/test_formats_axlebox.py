"""Axle-box CSV/Parquet reading and writing; every malformed case gives its intended error."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from wheelpoly_core.axlebox import STANDARD_GRAVITY, AxleboxRecording
from wheelpoly_core.errors import InvalidParameter, InvalidRecording
from wheelpoly_core.formats import read_axlebox, write_axlebox_csv, write_axlebox_parquet

DATA = Path(__file__).resolve().parents[1] / "data" / "axlebox"


def csv_text(rows, header="time_s,accel_g", meta=()):
    lines = [f"# {k}: {v}" for k, v in meta] + [header]
    lines += [",".join("" if c is None else str(c) for c in r) for r in rows]
    return ("\n".join(lines) + "\n").encode()


def uniform_rows(n=100, fs=1000.0, value=lambda i: 0.01 * i):
    return [(f"{i / fs:.6f}", value(i)) for i in range(n)]


def test_fixture_metadata_units_and_slow_speed_channel():
    rec = read_axlebox((DATA / "constant_100kmh.csv").read_bytes(), filename="x.csv")
    assert rec.n_samples == 3000
    assert rec.sample_rate_hz == pytest.approx(1000.0, rel=1e-9)
    assert rec.unit == "g"
    assert rec.metadata["trainset"] == "T01"
    assert rec.metadata["car"] == 3 and rec.metadata["axle"] == 2
    assert rec.metadata["mileage_km"] == 84210.0
    assert rec.wheel_position() == {"trainset": "T01", "car": 3, "axle": 2, "side": "L"}
    # speed given every 100th row, interpolated to every sample
    assert isinstance(rec.speed_kmh, np.ndarray) and rec.speed_kmh.shape == (3000,)
    np.testing.assert_allclose(rec.speed_kmh, 100.0)
    # stored in m/s², reported in the source unit
    assert rec.acceleration[0] == pytest.approx(1.00012 * STANDARD_GRAVITY, rel=1e-12)
    assert rec.in_unit()[0] == pytest.approx(1.00012, rel=1e-12)


def test_slow_speed_channel_is_interpolated_linearly_in_time():
    rows = []
    for i in range(200):
        v = 100.0 + i * 0.5 if i % 50 == 0 else None  # 20 Hz channel on a 1 kHz record
        rows.append((f"{i / 1000:.3f}", 0.1, v))
    rec = read_axlebox(csv_text(rows, "time_s,accel_m_s2,speed_kmh"))
    # the points lie on v = 100 + 0.5·i, so linear interpolation reproduces the line up to
    # the last given value (i = 150) and holds it after
    i = np.arange(200)
    np.testing.assert_allclose(rec.speed_kmh[:151], 100.0 + 0.5 * i[:151], rtol=1e-12)
    np.testing.assert_allclose(rec.speed_kmh[151:], 175.0)


def test_constant_speed_from_parameter_or_metadata():
    rec = read_axlebox(csv_text(uniform_rows()), speed_kmh=250)
    assert rec.speed_kmh == 250.0
    rec = read_axlebox(csv_text(uniform_rows(), meta=[("speed_kmh", "180")]))
    assert rec.speed_kmh == 180.0
    assert "speed_kmh" not in rec.metadata


def test_no_time_column_needs_the_sample_rate():
    body = csv_text([(0.1 * i,) for i in range(64)], header="accel_m_s2")
    rec = read_axlebox(body, sample_rate_hz=2000)
    assert rec.sample_rate_hz == 2000.0 and rec.time_s is None
    with pytest.raises(InvalidRecording) as exc:
        read_axlebox(body)
    assert exc.value.field == "sample_rate_hz"


def test_bare_accel_column_takes_the_unit_parameter():
    body = csv_text(uniform_rows(), header="time_s,accel")
    rec = read_axlebox(body, unit="g")
    assert rec.unit == "g"
    assert rec.acceleration[10] == pytest.approx(0.1 * STANDARD_GRAVITY)
    with pytest.raises(InvalidRecording, match="no unit") as exc:
        read_axlebox(body)
    assert exc.value.field == "accel"


@pytest.mark.parametrize("speed", ["channel", "constant", None])
@pytest.mark.parametrize("writer", [write_axlebox_csv, write_axlebox_parquet])
def test_round_trip_is_lossless(writer, speed):
    rng = np.random.default_rng(0)
    n = 2000
    v = {"channel": np.linspace(200, 210, n), "constant": 300.0, None: None}[speed]
    t = np.arange(n) / 5000.0
    t[1000:] += 0.5  # a gap survives the round trip
    rec = AxleboxRecording(
        rng.standard_normal(n) * STANDARD_GRAVITY,
        5000.0,
        speed_kmh=v,
        unit="g",
        time_s=t,
        metadata={"trainset": "T7", "car": 2, "axle": 4, "side": "R", "mileage_km": 1234.5},
    )
    back = read_axlebox(writer(rec))
    # the file holds the values in g with 17 significant digits: x·g/g ≠ x by ≤ 1 ulp
    np.testing.assert_allclose(back.acceleration, rec.acceleration, rtol=4e-16, atol=0)
    np.testing.assert_array_equal(back.time_s, rec.time_s)
    assert back.sample_rate_hz == rec.sample_rate_hz
    assert back.unit == "g"
    assert back.metadata == rec.metadata
    assert back.segments() == [(0, 1000), (1000, 2000)]
    if speed == "channel":
        np.testing.assert_array_equal(back.speed_kmh, rec.speed_kmh)
    else:
        assert back.speed_kmh == rec.speed_kmh


def test_parquet_is_sniffed_from_the_magic_bytes_and_the_name():
    rec = AxleboxRecording(np.ones(100), 1000.0)
    data = write_axlebox_parquet(rec)
    assert data[:4] == b"PAR1"
    assert read_axlebox(data).n_samples == 100
    assert read_axlebox(data, filename="r.parquet", fmt="parquet").n_samples == 100


def test_parquet_with_null_speed_rows_interpolates():
    import pyarrow as pa
    import pyarrow.parquet as pq

    n = 100
    speed = [150.0 if i % 10 == 0 else None for i in range(n)]
    table = pa.table(
        {"time_s": np.arange(n) / 1000.0, "accel_m_s2": np.zeros(n), "speed_kmh": speed}
    )
    buf = io.BytesIO()
    pq.write_table(table, buf)
    rec = read_axlebox(buf.getvalue())
    np.testing.assert_allclose(rec.speed_kmh, 150.0)


# --------------------------------------------------------------------------- malformed files


def err(data, **kw):
    with pytest.raises(InvalidRecording) as exc:
        read_axlebox(data, **kw)
    return exc.value


def test_non_numeric_cell_names_column_and_line():
    rows = uniform_rows()
    rows[5] = (rows[5][0], "1.2.3")
    e = err(csv_text(rows, meta=[("trainset", "A")]))
    # line 1 = metadata, 2 = header, 3 = first data row ⇒ row index 5 is line 8
    assert (e.field, e.line) == ("accel_g", 8)
    assert "'1.2.3'" in e.problem


@pytest.mark.parametrize("bad", ["inf", "-inf", "nan", ""])
def test_non_finite_or_missing_sample(bad):
    rows = uniform_rows()
    rows[10] = (rows[10][0], bad)
    e = err(csv_text(rows))
    assert (e.field, e.line) == ("accel_g", 12)
    assert ("missing" in e.problem) if bad in ("nan", "") else ("non-finite" in e.problem)


def test_no_acceleration_column():
    e = err(csv_text([(0, 1)] * 20, header="time_s,force_n"))
    assert e.field == "accel"


def test_two_acceleration_columns():
    e = err(csv_text([(i / 1e3, 1, 2) for i in range(20)], header="time_s,accel_g,accel_m_s2"))
    assert e.field == "accel" and "several" in e.problem
    assert "accel_g" in e.problem and "accel_m_s2" in e.problem  # both are named


def test_unit_contradicting_the_column_name():
    e = err(csv_text(uniform_rows()), unit="m/s2")
    assert e.field == "accel_g"


def test_unknown_unit_parameter():
    with pytest.raises(InvalidParameter) as exc:
        read_axlebox(csv_text(uniform_rows(), header="time_s,accel"), unit="mg")
    assert exc.value.field == "unit"


def test_times_not_increasing():
    rows = uniform_rows()
    rows[30] = (rows[29][0], rows[30][1])
    e = err(csv_text(rows))
    assert (e.field, e.line) == ("time_s", 32)


def test_sample_rate_contradicting_the_time_column():
    e = err(csv_text(uniform_rows(fs=1000.0)), sample_rate_hz=5000)
    assert e.field == "sample_rate_hz"
    assert "contradicts" in e.problem
    e = err(csv_text(uniform_rows(fs=1000.0), meta=[("sample_rate_hz", "1020")]))
    assert e.field == "sample_rate_hz"
    body = csv_text([(0.1 * i,) for i in range(64)], header="accel_g",
                    meta=[("sample_rate_hz", "2000")])  # fmt: skip
    e = err(body, sample_rate_hz=5000)
    assert e.field == "sample_rate_hz" and "the file says 2000" in e.problem
    assert read_axlebox(body, sample_rate_hz=2000).sample_rate_hz == 2000.0


def test_irregular_sampling():
    rows = uniform_rows()
    rows[40] = (f"{40.3 / 1000:.6f}", rows[40][1])  # 30 % jitter: neither a step nor a gap
    e = err(csv_text(rows))
    assert (e.field, e.line) == ("time_s", 42)
    assert "irregular" in e.problem


def test_a_gap_is_accepted_and_splits_the_record():
    rows = uniform_rows(200)
    rows = rows[:100] + [(f"{float(t) + 1.0:.6f}", a) for t, a in rows[100:]]
    rec = read_axlebox(csv_text(rows))
    assert rec.segments() == [(0, 100), (100, 200)]


def test_too_short():
    e = err(csv_text(uniform_rows(10)))
    assert e.field == "accel_g" and "only 10 samples" in e.problem


def test_implausible_sample_rate():
    e = err(csv_text([(i * 0.05, 0.0) for i in range(50)]))  # 20 Hz
    assert e.field == "sample_rate_hz" and "implausible" in e.problem


def test_implausible_speed():
    rows = [(t, a, 800.0) for t, a in uniform_rows()]
    e = err(csv_text(rows, header="time_s,accel_g,speed_kmh"))
    assert e.field == "speed_kmh" and e.line == 2
    e = err(csv_text(uniform_rows()), speed_kmh=-5)
    assert e.field == "speed_kmh"


def test_empty_and_header_only_and_binary_garbage():
    assert err(b"").field == "file"
    assert err(b"# sample_rate_hz: 1000\n").field == "file"
    assert err(b"\xff\xfe\x00garbage\x81").field == "file"
    assert err(b"PAR1 this is not parquet").field == "file"


def test_unknown_format_parameter():
    with pytest.raises(InvalidParameter) as exc:
        read_axlebox(b"", fmt="xlsx")
    assert exc.value.field == "fmt"


def test_arbitrary_bytes_give_invalid_input_or_a_recording():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from wheelpoly_core.errors import InvalidInput

    header = b"time_s,accel_g,speed_kmh\n"
    cell = st.sampled_from([b"0", b"1.5", b"-2e3", b"", b"nan", b"inf", b"x", b"1,2", b" "])
    row = st.lists(cell, min_size=1, max_size=4).map(lambda cs: b",".join(cs))
    body = st.lists(row, min_size=0, max_size=40).map(lambda rs: b"\n".join(rs))

    @settings(max_examples=150, deadline=None)
    @given(st.one_of(body.map(lambda b: header + b), st.binary(max_size=200)))
    def check(data):
        try:
            rec = read_axlebox(data, sample_rate_hz=1000.0)
        except InvalidInput as exc:
            assert exc.problem  # a message, and nothing but InvalidInput escapes
        else:
            assert np.isfinite(rec.acceleration).all()

    check()


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("mileage_km", "eighty thousand", "not a number"),
        ("sample_rate_hz", "fast", "not a number"),
        ("side", "middle", "L or R"),
        ("axle", "0", "positive integer"),
        ("axle", "2.5", "positive integer"),
        ("recorded_at", "yesterday", "ISO 8601"),
        ("full_scale", "inf", "finite"),
    ],
)
def test_bad_metadata_names_key_and_line(key, value, needle):
    meta = [("trainset", "T1"), (key, value)]
    e = err(csv_text(uniform_rows(), meta=meta))
    assert (e.field, e.line) == (key, 2)
    assert needle in e.problem


def test_metadata_is_normalised():
    meta = [("side", "r"), ("axle", "3"), ("mileage_km", "1234,5"), ("recorded_at",
            "2026-11-02T08:15:00Z")]  # fmt: skip
    rec = read_axlebox(csv_text(uniform_rows(), meta=meta))
    assert rec.metadata["side"] == "R" and rec.metadata["axle"] == 3
    assert rec.metadata["mileage_km"] == 1234.5
    assert rec.metadata["recorded_at"] == "2026-11-02T08:15:00Z"


def test_bad_parquet_metadata_names_the_key():
    rec = AxleboxRecording(np.ones(100), 1000.0, metadata={"side": "X"})
    with pytest.raises(InvalidRecording) as exc:
        read_axlebox(write_axlebox_parquet(rec))
    assert exc.value.field == "side" and exc.value.line is None
