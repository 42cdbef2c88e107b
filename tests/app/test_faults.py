"""A server killed (SIGKILL) in the middle of a burst of uploads loses nothing it
acknowledged: a real uvicorn subprocess on 127.0.0.1 (a free port), 4 clients sending
distinct profiles, ``kill -9`` after the 6th acknowledgement; then every acknowledged
upload is in the database with its content hash and wheel, and every wheel's stored
health equals the health recomputed from its data. Bounded: at most 24 uploads, 90 s."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
from sqlalchemy import create_engine, select
from sqlalchemy.orm import sessionmaker

from tests.app.helpers import form, profile_csv

ROOT = Path(__file__).resolve().parents[2]
N_UPLOADS = 24
KILL_AFTER = 6


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(db_url: str, port: int, tmp_path) -> subprocess.Popen:
    env = os.environ | {
        "WHEELPOLY_DATABASE_URL": db_url,
        "WHEELPOLY_DATA_DIR": str(tmp_path / "srv"),
        "WHEELPOLY_MIGRATE_ON_STARTUP": "0",
        "WHEELPOLY_AUTH_MODE": "disabled",  # no key rows needed across processes
        "WHEELPOLY_ALLOW_INSECURE_AUTH": "1",
        "PYTHONPATH": str(ROOT),
    }
    cmd = [sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory",
           "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)  # fmt: skip
    # the start-up imports everything request threads need and warms the figures up
    # (app.core.preload): ~10 s on a quiet machine, over 60 s on a loaded 2-core one (a
    # clean-clone CI run beside other work failed here); the test is about kill -9, not speed
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(proc.stderr.read().decode()[-2000:])
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise AssertionError("server did not start within 240 s")


def _clean(engine) -> None:
    from app.db.base import Base

    with engine.begin() as conn:
        for table in reversed(Base.metadata.sorted_tables):
            conn.execute(table.delete())


def test_kill_9_mid_burst_loses_no_acknowledged_upload(db_url, settings, tmp_path):
    from app.db.models import Profile, Wheel, WheelHealth
    from app.services.health import compute_health

    engine = create_engine(db_url)
    _clean(engine)
    port = _free_port()
    proc = _start(db_url, port, tmp_path)
    acked: list[dict] = []
    lock = threading.Lock()
    killed = threading.Event()

    def upload(i: int):
        if killed.is_set():
            return None
        data = profile_csv(20, 5.0 + i, seed=1000 + i)
        fields = form(car=1 + i // 4, axle=1 + i % 4, mileage_km=1000.0 + i)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as c:
                r = c.post("/api/v1/profiles", files={"file": ("p.csv", data)}, data=fields)
        except httpx.HTTPError:
            return None  # the server died under this request: not acknowledged
        if r.status_code in (200, 201):
            with lock:
                acked.append(r.json())
                if len(acked) >= KILL_AFTER and not killed.is_set():
                    killed.set()
                    proc.send_signal(signal.SIGKILL)
        return r.status_code

    try:
        with ThreadPoolExecutor(4) as pool:
            list(pool.map(upload, range(N_UPLOADS)))
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
    assert killed.is_set() and len(acked) >= KILL_AFTER
    Session = sessionmaker(engine)
    try:
        with Session() as s:
            for body in acked:
                p = s.get(Profile, body["id"])
                assert p is not None, body["id"]
                assert p.content_hash == body["content_hash"]
                assert p.wheel.key == body["wheel_key"]
                assert p.mileage_km == body["mileage_km"]
            stored = s.scalars(select(Profile)).all()
            assert len(stored) < N_UPLOADS  # the kill did cut the burst
            for w in s.scalars(select(Wheel)).all():
                h = s.scalar(select(WheelHealth).where(WheelHealth.wheel_id == w.id))
                assert h is not None, w.key  # written in the upload's transaction
                status, reasons = compute_health(s, w, settings)
                assert (h.status, h.reasons) == (status, reasons), w.key
    finally:
        _clean(engine)
        engine.dispose()
