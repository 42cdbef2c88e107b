"""The Dask scheduler's outages (issue 16, item 14): a wrong address neither stops the
service nor blames the database — jobs wait queued and ``/readyz`` names the scheduler; a
job whose tasks are lost to an outage goes back to the queue with its finished wheels kept;
after the scheduler restarts the runner reconnects (no more "Client is closed")."""

from __future__ import annotations

import socket
from concurrent.futures import Future

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from app.db.models import ForecastJob, ForecastResult
from tests.app.fleet_helpers import TRAINSET, load_fleet
from tests.app.helpers import wait_for

distributed = pytest.importorskip("distributed")
pytestmark = pytest.mark.committed  # runner threads read and write through their own sessions


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _app(settings, **overrides):
    from app.main import create_app

    return create_app(settings.model_copy(update={"migrate_on_startup": False, **overrides}))


_wait = wait_for


def test_wrong_scheduler_address_names_the_scheduler(app, settings, keys):
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    service = _app(settings, dask_scheduler=address, dask_connect_timeout_s=1.0)
    wheels = load_fleet(service.state.sessionmaker, settings)[:2]
    try:
        with TestClient(service) as c:  # starts (it used to exit after 30 s, "database")
            r = c.get("/readyz")
            assert r.status_code == 503
            body = r.json()
            assert "Dask scheduler" in body["detail"] and address in body["detail"]
            assert body["errors"][0]["field"] == "runner"
            assert "database" not in body["detail"]
            job = c.post("/api/v1/forecasts", json={"wheels": wheels, "speed_kmh": 300},
                         headers={"X-API-Key": keys["planner"]})  # fmt: skip
            assert job.status_code == 202, job.text
            jid = job.json()["id"]
            service.state.runner.futures[jid].result(timeout=60)  # the runner looked at it
            got = c.get(f"/api/v1/forecasts/{jid}", headers={"X-API-Key": keys["reader"]})
            assert got.json()["status"] == "queued"  # waits; not failed for the outage
    finally:
        service.state.engine.dispose()


class _Lost(Future):
    """A task future of a scheduler that went away."""

    def __init__(self):
        super().__init__()
        from distributed.client import FutureCancelledError

        self.set_exception(FutureCancelledError("x", reason="scheduler-connection-lost"))


class _OutageExecutor:
    """Runs the first *n_ok* tasks, then loses every task as a dead scheduler does."""

    local = False
    address = "tcp://scheduler.test:8786"

    def __init__(self, n_ok: int):
        from app.jobs.runner import ThreadExecutor

        self.inner = ThreadExecutor(1)
        self.n_ok = n_ok
        self.down = False

    def submit(self, fn, *args):
        if self.n_ok > 0:
            self.n_ok -= 1
            return self.inner.submit(fn, *args)
        self.down = True
        return _Lost()

    def as_completed(self, futures, timeout):
        # the tasks that ran finish first; the lost ones error when the outage is noticed
        yield from self.inner.as_completed([f for f in futures if not isinstance(f, _Lost)],
                                           timeout)  # fmt: skip
        yield from (f for f in futures if isinstance(f, _Lost))

    def lost(self, exc):
        return self.down

    def shutdown(self):
        self.inner.shutdown()


def test_a_job_lost_to_an_outage_is_requeued_and_resumes(app, settings):
    from app.jobs.runner import InlineRunner, ThreadExecutor

    factory = app.state.sessionmaker
    load_fleet(factory, settings)
    with factory() as s:
        job = ForecastJob(request={"trainset": TRAINSET, "speed_kmh": 300.0}, status="queued")
        s.add(job)
        s.commit()
        jid = job.id
    # the 4 held-out-records tasks (16 wheels each) and 3 of the 16 bogie tasks ran before
    # the outage
    outage = _OutageExecutor(n_ok=4 + 3)
    runner = InlineRunner(factory, settings=settings)
    runner.use_executor(outage)  # both lanes (this 64-wheel screening is a small job)
    try:
        runner.submit(jid)
        runner.futures[jid].result(timeout=120)
        with factory() as s:
            row = s.get(ForecastJob, jid)
            kept = s.scalars(select(ForecastResult).where(ForecastResult.job_id == jid)).all()
            assert row.status == "queued" and row.lease_owner is None
            assert "scheduler" in row.error and "finished wheels are kept" in row.error
            assert row.attempts == 0  # the outage is not counted as an interruption
            assert len(kept) == 12 and all(r.error is None for r in kept)  # 3 bogies x 4
        # the scheduler is back: the next sweep runs the job to the end, resuming
        healthy = ThreadExecutor(2)
        runner.use_executor(healthy)
        runner.sweep()
        runner.futures[jid].result(timeout=120)
        with factory() as s:
            row = s.get(ForecastJob, jid)
            results = s.scalars(select(ForecastResult).where(ForecastResult.job_id == jid)).all()
            assert row.status == "succeeded", row.error
            assert len(results) == 64 and len({r.wheel_id for r in results}) == 64
            assert all(r.error is None for r in results)
    finally:
        runner.shutdown()
        outage.shutdown()


def test_the_runner_reconnects_after_the_scheduler_restarts(app, settings, keys):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"

    def cluster():
        return distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, scheduler_port=port,
            dashboard_address=None, silence_logs=50,
        )  # fmt: skip

    first = cluster()
    service = _app(settings, dask_scheduler=address, dask_connect_timeout_s=2.0)
    h = {"X-API-Key": keys["planner"]}
    factory = service.state.sessionmaker
    wheels = load_fleet(factory, settings)[:4]
    second = None
    try:
        with TestClient(service) as c:

            def run_job():
                r = c.post(
                    "/api/v1/forecasts", json={"wheels": wheels, "speed_kmh": 300}, headers=h
                )
                assert r.status_code == 202, r.text
                loc = r.headers["Location"]
                return _wait(
                    lambda: (
                        (j := c.get(loc, headers=h).json())["status"] not in ("queued", "running")
                        and j
                    ),
                    "the job to end",
                )

            assert c.get("/readyz").json()["runner"] == "dask"
            assert run_job()["status"] == "succeeded"
            first.close()
            r = _wait(lambda: (x := c.get("/readyz")).status_code == 503 and x, "readiness 503")
            assert "Dask scheduler" in r.json()["detail"]
            second = cluster()  # the scheduler restarts on the same address
            _wait(lambda: c.get("/readyz").status_code == 200, "the reconnection")
            job = run_job()
            assert job["status"] == "succeeded", job.get("error")  # not "Client is closed"
    finally:
        service.state.engine.dispose()
        for cl in (first, second):
            if cl is not None:
                cl.close()
