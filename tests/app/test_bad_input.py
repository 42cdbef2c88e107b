"""Malformed uploads: one case per problem, each with its status and the field it names;
oversized bodies (413, before parsing); nothing half-written."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from app.db.models import AxleboxRecording, Profile, Reprofiling, Wheel, WheelHealth
from tests.app.helpers import form, profile_csv, recording_csv

URL = "/api/v1/profiles"
REC_URL = "/api/v1/axlebox-recordings"
GOOD = profile_csv(20, 10.0)


def _nothing_stored(app):
    with app.state.sessionmaker() as s:
        for model in (Wheel, Profile, AxleboxRecording, WheelHealth, Reprofiling):
            assert s.scalar(select(func.count()).select_from(model)) == 0, model.__name__


def _problem(r, status: int, field: str):
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert {"type", "title", "status", "detail", "errors"} <= set(body)
    assert body["status"] == status
    fields = [e["field"] for e in body["errors"]]
    assert field in fields, fields
    return body


MULTIPART_CASES = {
    "trainset missing": (GOOD, form(trainset=None), 422, "trainset"),
    "trainset with a slash": (GOOD, form(trainset="CR/400"), 422, "trainset"),
    "car not an integer": (GOOD, form(car="one"), 422, "car"),
    "car negative": (GOOD, form(car=-1), 422, "car"),
    "axle missing": (GOOD, form(axle=None), 422, "axle"),
    "side not L or R": (GOOD, form(side="X"), 422, "side"),
    "measured_at not a date": (GOOD, form(measured_at="yesterday"), 422, "measured_at"),
    "measured_at without zone": (GOOD, form(measured_at="2026-12-01T08:00:00"), 422, "measured_at"),
    "mileage negative": (GOOD, form(mileage_km=-5), 422, "mileage_km"),
    "mileage not a number": (GOOD, form(mileage_km="far"), 422, "mileage_km"),
    "mileage NaN": (GOOD, form(mileage_km="nan"), 422, "mileage_km"),
    "radius out of range": (GOOD, form(radius_m=5), 422, "radius_m"),
    "unknown field": (GOOD, form(colour="red"), 422, "colour"),
    "file missing": (None, form(), 422, "file"),
    "file empty": (b"", form(), 422, "file"),
    "fmt unknown": (GOOD, form(fmt="xls"), 422, "fmt"),
    "csv value not a number": (
        b"position_mm,radius_deviation_um\n0,1\n1,abc\n" + b"2,1\n" * 100, form(), 422,
        "radius_deviation_um",
    ),
    "csv missing column": (b"position_mm\n" + b"1\n" * 200, form(), 422, "radius_deviation_um"),
    "too few samples": (b"position_mm,radius_deviation_um\n0,1\n1,2\n", form(), 422,
                        "radius_deviation_um"),
    # the core's minimum is 16 samples: 15 is the last refused count
    "15 samples": (b"position_mm,radius_deviation_um\n"
                   + b"".join(b"%d,%d\n" % (i, i % 3) for i in range(15)), form(), 422,
                   "radius_deviation_um"),
}  # fmt: skip


def _send(client, auth, data, fields, url=URL):
    fields = {k: v for k, v in fields.items() if v != "None"}
    if data is None:  # multipart without a file part, built by hand
        headers = auth("uploader") | {"content-type": _boundary_ct()}
        return client.post(url, content=_multipart(fields), headers=headers)
    return client.post(url, data=fields, files={"file": ("p.csv", data)}, headers=auth("uploader"))


def _boundary_ct() -> str:
    return "multipart/form-data; boundary=xyzzy"


def _multipart(fields: dict[str, str]) -> bytes:
    parts = [
        f'--xyzzy\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'
        for k, v in fields.items()
    ]
    return ("".join(parts) + "--xyzzy--\r\n").encode()


@pytest.mark.parametrize("case", list(MULTIPART_CASES), ids=list(MULTIPART_CASES))
def test_malformed_profile_upload(client, auth, app, case):
    data, fields, status, field = MULTIPART_CASES[case]
    _problem(_send(client, auth, data, fields), status, field)
    _nothing_stored(app)


def test_csv_error_names_the_line(client, auth):
    bad = b"position_mm,radius_deviation_um\n0,1\n1,abc\n" + b"2,1\n" * 100
    body = _problem(_send(client, auth, bad, form()), 422, "radius_deviation_um")
    assert body["errors"][0]["line"] == 3


JSON_CASES = {
    "not JSON": (b"{nope", 422, "body"),
    "not an object": (b"[1, 2]", 422, "body"),
    "samples missing": (b'{"trainset": "T1", "car": 1, "axle": 1, "side": "L", '
                        b'"measured_at": "2026-12-01T00:00:00Z", "mileage_km": 1, '
                        b'"position_mm": [0, 1, 2]}', 422, "radius_deviation_um"),
    "samples not numbers": (b'{"trainset": "T1", "car": 1, "axle": 1, "side": "L", '
                            b'"measured_at": "2026-12-01T00:00:00Z", "mileage_km": 1, '
                            b'"position_mm": [0, 1], "radius_deviation_um": ["a", "b"]}', 422,
                            "radius_deviation_um.0"),
    "side wrong": (b'{"trainset": "T1", "car": 1, "axle": 1, "side": "M", '
                   b'"measured_at": "2026-12-01T00:00:00Z", "mileage_km": 1, '
                   b'"position_mm": [0], "radius_deviation_um": [0]}', 422, "side"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(JSON_CASES), ids=list(JSON_CASES))
def test_malformed_json_profile(client, auth, app, case):
    raw, status, field = JSON_CASES[case]
    r = client.post(
        URL, content=raw, headers=auth("uploader") | {"content-type": "application/json"}
    )
    _problem(r, status, field)
    _nothing_stored(app)


def test_unsupported_content_type(client, auth, app):
    r = client.post(URL, content=GOOD, headers=auth("uploader") | {"content-type": "text/csv"})
    _problem(r, 415, "content-type")
    _nothing_stored(app)


REC_CASES = {
    "no acceleration column": (b"time_s,speed_kmh\n" + b"0,1\n" * 10, {}, 422, "accel"),
    "unit contradicts column": (recording_csv(), {"unit": "m/s2"}, 422, "accel_g"),
    "sample rate not a number": (recording_csv(), {"sample_rate_hz": "fast"}, 422,
                                 "sample_rate_hz"),
    "fmt unknown": (recording_csv(), {"fmt": "wav"}, 422, "fmt"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(REC_CASES), ids=list(REC_CASES))
def test_malformed_recording_upload(client, auth, app, case):
    data, extra, status, field = REC_CASES[case]
    r = client.post(REC_URL, files={"file": ("a.csv", data)}, data=form(**extra),
                    headers=auth("uploader"))  # fmt: skip
    _problem(r, status, field)
    _nothing_stored(app)


def test_recording_json_needs_one_acceleration(client, auth, app):
    doc = form() | {"car": 1, "axle": 4, "mileage_km": 1.0, "sample_rate_hz": 1000.0}
    doc |= {"accel_g": [0.0] * 10, "accel_m_s2": [0.0] * 10}
    _problem(client.post(REC_URL, json=doc, headers=auth("uploader")), 422, "accel_m_s2")
    _nothing_stored(app)


def test_oversized_upload_by_content_length(client, auth, app, settings):
    big = b"0" * (settings.max_upload_bytes + 1)
    r = client.post(URL, files={"file": ("p.csv", big)}, data=form(), headers=auth("uploader"))
    _problem(r, 413, "file")
    _nothing_stored(app)


def test_oversized_upload_streamed_without_length(client, auth, app, settings):
    """A chunked body (no Content-Length) is counted while it streams and cut at the limit."""
    chunk = b"position_mm,radius_deviation_um\n" + b"1.0,2.0\n" * 8192

    def body():
        sent = 0
        while sent <= settings.max_upload_bytes:
            yield chunk
            sent += len(chunk)

    headers = auth("uploader") | {"content-type": "application/json"}
    r = client.post(URL, content=body(), headers=headers)
    assert "content-length" not in {k.lower() for k in r.request.headers}
    _problem(r, 413, "file")
    _nothing_stored(app)


def test_reprofiling_bad_input(client, auth, app):
    url = "/api/v1/wheels/CR400-0101.1.4.L/reprofilings"
    h = auth("uploader")
    _problem(client.post(url, json={"mileage_km": 1}, headers=h), 422, "done_at")
    _problem(client.post(url, json={"done_at": "2026-01-01T00:00:00", "mileage_km": 1},
                         headers=h), 422, "done_at")  # fmt: skip
    _problem(client.post(url, json={"done_at": "2026-01-01T00:00:00Z", "mileage_km": -1},
                         headers=h), 422, "mileage_km")  # fmt: skip
    bad_key = "/api/v1/wheels/nonsense/reprofilings"
    _problem(client.post(bad_key, json={"done_at": "2026-01-01T00:00:00Z", "mileage_km": 1},
                         headers=h), 404, "key")  # fmt: skip
    _nothing_stored(app)
