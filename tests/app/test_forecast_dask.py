"""Forecast jobs on a real ``dask.distributed.LocalCluster`` (2 worker processes, started in
the test): a 64-wheel job completes with the inline runner's numbers, and killing a worker
mid-job never hangs it — the lost tasks run again on the remaining worker (or those wheels
fail with the reason)."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import func, select

from app.db.models import ForecastJob, ForecastResult
from tests.app.fleet_helpers import TRAINSET, load_fleet

distributed = pytest.importorskip("distributed")
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def dask_client():
    paths = [str(ROOT), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    os.environ["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
        silence_logs=40,
    )  # fmt: skip
    client = distributed.Client(cluster, set_as_default=False)
    try:
        yield client
    finally:
        client.close()
        cluster.close(timeout=20)


@pytest.fixture(autouse=True)
def _no_sweep(app, client):
    app.state.runner.stop_sweeping()  # the tests run their queued jobs by hand


def _job(factory, request) -> int:
    with factory() as s:
        job = ForecastJob(request=request, status="queued")
        s.add(job)
        s.commit()
        return job.id


def _results(factory, jid):
    with factory() as s:
        return {
            r.wheel_id: r
            for r in s.scalars(select(ForecastResult).where(ForecastResult.job_id == jid))
        }


def test_dask_job_matches_inline(app, client, settings, dask_client):
    from app.jobs.dask_runner import DaskExecutor
    from app.jobs.runner import ThreadExecutor
    from app.jobs.tasks import run_forecast_job

    factory = app.state.sessionmaker
    keys = load_fleet(factory, settings)
    # adopted: its fits are stored, so the second job pools the same fleet prior
    jid = _job(factory, {"trainset": TRAINSET, "speed_kmh": 300.0, "adopt": True})
    ex = DaskExecutor(dask_client)
    assert run_forecast_job(jid, factory, settings, ex) == "succeeded"
    # one task per bogie (8 cars x 2 bogies) after 4 of the held-out records (16 wheels each)
    assert ex.n_submitted == 16 + 4
    # every task's result taken and released: none is left in the workers' memory (they
    # were all kept until the service stopped)
    assert ex.futures == set()
    # the client tells the scheduler asynchronously (the last release, e.g. of the scattered
    # record pool, may still be on its way when the job returns): poll, with a deadline
    deadline, left = time.monotonic() + 20.0, None
    while time.monotonic() < deadline:
        left = dask_client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))
        if left == 0:
            break
        time.sleep(0.1)
    assert left == 0
    dask_res = _results(factory, jid)
    assert len(dask_res) == 64 and all(r.error is None for r in dask_res.values())
    # the same wheels on the in-process runner (same stored fleet fits, same prior)
    jid2 = _job(factory, {"wheels": keys[:8], "speed_kmh": 300.0})
    th = ThreadExecutor(2)
    try:
        assert run_forecast_job(jid2, factory, settings, th) == "succeeded"
    finally:
        th.shutdown()
    inline = _results(factory, jid2)
    assert len(inline) == 8 and sum(r.km_to_alarm is not None for r in inline.values()) == 4
    for wid, r in inline.items():
        d = dask_res[wid]
        assert (r.km_to_alarm is None) == (d.km_to_alarm is None)
        if r.km_to_alarm is not None:
            assert r.km_to_alarm == pytest.approx(d.km_to_alarm, rel=1e-9)
        for k in ("multiplier", "low", "high", "source", "n_profiles"):  # same fit and prior
            assert r.result["calibration"][k] == pytest.approx(d.result["calibration"][k])


def test_killed_worker_never_hangs_the_job(app, client, settings, dask_client):
    from app.jobs.dask_runner import DaskExecutor
    from app.jobs.tasks import run_forecast_job
    from tests.app.dask_helpers import SlowExecutor

    factory = app.state.sessionmaker
    load_fleet(factory, settings)
    jid = _job(factory, {"trainset": TRAINSET, "speed_kmh": 300.0})
    out = {}
    s2 = settings.model_copy(update={"forecast_task_timeout_s": 90.0})
    t = threading.Thread(
        target=lambda: out.setdefault(
            "status", run_forecast_job(jid, factory, s2, SlowExecutor(DaskExecutor(dask_client)))
        )
    )
    t.start()
    deadline = time.monotonic() + 60
    while True:
        with factory() as s:
            n = s.scalar(select(func.count()).where(ForecastResult.job_id == jid))
        if n:
            break
        assert time.monotonic() < deadline, "no result arrived"
        time.sleep(0.05)
    victim = sorted(dask_client.scheduler_info()["workers"])[0]
    try:
        dask_client.run(os._exit, 1, workers=[victim], wait=False)
    except Exception:
        pass
    t.join(timeout=120)
    assert not t.is_alive(), "the job hung after a worker died"
    res = _results(factory, jid)
    assert n < 64 and len(res) == 64  # killed mid-job; every wheel accounted for
    failed = [r.error for r in res.values() if r.error]
    assert all("task failed" in e or "timed out" in e for e in failed)
    want = "failed" if len(failed) == 64 else "partial" if failed else "succeeded"
    assert out["status"] == want


def test_service_with_dask_scheduler_runs_jobs_there(app, settings, dask_client):
    """WHEELPOLY_DASK_SCHEDULER set: the service's runner is the Dask one; a job posted
    through the API runs on the cluster."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.services.keys import create_key

    addr = dask_client.scheduler.address
    dask_app = create_app(settings.model_copy(update={"dask_scheduler": addr}))
    try:
        with TestClient(dask_app) as c:
            assert dask_app.state.runner.name == "dask"
            keys = load_fleet(dask_app.state.sessionmaker, settings)
            with dask_app.state.sessionmaker() as s:
                h = {"X-API-Key": create_key(s, "planner")}
            r = c.post("/api/v1/forecasts", json={"wheels": keys[:4], "speed_kmh": 300},
                       headers=h)  # fmt: skip
            assert r.status_code == 202, r.text
            deadline = time.monotonic() + 60
            while (job := c.get(r.headers["Location"], headers=h).json())["status"] in (
                "queued",
                "running",
            ):
                assert time.monotonic() < deadline, job
                time.sleep(0.05)
            assert job["status"] == "succeeded" and job["runner"] == "dask"
            assert len(job["results"]) == 4
    finally:
        dask_app.state.engine.dispose()


def test_full_job_for_one_car_on_dask(app, client, settings, dask_client):
    from app.jobs.dask_runner import DaskExecutor
    from app.jobs.tasks import run_forecast_job

    factory = app.state.sessionmaker
    keys = load_fleet(factory, settings)
    request = {"wheels": keys[8:16], "mode": "full", "speed_kmh": 300.0, "iterations": 2,
               "revolutions": 3}  # fmt: skip
    jid = _job(factory, request)
    ex = DaskExecutor(dask_client)
    assert run_forecast_job(jid, factory, settings, ex) == "succeeded"
    assert ex.n_submitted == 1 and ex.futures == set()  # the whole car in one task
    res = _results(factory, jid)
    assert len(res) == 8 and all(r.error is None for r in res.values())
    assert {r.result["mode"] for r in res.values()} == {"full"}


def test_wheelpoly_worker_sets_the_lean_worker_settings_unless_given():
    """``wheelpoly worker`` starts ``dask worker`` with ``WORKER_CONFIG`` as environment
    variables dask reads (profiler off, system monitor every 5 s without disk counters); a
    value already in the environment is kept."""
    import dask

    from app.jobs.dask_runner import WORKER_CONFIG, worker_environ

    env = worker_environ({"PATH": "/bin", "DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__DISK": "True"})
    assert env["PATH"] == "/bin"
    assert env["DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED"] == "False"
    assert env["DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__INTERVAL"] == "5s"
    assert env["DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__DISK"] == "True"  # kept
    got = dask.config.collect_env(env)
    cfg = dask.config.update(dask.config.collect([], env={}), got, priority="new")
    assert dask.config.get("distributed.worker.profile.enabled", config=cfg) is False
    assert dask.config.get("distributed.admin.system-monitor.interval", config=cfg) == "5s"
    assert dask.config.get("distributed.admin.system-monitor.disk", config=cfg) is True
    assert dask.config.get("distributed.worker.memory.monitor-interval", config=cfg) == "1s"
    # the allocator's settings are the worker process's own variables (case kept)
    assert env["MALLOC_MMAP_THRESHOLD_"] == str(32 * 2**20)
    assert env["MALLOC_TRIM_THRESHOLD_"] == str(64 * 2**20)
    assert worker_environ({"MALLOC_TRIM_THRESHOLD_": "1"})["MALLOC_TRIM_THRESHOLD_"] == "1"
    assert not any(k.startswith("DASK_DISTRIBUTED__NANNY") for k in env)
    assert set(WORKER_CONFIG) == {"distributed.worker.profile.enabled",
                                  "distributed.admin.system-monitor.interval",
                                  "distributed.admin.system-monitor.disk",
                                  "distributed.worker.memory.monitor-interval",
                                  "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_",
                                  "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_",
                                  }  # fmt: skip


_FAULTS = """
import resource, numpy as np
a = np.ones(120_000)  # (0.96 MB, above glibc's initial 128 kB mmap threshold)
del a
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(200):
    a = np.ones(120_000)
    del a
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _minor_faults(env: dict[str, str]) -> int:
    import os
    import subprocess
    import sys

    base = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    out = subprocess.run([sys.executable, "-c", _FAULTS], env=base | env, check=True,
                         capture_output=True, text=True)  # fmt: skip
    return int(out.stdout)


def test_the_workers_allocator_reuses_large_blocks_instead_of_mapping_each_anew():
    """Dask's nanny default (``MALLOC_TRIM_THRESHOLD_=65536``) freezes glibc's mmap threshold
    at 128 kB: each 0.96 MB array is a new mapping, zero-filled page by page (≥ 235 minor
    faults for its 4 kB pages); with :data:`WORKER_MALLOC` the freed block is reused from the
    heap. 200 allocations: ≥ 200 × 200 faults against fewer than one array's pages in all."""
    import dask

    from app.jobs.dask_runner import WORKER_MALLOC

    dasks = {k: str(v) for k, v in dask.config.get("distributed.nanny.pre-spawn-environ").items()
             if k.startswith("MALLOC_")}  # fmt: skip
    ours = {k: str(v) for k, v in WORKER_MALLOC.items()}
    assert _minor_faults(dasks) >= 200 * 200
    assert _minor_faults(ours) < 235
