"""A process that serves reads and uploads only (``WHEELPOLY_RUN_JOBS=false``) and one that
runs the jobs (``wheelpoly run-jobs``: ``runner.run_jobs_until``), issue 17: a national
fleet's job (≈ 770 MB of coordinator at 64 000 wheels) must not share the memory of the
process holding the health snapshot."""

from __future__ import annotations

import threading
import time

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from app.db.models import ForecastJob
from tests.app.fleet_helpers import load_fleet
from tests.app.helpers import wait_for

pytestmark = pytest.mark.committed  # the job-running "process" has sessions of its own


def _with_run_jobs(settings, done, what: str) -> None:
    """Run the job-running "process" (an engine of its own, ``run_jobs_until`` on a thread)
    until ``done(its session factory)``, then stop it; it must have stopped."""
    from app.db.session import make_engine, make_sessionmaker
    from app.jobs.runner import run_jobs_until

    engine = make_engine(settings.effective_database_url)
    factory, stop = make_sessionmaker(engine), threading.Event()
    runner = threading.Thread(target=run_jobs_until, args=(factory, settings, stop, 0.2),
                              daemon=True)  # fmt: skip
    runner.start()
    try:
        wait_for(lambda: done(factory), what, 120.0)
    finally:
        stop.set()
        runner.join(60)
        engine.dispose()
    assert not runner.is_alive()


def _status(factory, jid: int) -> str:
    with factory() as s:
        return s.get(ForecastJob, jid).status


def test_a_process_without_jobs_leaves_them_queued_for_the_one_that_runs_them(app, settings, keys):
    from app.jobs.runner import QueueRunner
    from app.main import create_app

    app.state.runner.stop_sweeping()  # (the fixture's service, for the keys: runs no job here)
    web = create_app(settings.model_copy(update={"run_jobs": False, "migrate_on_startup": False}))
    wheels = load_fleet(web.state.sessionmaker, settings)[:3]
    try:
        with TestClient(web) as c:
            assert isinstance(web.state.runner, QueueRunner)
            ready = c.get("/readyz")
            assert ready.status_code == 200 and ready.json()["runner"] == "queue"
            r = c.post("/api/v1/forecasts", json={"wheels": wheels, "speed_kmh": 300},
                       headers={"X-API-Key": keys["planner"]})  # fmt: skip
            assert r.status_code == 202, r.text
            jid = r.json()["id"]
            assert r.json()["status"] == "queued"
            time.sleep(0.5)  # nothing in this process takes it
            got = c.get(f"/api/v1/forecasts/{jid}", headers={"X-API-Key": keys["reader"]})
            assert got.json()["status"] == "queued" and got.json()["n_done"] == 0

            finished = ("succeeded", "partial", "failed")
            _with_run_jobs(settings, lambda factory: _status(factory, jid) in finished,
                           "the job run by the job-running process")  # fmt: skip
            body = c.get(f"/api/v1/forecasts/{jid}", headers={"X-API-Key": keys["reader"]}).json()
            assert body["status"] == "succeeded", body
            assert body["n_done"] == 3 and len(body["results"]) == 3
    finally:
        web.state.engine.dispose()


def _queued(factory) -> int:
    from sqlalchemy import func, select

    from app.db.models import ForecastRefresh

    with factory() as s:
        return s.scalar(select(func.count()).select_from(ForecastRefresh))


@pytest.mark.db
def test_uploads_of_a_process_without_a_drainer_are_refreshed_by_run_jobs(app, settings, keys):
    """``forecast_refresh_drain`` false: a service process's deferred uploads stay queued
    until the job-running process drains them (its own thread beside the job runner); the
    forecast it stores is read through the first process."""
    from app.db.models import WheelForecast
    from app.main import create_app
    from tests.app.helpers import form, profile_csv

    app.state.runner.stop_sweeping()
    web = create_app(settings.model_copy(update={
        "run_jobs": False, "migrate_on_startup": False, "forecast_on_upload": "deferred",
        "forecast_refresh_drain": False,
    }))  # fmt: skip
    try:
        with TestClient(web) as c:
            for day, (km, amp) in enumerate(((0.0, 8.0), (10_000.0, 10.0)), start=1):
                r = c.post("/api/v1/profiles",
                           files={"file": ("p.csv", profile_csv(20, amp, seed=day))},
                           data=form(mileage_km=100_000.0 + km,
                                     measured_at=f"2026-11-{day:02d}T08:00:00Z"),
                           headers={"X-API-Key": keys["uploader"]})  # fmt: skip
                assert r.status_code == 201, r.text
            time.sleep(0.5)  # nothing in this process drains
            assert _queued(web.state.sessionmaker) == 1
            _with_run_jobs(settings, lambda factory: _queued(factory) == 0,
                           "the queue drained by run-jobs")  # fmt: skip
            with web.state.sessionmaker() as s:  # from the latest profile
                from sqlalchemy import select

                (fc,) = s.scalars(select(WheelForecast)).all()
                assert fc.profile_id == r.json()["id"]
    finally:
        web.state.engine.dispose()


def test_run_jobs_refuses_a_bad_poll_interval_and_a_bad_setting(monkeypatch):
    from app.cli import cli

    r = CliRunner().invoke(cli, ["run-jobs", "--poll-s", "0"])
    assert r.exit_code != 0 and "--poll-s 0" in r.output
    monkeypatch.setenv("WHEELPOLY_FORECAST_LEASE_S", "-1")
    r = CliRunner().invoke(cli, ["run-jobs"])
    assert r.exit_code != 0 and "WHEELPOLY_FORECAST_LEASE_S" in r.output


def test_run_jobs_on_a_fresh_data_dir_makes_it_and_names_an_unreachable_database(tmp_path):
    """A careless start: the default SQLite file's directory does not exist yet (made, as
    ``db upgrade`` makes it), or the database cannot be reached (one line naming it)."""
    from app.cli import cli

    fresh = tmp_path / "not-yet"
    r = CliRunner().invoke(cli, ["run-jobs", "--data-dir", str(fresh), "--poll-s", "0.05"],
                           env={"WHEELPOLY_FORECAST_LEASE_S": "-1"})  # fmt: skip
    assert r.exit_code != 0 and "WHEELPOLY_FORECAST_LEASE_S" in r.output  # settings first
    bad = "postgresql+psycopg://nobody@127.0.0.1:1/x"
    r = CliRunner().invoke(cli, ["run-jobs", "--database-url", bad])
    assert r.exit_code != 0 and "cannot start: database" in r.output and "127.0.0.1" in r.output
    import os
    import signal
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith("WHEELPOLY_")}
    proc = subprocess.Popen(
        [sys.executable, "-c", "from app.cli import cli; cli()", "run-jobs", "--data-dir",
         str(fresh), "--poll-s", "0.2"],
        stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        first = proc.stderr.readline()  # (printed once the database answered)
        assert "running forecast jobs of sqlite" in first, first
        proc.send_signal(signal.SIGTERM)  # a stop: the runner stops, the command returns
        rest = proc.communicate(timeout=60)[1]
    finally:
        proc.kill()
    assert proc.returncode == 0, rest
    assert (fresh / "wheelpoly.db").is_file() and "stopped" in rest
