"""Service hardening (issue 11, defects 5, 9, 11): user input that used to give a 500 is a 422
naming the field with nothing stored; a 5xx never breaks a keep-alive connection; storage
failures are 503 with a problem body; readiness checks writability; a start-up failure is
one line; HEAD on the probes; revoked keys are refused by every worker within the bound."""

from __future__ import annotations

import io
import os
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from sqlalchemy import func, select

from tests.app.helpers import form, profile_csv, recording_csv

REPO = Path(__file__).resolve().parents[2]
WHEEL = "/api/v1/wheels/CR400-0101.1.4.L"
#: deeper than the interpreter's recursion limit: json.loads raised RecursionError (a 500)
DEEP = "[" * 100_000 + "]" * 100_000


def row_counts(app) -> dict[str, int]:
    from app.db.base import Base

    with app.state.sessionmaker() as session:
        return {
            t.name: session.scalar(select(func.count()).select_from(t))
            for t in Base.metadata.sorted_tables
        }


def _parquet(metadata: str) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    n = 12_000
    t = pa.table(
        {
            "time_s": np.arange(n) / 2000.0,
            "accel_g": np.sin(np.arange(n) * 0.47),
            "speed_kmh": np.full(n, 200.0),
        }
    ).replace_schema_metadata({"wheelpoly": metadata})
    buf = io.BytesIO()
    pq.write_table(t, buf)
    return buf.getvalue()


def _raw_multipart(fields: dict[str, str], filename: str, data: bytes) -> dict:
    b = "wpboundary7d1c"
    parts = [
        f'--{b}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
        for k, v in fields.items()
    ]
    head = f'--{b}\r\nContent-Disposition: form-data; name="file"; filename="{filename}"\r\n'
    parts.append(head.encode() + b"Content-Type: text/csv\r\n\r\n" + data + b"\r\n")
    body = b"".join(parts) + f"--{b}--\r\n".encode()
    return {"content": body, "headers": {"Content-Type": f"multipart/form-data; boundary={b}"}}


def _cases():
    """(name, method, path, request kwargs, field named in the 422)."""
    prof = ("p.csv", profile_csv())
    return [
        (
            "done_at in year 0001 (+01:00 overflows in UTC)",
            f"{WHEEL}/reprofilings",
            {"json": {"done_at": "0001-01-01T00:00:00+01:00", "mileage_km": 1000}},
            "done_at",
        ),
        (
            "measured_at 9999-12-31 (-05:00 overflows in UTC)",
            "/api/v1/profiles",
            {"data": form(measured_at="9999-12-31T23:59:59-05:00"), "files": {"file": prof}},
            "measured_at",
        ),
        (
            "JSON body nested 100 000 deep",
            "/api/v1/profiles",
            {
                "content": b'{"position_mm": ' + DEEP.encode() + b"}",
                "headers": {"Content-Type": "application/json"},
            },
            "body",
        ),
        (
            ".json file nested 100 000 deep",
            "/api/v1/profiles",
            {"data": form(), "files": {"file": ("p.json", b'{"a": ' + DEEP.encode() + b"}")}},
            "file",
        ),
        (
            "CSV '# a=' metadata nested 100 000 deep",
            "/api/v1/profiles",
            {
                "data": form(),
                "files": {"file": ("p.csv", b"# a=" + DEEP.encode() + b"\n" + profile_csv())},
            },
            "a",
        ),
        (
            "CSV '# a=' metadata nested 40 deep (below the recursion limit, above the bound)",
            "/api/v1/profiles",
            {
                "data": form(),
                "files": {"file": ("p.csv", b"# a=" + b"[" * 40 + b"]" * 40 + b"\n" + prof[1])},
            },
            "a",
        ),
        (
            "Parquet metadata nested 100 000 deep",
            "/api/v1/axlebox-recordings",
            {"data": form(), "files": {"file": ("r.parquet", _parquet('{"a": ' + DEEP + "}"))}},
            "wheelpoly",
        ),
        (
            "NUL in the device form field",
            "/api/v1/profiles",
            {"data": form(device="dev\x00ice"), "files": {"file": prof}},
            "device",
        ),
        (
            "NUL in a re-profiling note",
            f"{WHEEL}/reprofilings",
            {"json": {"done_at": "2026-01-01T00:00:00Z", "mileage_km": 1, "note": "a\x00b"}},
            "note",
        ),
        (
            "NUL in a CSV metadata value",
            "/api/v1/axlebox-recordings",
            {
                "data": form(),
                "files": {"file": ("r.csv", b"# operator: a\x00b\n" + recording_csv())},
            },
            "metadata.operator",
        ),
        (
            "NUL in the file name (raw multipart: clients percent-encode it)",
            "/api/v1/profiles",
            _raw_multipart(form(), "p\x00.csv", profile_csv()),
            "filename",
        ),
        (
            "NUL in a key name",
            "/api/v1/keys",
            {"json": {"role": "reader", "name": "a\x00b"}},
            "name",
        ),
    ]


CASES = _cases()


@pytest.mark.parametrize("name,path,kwargs,field", CASES, ids=[c[0] for c in CASES])
def test_former_500s_are_422_naming_the_field(client, app, auth, name, path, kwargs, field):
    before = row_counts(app)
    r = client.post(path, headers={**auth("admin"), **kwargs.pop("headers", {})}, **kwargs)
    assert r.status_code == 422, (name, r.status_code, r.text[:300])
    assert r.headers["content-type"].startswith("application/problem+json")
    fields = [e["field"] for e in r.json()["errors"]]
    assert field in fields, (name, fields)
    assert row_counts(app) == before


def test_utc_datetime_bounds_and_conversion():
    from datetime import UTC, datetime, timedelta, timezone

    from pydantic import TypeAdapter, ValidationError

    from app.schemas.types import MAX_DATETIME, MIN_DATETIME, UtcDatetime

    ta = TypeAdapter(UtcDatetime)
    # 08:00+08:00 is 00:00 UTC
    assert ta.validate_python("2026-12-01T08:00:00+08:00") == datetime(2026, 12, 1, tzinfo=UTC)
    assert ta.validate_python(MIN_DATETIME) == MIN_DATETIME
    with pytest.raises(ValidationError):
        ta.validate_python(MAX_DATETIME)  # half-open
    with pytest.raises(ValidationError):
        ta.validate_python(MIN_DATETIME - timedelta(microseconds=1))
    with pytest.raises(ValidationError):  # naive
        ta.validate_python("2026-12-01T08:00:00")
    with pytest.raises(ValidationError):  # overflow on conversion
        ta.validate_python(datetime(1, 1, 1, tzinfo=timezone(timedelta(hours=1))))


def test_json_depth_bound():
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.formats._jsontext import MAX_JSON_DEPTH, json_depth, loads_bounded

    assert json_depth(1) == 0 and json_depth([]) == 1 and json_depth({"a": [[1], 2]}) == 3
    ok = "[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH
    assert json_depth(loads_bounded(ok, field="x")) == MAX_JSON_DEPTH
    for deep in (MAX_JSON_DEPTH + 1, 100_000):
        with pytest.raises(InvalidInput) as exc:
            loads_bounded("[" * deep + "]" * deep, field="x")
        assert exc.value.field == "x"
    # a long flat list is cheap and fine
    assert loads_bounded("[" + ",".join(["1.5"] * 100_000) + "]", field="x")[-1] == 1.5


# --- 5xx paths keep the connection ------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def live(app):
    """*app* under a real uvicorn on 127.0.0.1 (routes may be added before the start)."""
    import uvicorn

    port = _free_port()
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_level="critical", lifespan="on")
    )

    def start():
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        deadline = time.monotonic() + 30
        while not server.started:
            assert time.monotonic() < deadline and thread.is_alive(), "uvicorn did not start"
            time.sleep(0.05)
        return f"http://127.0.0.1:{port}", thread

    started = []
    try:
        yield lambda: started.append(start()) or started[-1][0]
    finally:
        server.should_exit = True
        for _, thread in started:
            thread.join(10)


def _local_port(response: httpx.Response) -> int:
    return response.extensions["network_stream"].get_extra_info("client_addr")[1]


def test_a_5xx_keeps_the_keep_alive_connection(app, live):
    def boom():
        raise RuntimeError("a bug")

    def readonly():
        raise sqlite3.OperationalError("attempt to write a readonly database")

    async def boom_after_reading(request):
        await request.body()
        raise ZeroDivisionError

    app.add_api_route("/test/boom", boom)
    app.add_api_route("/test/readonly", readonly)
    app.router.add_route("/test/boom-body", boom_after_reading, methods=["POST"])
    base = live()
    with httpx.Client(base_url=base, timeout=10) as http:
        first = http.get("/healthz")
        port = _local_port(first)
        for method, path, status in (
            ("GET", "/test/boom", 500),
            ("GET", "/test/readonly", 503),
            ("POST", "/test/boom-body", 500),
        ):
            r = http.request(method, path, content=b"x" * 10 if method == "POST" else None)
            assert r.status_code == status, path
            assert r.headers["content-type"].startswith("application/problem+json")
            assert r.json()["status"] == status
            assert "connection" not in r.headers  # kept alive, not closed
            again = http.get("/healthz")
            assert again.status_code == 200
            # the next request went over the same TCP connection
            assert _local_port(again) == port, path
        assert http.get("/test/readonly").json()["errors"][0]["field"] == "database"


# --- storage failures: 503 and readiness ------------------------------------------------


def test_storage_cause_classifies_driver_errors():
    from sqlalchemy.exc import IntegrityError, OperationalError

    from app.core.errors import storage_cause, unexpected_problem

    def wrapped(orig):
        return OperationalError("stmt", {}, orig)

    for msg in (
        "attempt to write a readonly database",
        "database or disk is full",
        "disk I/O error",
        "database disk image is malformed",
        "file is not a database",
    ):
        assert storage_cause(wrapped(sqlite3.OperationalError(msg))) == msg
        assert unexpected_problem(wrapped(sqlite3.OperationalError(msg))).status == 503
    assert storage_cause(OSError(28, "No space left on device")).endswith("(ENOSPC)")
    dup = IntegrityError("stmt", {}, sqlite3.IntegrityError("UNIQUE constraint failed"))
    assert storage_cause(dup) is None
    assert unexpected_problem(ValueError("bug")).status == 500

    class PgError(Exception):
        def __init__(self, code):
            super().__init__("could not extend file: No space left on device")
            self.sqlstate = code

    assert "53100" in storage_cause(wrapped(PgError("53100")))
    assert "25006" in storage_cause(wrapped(PgError("25006")))
    assert storage_cause(wrapped(PgError("23505"))) is None
    # a deadlock or serialization failure: 503, send again at once (nothing was stored)
    for code in ("40P01", "40001"):
        p = unexpected_problem(wrapped(PgError(code)))
        assert p.status == 503 and p.headers["Retry-After"] == "1" and code in p.detail
    assert unexpected_problem(wrapped(PgError("23505"))).status == 500


def _sqlite_db(tmp_path, db_url) -> Path:
    if not db_url.startswith("sqlite"):
        pytest.skip("file-level faults are a SQLite matter")
    from app.db.migrate import upgrade

    path = tmp_path / "w.db"
    upgrade(f"sqlite:///{path}")
    return path


def test_read_only_database_503_and_not_ready(db_url, tmp_path):
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app
    from app.services.keys import create_key

    path = _sqlite_db(tmp_path, db_url)
    rw = create_app(Settings(database_url=f"sqlite:///{path}", data_dir=tmp_path))
    with rw.state.sessionmaker() as session:
        key = create_key(session, "uploader")
    with TestClient(rw) as c:
        assert c.get("/readyz").status_code == 200
        assert c.head("/readyz").status_code == 200
    rw.state.engine.dispose()
    # the same file opened read-only (as a read-only mount or file would behave)
    url = f"sqlite:///file:{path}?mode=ro&uri=true"
    ro = create_app(Settings(database_url=url, data_dir=tmp_path, migrate_on_startup=False))
    with TestClient(ro) as c:
        r = c.get("/readyz")
        assert r.status_code == 503
        assert r.headers["content-type"].startswith("application/problem+json")
        assert "readonly" in r.json()["detail"]
        assert r.json()["errors"][0]["field"] == "database"
        # reads still work; a write is a 503 problem, not a generic 500
        h = {"X-API-Key": key}
        assert c.get("/api/v1/wheels", headers=h).status_code == 200
        w = c.post(
            f"{WHEEL}/reprofilings",
            headers=h,
            json={"done_at": "2026-01-01T00:00:00Z", "mileage_km": 1000},
        )
        assert w.status_code == 503, w.text
        assert w.json()["errors"][0]["field"] == "database"
        assert w.headers["retry-after"]
    ro.state.engine.dispose()


def test_readiness_full_disk_and_corrupted_file(db_url, tmp_path):
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app

    path = _sqlite_db(tmp_path, db_url)
    url = f"sqlite:///{path}"
    # "disk full": less free space than the threshold
    full = create_app(Settings(database_url=url, data_dir=tmp_path, readiness_min_free_bytes=2**62))
    with TestClient(full) as c:
        r = c.get("/readyz")
        assert r.status_code == 503 and "bytes free" in r.json()["detail"]
    full.state.engine.dispose()
    # a corrupted first page: not a database any more
    ok = create_app(Settings(database_url=url, data_dir=tmp_path))
    with TestClient(ok) as c:
        assert c.get("/readyz").status_code == 200
        # the file is corrupted while the service runs (new connections see it)
        ok.state.engine.dispose()
        raw = bytearray(path.read_bytes())
        raw[:100] = b"\xa5" * 100
        path.write_bytes(bytes(raw))
        for suffix in ("-wal", "-shm"):
            Path(str(path) + suffix).unlink(missing_ok=True)
        r = c.get("/readyz")
        assert r.status_code == 503
        assert "not a database" in r.json()["detail"]
        assert r.json()["errors"][0]["field"] == "database"
    ok.state.engine.dispose()


def test_quick_check_finds_a_corrupted_page(db_url, tmp_path):
    from app.db.session import make_engine, sqlite_quick_check

    path = _sqlite_db(tmp_path, db_url)
    engine = make_engine(f"sqlite:///{path}")
    with engine.begin() as conn:
        conn.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
    assert sqlite_quick_check(engine) is None
    engine.dispose()
    raw = bytearray(path.read_bytes())
    page = 4096
    assert len(raw) >= 4 * page
    raw[2 * page : 3 * page] = b"\xa5" * page  # a b-tree page of the schema
    path.write_bytes(bytes(raw))
    engine = make_engine(f"sqlite:///{path}")
    assert sqlite_quick_check(engine) is not None
    engine.dispose()


def test_startup_failure_is_one_line_naming_the_database(db_url, tmp_path):
    path = tmp_path / "empty.db"
    sqlite3.connect(path).close()
    url = f"sqlite:///file:{path}?mode=ro&uri=true"
    env = dict(
        os.environ,
        WHEELPOLY_DATABASE_URL=url,
        WHEELPOLY_DATA_DIR=str(tmp_path),
        PYTHONPATH=str(REPO),
    )
    cmd = [sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory",
           "--port", str(_free_port())]  # fmt: skip
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    text = out.stdout + out.stderr
    assert "Traceback" not in text, text[-2000:]
    lines = [ln for ln in text.splitlines() if "wheelpoly cannot start" in ln]
    assert len(lines) >= 1, text[-2000:]
    assert str(path) in lines[0] and "readonly database" in lines[0]
    assert len(text.splitlines()) <= 10, text


# --- D11: HEAD, constant-time comparison, revocation bound ------------------------------


def test_head_on_probes_and_dashboard(client):
    for path in ("/healthz", "/readyz", "/dashboard", "/dashboard/wheels/CR400-0101.1.1.L"):
        r = client.head(path)
        assert r.status_code == 200, path
        assert r.content == b""


def test_key_comparison_uses_the_constant_time_helper(client, keys, monkeypatch):
    import app.api.deps as deps

    calls = []
    real = deps.same_hash
    monkeypatch.setattr(deps, "same_hash", lambda a, b: calls.append((a, b)) or real(a, b))
    r = client.get("/api/v1/wheels", headers={"X-API-Key": keys["reader"]})
    assert r.status_code == 200
    assert calls and calls[0][0] == calls[0][1]


def test_revoked_key_refused_by_every_worker_within_key_cache_s(settings, tmp_path):
    """Two apps on one database stand for two workers: B has the key cached when A revokes
    it; B refuses it within ``key_cache_s`` (here 0.5 s) and not before A's commit."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.services.keys import create_key

    s = settings.model_copy(update={"key_cache_s": 0.5})
    a, b = create_app(s), create_app(s)
    try:
        with TestClient(a) as ca, TestClient(b) as cb:
            with a.state.sessionmaker() as session:
                admin = create_key(session, "admin")
                reader = create_key(session, "reader")
            h = {"X-API-Key": reader}
            assert cb.get("/api/v1/wheels", headers=h).status_code == 200  # cached in B
            # B cached the key during that request: its entry lives until t_cached + ttl at most
            t_cached = time.monotonic()
            key_id = next(
                k["id"]
                for k in ca.get("/api/v1/keys", headers={"X-API-Key": admin}).json()
                if k["role"] == "reader"
            )
            assert ca.delete(f"/api/v1/keys/{key_id}", headers={"X-API-Key": admin}).is_success
            assert ca.get("/api/v1/wheels", headers=h).status_code == 401  # A: at once
            # B may admit the key only in requests that start while its cache entry lives;
            # judged by when each request started, not by how long a loaded machine takes
            while True:
                started = time.monotonic()
                if cb.get("/api/v1/wheels", headers=h).status_code == 401:
                    break
                assert started <= t_cached + 0.5, "B admitted the revoked key after key_cache_s"
                time.sleep(0.02)
    finally:
        from tests.app.conftest import _empty_tables

        _empty_tables(a.state.engine)
        a.state.engine.dispose()
        b.state.engine.dispose()
