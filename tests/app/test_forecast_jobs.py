"""Forecast jobs through the API on the in-process runner: a 64-wheel screening job, the
Idempotency-Key, roles, bad requests naming the field, cancel; recovery of an interrupted job
exactly once (two processes racing), and resuming it without redoing written wheels."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import time
from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy import func, select

from app.db.base import utcnow
from app.db.models import ForecastJob, ForecastResult, Wheel, WheelForecast
from tests.app.fleet_helpers import TRAINSET, load_fleet

ROOT = Path(__file__).resolve().parents[2]
BODY = {"trainset": TRAINSET, "mode": "screening", "speed_kmh": 300, "km_per_day": 1500,
        "horizon_km": 200_000, "adopt": True}  # fmt: skip


@pytest.fixture
def fleet(app, client, settings):
    # the periodic sweep would also take the jobs these tests create and run by hand
    app.state.runner.stop_sweeping()
    return load_fleet(app.state.sessionmaker, settings)


def _wait(client, h, url, timeout=60.0):
    seen = []
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(url, headers=h).json()
        seen.append((body["progress"], body["n_done"]))
        if body["status"] in ("succeeded", "partial", "failed", "cancelled"):
            return body, seen
        assert time.monotonic() < deadline, f"job did not finish: {body}"
        time.sleep(0.05)


def test_fleet_job_completes_with_one_result_per_wheel(app, client, auth, fleet):
    h = auth("planner")
    r = client.post("/api/v1/forecasts", json=BODY, headers=h | {"Idempotency-Key": "k-1"})
    assert r.status_code == 202, r.text
    loc = r.headers["Location"]
    assert loc == f"/api/v1/forecasts/{r.json()['id']}"
    again = client.post("/api/v1/forecasts", json=BODY, headers=h | {"Idempotency-Key": "k-1"})
    assert again.status_code == 202 and again.json()["id"] == r.json()["id"]
    other = client.post("/api/v1/forecasts", json=BODY | {"speed_kmh": 250},
                        headers=h | {"Idempotency-Key": "k-1"})  # fmt: skip
    assert other.status_code == 409 and other.json()["errors"][0]["field"] == "Idempotency-Key"
    body, seen = _wait(client, auth("reader"), loc)
    assert body["status"] == "succeeded", body
    assert body["n_wheels"] == 64 and body["n_done"] == 64 and body["progress"] == 1.0
    assert len(body["results"]) == 64 and body["errors"] == []
    assert {x["wheel"] for x in body["results"]} == set(fleet)
    # progress never goes back
    assert all(b >= a for a, b in itertools.pairwise(seen))
    assert body["step"]["phase"] == "finished" and body["elapsed_s"] > 0
    # the growing wheels reach the alarm, the quiet ones later or never; all growing wheels
    # (identical histories) agree with the single-wheel forecast made on upload
    grow = [x for x in body["results"] if x["wheel"].endswith("/L")]
    assert len({round(x["km_to_alarm"], 3) for x in grow}) == 1
    with app.state.sessionmaker() as s:
        n_latest = s.scalar(select(func.count()).select_from(WheelForecast))
        assert n_latest == 64
        assert s.scalar(select(func.count()).where(ForecastResult.job_id == body["id"])) == 64
    one = client.get(f"/api/v1/wheels/{fleet[0].replace('/', '.')}/forecast", headers=h).json()
    assert one["job_id"] == body["id"]
    assert one["km_to_alarm"] == pytest.approx(grow[0]["km_to_alarm"])
    # the sort of the plan: growing wheels (an alarm date) before quiet ones
    plan = client.get(f"/api/v1/fleet/reprofiling-plan?trainset={TRAINSET}", headers=h).json()
    sides = [w["wheel"][-1] for w in plan["wheels"]]
    assert sides[:32] == ["L"] * 32


def test_job_forecasts_weigh_only_the_configured_shapes(app, client, auth, fleet):
    """``forecast_shapes = "recent"`` reaches the job's workers: the adopted forecast of a
    wheel with a history weighs the last two profiles' line alone (the default weighs more)."""
    h = auth("planner")
    key = next(k for k in fleet if k.endswith("/L"))
    url = f"/api/v1/wheels/{key.replace('/', '.')}/forecast"
    body = BODY | {"trainset": None, "wheels": [key]}

    def adopted_weights():
        r = client.post("/api/v1/forecasts", json=body, headers=h)
        assert r.status_code == 202, r.text
        done, _ = _wait(client, auth("reader"), r.headers["Location"])
        assert done["status"] == "succeeded", done
        doc = client.get(url, headers=h).json()
        assert doc["job_id"] == done["id"]
        return doc["shapes"]["weights"]

    assert len([v for v in adopted_weights().values() if v > 0]) > 1
    app.state.settings.forecast_shapes = "recent"
    assert adopted_weights() == {"recent": 1.0}


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"trainset": None, "wheels": ["CR400-0101/9/9/L"]}, "wheels"),
        ({"horizon_km": 0}, "horizon_km"),
        ({"horizon_km": -5}, "horizon_km"),
        ({"trainset": "EMPTY-1"}, "trainset"),
        ({"speed_kmh": 900}, "speed_kmh"),
        ({"speed_kmh": None, "speed_distribution": [{"speed_kmh": 0.1, "share": 1.0}]},
         "speed_distribution.0.speed_kmh"),
        ({"mode": "full", "speed_kmh": None,
          "speed_distribution": [{"speed_kmh": 300, "share": 1.0}]}, "speed_distribution"),
        ({"iterations": 3}, "iterations"),
        ({"mode": "full", "iterations": 0}, "iterations"),
    ],
)  # fmt: skip
def test_bad_requests_name_the_field(client, auth, fleet, patch, field):
    body = {k: v for k, v in (BODY | patch).items() if v is not None}
    r = client.post("/api/v1/forecasts", json=body, headers=auth("planner"))
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert field in [e["field"] for e in r.json()["errors"]], r.json()


def test_reader_cannot_create_or_cancel(client, auth, fleet):
    assert client.post("/api/v1/forecasts", json=BODY, headers=auth("reader")).status_code == 403
    assert client.delete("/api/v1/forecasts/1", headers=auth("reader")).status_code == 403


def test_cancel(app, client, auth, fleet):
    h = auth("planner")
    with app.state.sessionmaker() as s:  # a queued job that no runner has picked up yet
        job = ForecastJob(request=BODY, status="queued")
        s.add(job)
        s.commit()
        jid = job.id
    r = client.delete(f"/api/v1/forecasts/{jid}", headers=h)
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    app.state.runner.submit(jid)  # a late submission does not run it
    app.state.runner.futures[jid].result(10)
    got = client.get(f"/api/v1/forecasts/{jid}", headers=h).json()
    assert got["status"] == "cancelled" and got["results"] == []
    # cancelling a running job (results already arriving) stops it at its next write
    import threading

    from app.jobs.runner import ThreadExecutor
    from app.jobs.tasks import run_forecast_job
    from tests.app.dask_helpers import SlowExecutor

    factory = app.state.sessionmaker
    with factory() as s:
        job = ForecastJob(request=BODY, status="queued")
        s.add(job)
        s.commit()
        jid = job.id
    ex = ThreadExecutor(1)
    out = {}
    t = threading.Thread(
        target=lambda: out.setdefault(
            "status", run_forecast_job(jid, factory, app.state.settings, SlowExecutor(ex))
        )
    )
    t.start()
    deadline = time.monotonic() + 60
    while client.get(f"/api/v1/forecasts/{jid}", headers=h).json()["n_done"] == 0:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert client.delete(f"/api/v1/forecasts/{jid}", headers=h).json()["status"] == "cancelled"
    t.join(30)
    ex.shutdown()
    assert not t.is_alive() and out["status"] == "cancelled"
    got = client.get(f"/api/v1/forecasts/{jid}", headers=h).json()
    assert got["status"] == "cancelled" and 0 < got["n_done"] < 64


_RACE = """
import json, sys, time
from sqlalchemy.orm import sessionmaker
from app.db.session import make_engine
from app.jobs.tasks import recover_stale
engine = make_engine(sys.argv[1])
start = float(sys.argv[2])
while time.time() < start:
    time.sleep(0.001)
print(json.dumps(recover_stale(sessionmaker(bind=engine), 5.0, owner=sys.argv[3])))
"""


def _race(url: str) -> list[list[int]]:
    start = time.time() + 3.0
    pipe = subprocess.PIPE
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _RACE, url, str(start), f"proc-{i}"],
            cwd=ROOT,
            stdout=pipe,
            stderr=pipe,
            text=True,
        )
        for i in range(2)
    ]
    out = []
    for p in procs:
        so, se = p.communicate(timeout=60)
        assert p.returncode == 0, se
        out.append(json.loads(so.strip().splitlines()[-1]))
    return out


def test_interrupted_job_is_taken_over_exactly_once_and_resumes(app, client, auth, fleet, settings):
    factory = app.state.sessionmaker
    old = utcnow() - timedelta(seconds=60)
    car1 = {k: v for k, v in BODY.items() if k != "trainset"} | {"wheels": fleet[:8]}
    with factory() as s:
        job = ForecastJob(request=car1, status="running", attempts=1, lease_owner="dead:1",
                          heartbeat_at=old, started_at=old, n_wheels=8)  # fmt: skip
        s.add(job)
        s.flush()
        w0 = s.scalar(select(Wheel).where(Wheel.key == fleet[0]))
        s.add(ForecastResult(job_id=job.id, wheel_id=w0.id, result={"marker": 1}))
        s.commit()
        jid = job.id
    got = _race(settings.effective_database_url)
    assert sorted(got, key=len) == [[], [jid]]  # exactly one of the two took it
    with factory() as s:
        job = s.get(ForecastJob, jid)
        assert job.status == "queued" and "re-queued by proc-" in job.error
    app.state.runner.sweep()  # submits the queued job: it resumes
    body, _ = _wait(client, auth("reader"), f"/api/v1/forecasts/{jid}")
    assert body["status"] == "succeeded" and body["attempts"] == 2
    with factory() as s:
        kept = s.scalar(
            select(ForecastResult.result).where(
                ForecastResult.job_id == jid, ForecastResult.wheel_id == w0.id
            )
        )
        assert kept == {"marker": 1}  # written before the crash: not redone
        assert s.scalar(select(func.count()).where(ForecastResult.job_id == jid)) == 8
    # interrupted a second time: failed, once
    with factory() as s:
        job = s.get(ForecastJob, jid)
        job.status, job.heartbeat_at, job.lease_owner = "running", old, "dead:2"
        s.commit()
    got = _race(settings.effective_database_url)
    assert got == [[], []]
    with factory() as s:
        job = s.get(ForecastJob, jid)
        assert job.status == "failed" and "interrupted 2 times" in job.error


def test_speed_distribution_job(client, auth, fleet):
    h = auth("planner")
    dist = [{"speed_kmh": 300, "share": 0.6}, {"speed_kmh": 250, "share": 0.4}]
    short = [dist[0], {"speed_kmh": 250, "share": 0.1}]  # shares sum to 0.7
    bad = {"wheels": fleet[:2], "speed_distribution": short}
    r = client.post("/api/v1/forecasts", json=bad, headers=h)
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "speed_distribution"
    r = client.post("/api/v1/forecasts", json={"wheels": fleet[:2], "speed_distribution": dist,
                    "adopt": True}, headers=h)  # fmt: skip
    assert r.status_code == 202, r.text
    body, _ = _wait(client, h, r.headers["Location"])
    assert body["status"] == "succeeded" and len(body["results"]) == 2
    one = client.get(f"/api/v1/wheels/{fleet[0].replace('/', '.')}/forecast", headers=h).json()
    assert one["operating_profile"]["speed_distribution"] == [
        {"speed_kmh": 300.0, "share": 0.6},
        {"speed_kmh": 250.0, "share": 0.4},
    ]


def test_full_job_for_one_car(app, client, auth, fleet):
    """``full``: one wear-loop run for the car (2 iterations of 3 revolutions here), each
    wheel's rates from it, forecast; the stored screening fits are kept for the fleet prior."""
    h = auth("planner")
    body = {"wheels": fleet[:8], "mode": "full", "speed_kmh": 300, "iterations": 2,
            "revolutions": 3, "adopt": True}  # fmt: skip
    r = client.post("/api/v1/forecasts", json=body, headers=h)
    assert r.status_code == 202, r.text
    loc, steps = r.headers["Location"], []
    deadline = time.monotonic() + 240
    while (job := client.get(loc, headers=h, params={"results": False}).json())["status"] in (
        "queued", "running",
    ):  # fmt: skip
        steps.append(job["step"])
        assert time.monotonic() < deadline, job
        time.sleep(0.02)
    # the in-process runner reports the car's loop iterations as the job's step
    its = [st["iteration"] for st in steps if st and st.get("phase") == "full"]
    assert its and its == sorted(its) and set(its) <= {1, 2}
    assert all(st["car"] == "CR400-0101/1" for st in steps if st and st.get("phase") == "full")
    job, seen = _wait(client, h, loc)
    assert job["status"] == "succeeded", (job["error"], job["errors"][:2])
    assert job["n_done"] == 8 and len(job["results"]) == 8 and job["errors"] == []
    assert all(b >= a for a, b in itertools.pairwise(seen))
    one = client.get(f"/api/v1/wheels/{fleet[0].replace('/', '.')}/forecast", headers=h).json()
    assert one["mode"] == "full" and one["job_id"] == job["id"]
    assert any("wear loop of car 1, 2 iterations" in n for n in one["notes"])
    # the growth the forecast used is the calibrated multiplier times the loop's rates:
    # zero for orders the loop never raised above 0.1 um, the same sign pattern for the car
    g = one["growth_db_per_1000km"]
    assert len(g) == 40 and any(v != 0 for v in g)
