"""How the service's costs grow with the fleet (issue 17): fleets of 1, 16, 128 (and, opt-in,
1 000) trainsets of 64 wheels on PostgreSQL.

For each fleet size N the script

1. builds the fleet in a fresh PostgreSQL schema: the demo trainset through the real ingest
   (448 ``.dat`` profiles, re-profilings, 8 axle-box recordings for the size figure), then
   N − 1 trainsets cloned from it in bulk (new wheels, re-profilings, profiles with their own
   content hashes, health rows) — representative rows for sizes and read costs, at a
   fraction of the ingest time;
2. prints the database size per profile and per recording (``pg_total_relation_size``);
3. runs the fleet forecast (one screening job per trainset) in-process (2 threads) and on a
   local Dask cluster with 1 and 2 worker processes: wall time, per wheel;
4. starts the service (uvicorn subprocess, ``--upload-workers`` processes, default one)
   and measures: fleet health pages (``limit=500``, random pages) with 64 closed-loop
   pollers, plan pages with 16, uploads of new profiles through the API by 8 clients with
   the forecast refresh in the transaction and deferred — rate, p50/p99, the server's CPU
   time per request (all its processes) and PostgreSQL's — and the service's peak memory
   (VmHWM, the largest of its processes). Deferred: also the time until the queue is empty
   after the last upload, the rate counting it, and the largest age of the oldest queued
   request seen (its staleness; sampled every 50 ms). ``--upload-modes`` may add
   ``deferred-apart``: deferred, the queue drained by a ``wheelpoly run-jobs`` process beside
   the service (``WHEELPOLY_FORECAST_REFRESH_DRAIN=false`` in the service; ``--drain-nice``).

Usage::

    python benchmarks/fleet_scale.py [--trainsets 1,16,128] [--uploads 400] [--seconds 10]
        [--db postgresql+psycopg://postgres@127.0.0.1:5432/test] [--no-dask]

The machine's load average is printed beside every figure (the server shares the cores with
the load generator and, here, with other work).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import hashlib
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import service_load as sl  # noqa: E402  (the keep-alive GET client and the load loop)

from app import demo  # noqa: E402


def cpu_times() -> list[int] | None:
    """The machine's CPU times from ``/proc/stat`` (user, nice, system, idle, iowait, irq,
    softirq, steal; Linux only, else None)."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return None


def steal(before: list[int] | None) -> str:
    """The share of the machine's CPU time since *before* that the hypervisor gave to others
    (steal): a VM's wall times follow it (docs/decisions/fleet.md, "in 8 minutes")."""
    after = cpu_times()
    if before is None or after is None:
        return "steal n/a"
    d = [a - b for a, b in zip(after, before, strict=True)]
    return f"steal {100.0 * d[7] / max(1, sum(d)):.0f} %"


def load() -> str:
    return "load {:.1f}/{:.1f}/{:.1f}".format(*os.getloadavg())


def schema_url(base: str, existing: str | None = None) -> tuple[str, str]:
    """A fresh schema's URL (or *existing*'s: a fleet kept by ``--keep``) and its name."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    schema = existing or f"wp_bench_{uuid.uuid4().hex[:10]}"
    if existing is None:
        eng = create_engine(base, isolation_level="AUTOCOMMIT")
        with eng.connect() as c:
            c.execute(text(f'CREATE SCHEMA "{schema}"'))
        eng.dispose()
    url = make_url(base).update_query_dict({"options": f"-csearch_path={schema}"})
    return url.render_as_string(hide_password=False), schema


def drop_schema(base: str, schema: str) -> None:
    from sqlalchemy import create_engine, text

    eng = create_engine(base, isolation_level="AUTOCOMMIT")
    with eng.connect() as c:
        c.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
    eng.dispose()


def build_fleet(url: str, n_trainsets: int, tmp: Path) -> dict:
    """The demo trainset through the ingest, N − 1 clones in bulk (module docstring)."""
    from sqlalchemy import insert, select

    from app.core.config import Settings
    from app.db.migrate import upgrade
    from app.db.models import AxleboxRecording, Profile, Reprofiling, Trainset, Wheel, WheelHealth
    from app.db.session import make_engine, make_sessionmaker

    upgrade(url)
    s = Settings(data_dir=tmp, database_url=url, forecast_on_upload=False)
    engine = make_engine(url)
    factory = make_sessionmaker(engine)
    t0 = time.perf_counter()
    demo.load_demo(factory, s, with_recordings=False)
    spec = next(w for w in demo.fleet_model().wheels if w.car == 1)
    keys = {w.key for w in demo.fleet_model().wheels if w.car == 1}
    demo.load_demo(factory, s, wheels=keys)  # recordings of car 1 (the size figure)
    t_ingest = time.perf_counter() - t0
    _ = spec
    t0 = time.perf_counter()
    with factory() as session:
        wheels = list(session.scalars(select(Wheel).order_by(Wheel.id)))
        profiles = list(session.scalars(select(Profile).order_by(Profile.id)))
        for p in profiles:
            _ = p.samples
        rps = list(session.scalars(select(Reprofiling)))
        healths = {h.wheel_id: h for h in session.scalars(select(WheelHealth))}
        by_wheel: dict[int, list] = {}
        for p in profiles:
            by_wheel.setdefault(p.wheel_id, []).append(p)
        rp_of = {r.wheel_id: r for r in rps}
        cols = [c.name for c in Profile.__table__.columns if c.name not in ("id", "wheel_id")]
        next_id = max(w.id for w in wheels) + 1
        for i, ts in enumerate(demo.national_fleet(n_trainsets)):
            if i == 0:
                continue
            session.execute(insert(Trainset), [{"name": ts.name, "type_code": ts.type_code,
                            "depot": ts.depot, "version": 1, "created_at": demo.REPROFILED_AT,
                            "updated_at": demo.REPROFILED_AT}])  # fmt: skip
            w_rows, p_rows, r_rows, h_rows = [], [], [], []
            for w in wheels:
                key = f"{ts.name}/{w.car}/{w.axle}/{w.side}"
                wid = next_id
                next_id += 1
                w_rows.append({"id": wid, "key": key, "trainset": ts.name, "car": w.car,
                               "axle": w.axle, "side": w.side,
                               "nominal_radius_m": w.nominal_radius_m,
                               "created_at": w.created_at})  # fmt: skip
                r = rp_of[w.id]
                r_rows.append({"wheel_id": wid, "done_at": r.done_at, "mileage_km": r.mileage_km,
                               "radius_m": r.radius_m, "note": r.note,
                               "created_at": r.created_at})  # fmt: skip
                for p in by_wheel.get(w.id, []):
                    row = {c: getattr(p, c) for c in cols}
                    row["wheel_id"] = wid
                    row["content_hash"] = hashlib.sha256(f"{key}/{p.id}".encode()).hexdigest()
                    p_rows.append(row)
                h = healths[w.id]
                h_rows.append({"wheel_id": wid, "wheel_key": key, "trainset": ts.name,
                               "status": h.status, "reasons": h.reasons, "version": 1,
                               "updated_at": h.updated_at, "plan_group": 1,
                               "plan_day": 99_999_999, "plan_distance_km": 1e12})  # fmt: skip
            session.execute(insert(Wheel), w_rows)
            session.execute(insert(Reprofiling), r_rows)
            for k in range(0, len(p_rows), 100):
                session.execute(insert(Profile), p_rows[k : k + 100])
            session.execute(insert(WheelHealth), h_rows)
            session.commit()
        _ = AxleboxRecording
    t_clone = time.perf_counter() - t0
    # the planner's statistics, as autovacuum would have them in service after a bulk load
    # (without them PostgreSQL took the cloned fleet for an empty one: a seq scan of every
    # profile looked cheap)
    from sqlalchemy import text

    with engine.connect().execution_options(isolation_level="AUTOCOMMIT") as c:
        for table in ("wheel", "reprofiling", "profile", "wheel_health", "trainset"):
            c.execute(text(f"ANALYZE {table}"))  # this schema's (search_path), not all
    engine.dispose()
    return {"ingest_s": t_ingest, "clone_s": t_clone}


def sizes(url: str) -> dict:
    from sqlalchemy import text

    from app.db.session import make_engine

    eng = make_engine(url)
    out = {}
    with eng.connect() as c:
        for table in ("profile", "axlebox_recording", "wheel_health", "wheel_forecast", "wheel"):
            n = c.execute(text(f"SELECT count(*) FROM {table}")).scalar()
            size = c.execute(text(f"SELECT pg_total_relation_size('{table}')")).scalar()
            out[table] = (int(n), int(size))
        out["database"] = int(c.execute(text(
            "SELECT coalesce(sum(pg_total_relation_size(c.oid)), 0) FROM pg_class c "
            "JOIN pg_namespace n ON n.oid = c.relnamespace "
            "WHERE n.nspname = current_schema() AND c.relkind = 'r'"
        )).scalar())  # fmt: skip
    eng.dispose()
    return out


def sample_file_sizes(tmp: Path) -> dict[str, tuple[int, int]]:
    """Kind → (files, bytes) of the sample files under the service's default root."""
    out = {}
    for kind in ("profile", "axlebox"):
        files = [p for p in (tmp / "samples" / kind).rglob("*.wps1")]
        out[kind] = (len(files), sum(p.stat().st_size for p in files))
    return out


def fleet_jobs(url: str, tmp: Path, n_trainsets: int, dask_workers=(1, 2)) -> dict:
    """Wall time of one screening job per trainset: in-process, then LocalCluster(s)."""
    from app.core.config import Settings
    from app.db.models import ForecastJob
    from app.db.session import make_engine, make_sessionmaker
    from app.jobs.runner import ThreadExecutor
    from app.jobs.tasks import run_forecast_job

    s = Settings(data_dir=tmp, database_url=url)
    engine = make_engine(url)
    factory = make_sessionmaker(engine)
    names = [ts.name for ts in demo.national_fleet(n_trainsets)]

    def run(executor) -> tuple[float, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        for name in names:
            with factory() as session:
                job = ForecastJob(request={"trainset": name, "speed_kmh": 300.0, "adopt": True})
                session.add(job)
                session.commit()
                jid = job.id
            assert run_forecast_job(jid, factory, s, executor) == "succeeded"
        return time.perf_counter() - t0, time.process_time() - c0

    out = {}
    ex = ThreadExecutor(2)
    run(ex) if n_trainsets == 1 else None  # warm the screening table once
    out["inline"] = run(ex)
    ex.shutdown()
    if dask_workers:
        import distributed

        from app.jobs.dask_runner import DaskExecutor

        for n in dask_workers:
            cluster = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,
            )
            with cluster as cl, distributed.Client(cl, set_as_default=False) as c:
                out[f"dask{n}"] = run(DaskExecutor(c))
    engine.dispose()
    return out


class TimedInline:
    """An executor that runs each task at once in the coordinator's thread and times it (the
    coordinator's own cost is then the job's time minus the tasks'); with *capture* (a list)
    it also records each task's ``(name, args)``. Used by ``fleet_tasks.py`` and
    ``job_cost.py`` too."""

    local = True

    def __init__(self, capture: list | None = None):
        self.wall_s = 0.0
        self.cpu_s = 0.0
        self.cpu_by_task: dict[str, float] = {}
        self.capture = capture

    def submit(self, fn, *args):
        from concurrent.futures import Future

        name = getattr(fn, "__name__", "task")
        if self.capture is not None:
            self.capture.append((name, args))
        f: Future = Future()
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            f.set_result(fn(*args))
        except Exception as exc:  # handed to the coordinator, as a pool would
            f.set_exception(exc)
        self.wall_s += time.perf_counter() - t0
        cpu = time.thread_time() - c0
        self.cpu_s += cpu
        self.cpu_by_task[name] = self.cpu_by_task.get(name, 0.0) + cpu
        return f

    @staticmethod
    def as_completed(futures, timeout):
        return iter(list(futures))

    @staticmethod
    def running(futures):
        return []

    def shutdown(self):
        pass


def fleet_job(url: str, tmp: Path, dask_workers=(1, 2)) -> dict:
    """One fleet-wide screening job (``{"fleet": true}``): the coordinator's cost per wheel
    beyond the tasks (inline executor, CPU and wall), the tasks split into the worker's
    analysis of the latest profile and the forecast itself; then its wall time on 2 threads
    and on local Dask clusters."""
    from app.core.config import Settings
    from app.db.models import ForecastJob
    from app.db.session import make_engine, make_sessionmaker
    from app.jobs.runner import ThreadExecutor
    from app.jobs.tasks import run_forecast_job
    from app.services import forecasts as fsvc

    s = Settings(data_dir=tmp, database_url=url)
    engine = make_engine(url)
    factory = make_sessionmaker(engine)

    def run(executor) -> tuple[float, float, int]:
        with factory() as session:
            job = ForecastJob(request={"fleet": True, "speed_kmh": 300.0, "adopt": True})
            session.add(job)
            session.commit()
            jid = job.id
        t0, c0 = time.perf_counter(), time.process_time()
        assert run_forecast_job(jid, factory, s, executor) == "succeeded"
        with factory() as session:
            n = session.get(ForecastJob, jid).n_wheels
        return time.perf_counter() - t0, time.process_time() - c0, n

    timed = {"resolve": 0.0, "compute": 0.0}
    resolve, compute = fsvc.resolve_start, fsvc.compute

    def t_resolve(inp):
        c0 = time.thread_time()
        try:
            return resolve(inp)
        finally:
            timed["resolve"] += time.thread_time() - c0

    def t_compute(*a, **k):
        c0 = time.thread_time()
        try:
            return compute(*a, **k)
        finally:
            timed["compute"] += time.thread_time() - c0

    run(ThreadExecutor(1))  # warm: the growth-rate table, imports, caches
    fsvc.resolve_start, fsvc.compute = t_resolve, t_compute
    try:
        ex = TimedInline()
        wall, cpu, n = run(ex)
    finally:
        fsvc.resolve_start, fsvc.compute = resolve, compute
    out = {
        "n": n,
        "coord_cpu_ms": (cpu - ex.cpu_s) / n * 1e3,
        "coord_wall_ms": (wall - ex.wall_s) / n * 1e3,
        "analysis_cpu_ms": timed["resolve"] / n * 1e3,
        "forecast_cpu_ms": timed["compute"] / n * 1e3,
        "task_cpu_ms": ex.cpu_s / n * 1e3,
        "records_cpu_ms": ex.cpu_by_task.get("records_group", 0.0) / n * 1e3,
    }
    ex2 = ThreadExecutor(2)
    out["threads2_s"] = run(ex2)[0]
    ex2.shutdown()
    if dask_workers:
        import distributed

        from app.jobs.dask_runner import DaskExecutor

        for k in dask_workers:
            cluster = distributed.LocalCluster(n_workers=k, threads_per_worker=1, processes=True,
                                               dashboard_address=None, silence_logs=40)  # fmt: skip
            with cluster as cl, distributed.Client(cl, set_as_default=False) as c:
                out[f"dask{k}_s"] = run(DaskExecutor(c))[0]
    engine.dispose()
    return out


def fleet_job_dask(url: str, tmp: Path, workers: int, plain: bool = False) -> float:
    """Wall time of one fleet-wide screening job on a fresh local Dask cluster of *workers*
    processes (one thread each), without the inline runs and warm-up of :func:`fleet_job`
    (at 1 000 trainsets those alone take an hour)."""
    import distributed

    from app.core.config import Settings
    from app.db.models import ForecastJob
    from app.db.session import make_engine, make_sessionmaker
    from app.jobs.dask_runner import DaskExecutor
    from app.jobs.tasks import run_forecast_job

    s = Settings(data_dir=tmp, database_url=url)
    engine = make_engine(url)
    factory = make_sessionmaker(engine)
    with factory() as session:
        job = ForecastJob(request={"fleet": True, "speed_kmh": 300.0, "adopt": True})
        session.add(job)
        session.commit()
        jid = job.id
    import dask

    from app.jobs.dask_runner import WORKER_CONFIG

    # the workers as ``wheelpoly worker`` runs them (its WORKER_CONFIG: profiler off, system
    # monitor every 5 s without disk counters), unless --plain-workers
    lean = {} if plain else WORKER_CONFIG
    print(f"  Dask workers' config: {lean or 'dask defaults'}", flush=True)
    with dask.config.set(lean):
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                           processes=True, dashboard_address=None,
                                           silence_logs=40)  # fmt: skip
    with cluster as cl, distributed.Client(cl, set_as_default=False) as c:
        t0 = time.perf_counter()
        assert run_forecast_job(jid, factory, s, DaskExecutor(c)) == "succeeded"
        wall = time.perf_counter() - t0
    engine.dispose()
    return wall


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: ``--limit-connection-max-age`` of the measured server [s] (0: none); default the
#: setting's, ``--connection-max-age`` sets it
CONNECTION_MAX_AGE_S = [1]

#: the upload mode whose refreshes are drained by a ``wheelpoly run-jobs`` process beside
#: the service (``WHEELPOLY_FORECAST_REFRESH_DRAIN=false`` in the service's processes)
APART = "deferred-apart"


def server_env(url: str, tmp: Path, mode: str, root: Path) -> dict[str, str]:
    """The environment of the measured service (and of its drain process) for *mode*."""
    env = os.environ | {
        "WHEELPOLY_DATABASE_URL": url, "WHEELPOLY_DATA_DIR": str(tmp),
        "WHEELPOLY_FORECAST_ON_UPLOAD": "deferred" if mode == APART else mode,
        "WHEELPOLY_MIGRATE_ON_STARTUP": "0", "OPENBLAS_NUM_THREADS": "1",
        "PYTHONPATH": str(root),
    }  # fmt: skip
    if mode == APART:
        env["WHEELPOLY_FORECAST_REFRESH_DRAIN"] = "false"
    return env


def start_drainer(url: str, tmp: Path, repo: Path | None, nice: int) -> subprocess.Popen:
    """``wheelpoly run-jobs`` beside the service (mode :data:`APART`): it drains the
    refresh queue the service's processes fill; started under ``nice -n NICE``."""
    root = Path(repo or HERE.parent).resolve()
    cmd = [sys.executable, "-c", "from app.cli import cli; cli()", "run-jobs"]
    if nice:
        cmd = ["nice", "-n", str(nice), *cmd]
    proc = subprocess.Popen(cmd, env=server_env(url, tmp, APART, root), cwd=root,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    line = proc.stderr.readline()  # printed once its database answered
    if "running forecast jobs" not in line:
        proc.kill()
        raise RuntimeError(f"the drain process did not start: {line.strip()}")
    return proc


def start_server(
    url: str, tmp: Path, mode: str, workers: int = 1, repo: Path | None = None
) -> tuple[subprocess.Popen, str]:
    """A uvicorn subprocess serving the checkout *repo* (default this one) with *workers*
    worker processes (``wheelpoly serve --workers N`` runs the same)."""
    port = free_port()
    root = Path(repo or HERE.parent).resolve()
    env = server_env(url, tmp, mode, root)
    age = CONNECTION_MAX_AGE_S[0]  # as `wheelpoly serve` runs it (connection_max_age_s)
    proc = subprocess.Popen(
        [sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory", "--host",
         "127.0.0.1", "--port", str(port), "--log-level", "warning",
         *(["--workers", str(workers)] if workers > 1 else []),
         *(["--limit-connection-max-age", str(age)] if age else [])],
        env=env, cwd=root,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    import httpx

    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            if httpx.get(base + "/healthz", timeout=2).status_code == 200:
                return proc, base
        except httpx.HTTPError:
            time.sleep(0.3)
    proc.kill()
    raise RuntimeError("the service did not start")


def _tree(pid: int) -> list[int]:
    """*pid* and its descendants (uvicorn's worker processes)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def cpu_s(pid: int) -> float:
    """CPU time [s] of the process *pid* and its live descendants (all of a uvicorn server's
    workers)."""
    total = 0
    for p in _tree(pid):
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def postgres_cpu_s() -> float:
    """CPU time [s] of every PostgreSQL process of the machine and of its ended backends
    (reaped by the postmaster: its children's times), other users' too: a shared machine's
    figure is an upper bound for the benchmark's share."""
    total = 0
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            head, rest = (d / "stat").read_text().rsplit(")", 1)
        except OSError:
            continue
        if head.split("(", 1)[1].startswith("postgres"):
            f = rest.split()
            total += int(f[11]) + int(f[12]) + int(f[13]) + int(f[14])
    return total / os.sysconf("SC_CLK_TCK")


class QueueWatch:
    """Samples the deferred refresh queue every *period_s* on its own connection: the largest
    age of its oldest row seen (the staleness of the oldest upload not yet refreshed) and its
    largest length; :meth:`drained` waits until it is empty."""

    def __init__(self, url: str, period_s: float = 0.05):
        import threading

        from sqlalchemy import create_engine

        self.engine = create_engine(url, pool_size=1)
        self.period_s = period_s
        self.max_age_s = 0.0
        self.max_len = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def look(self) -> tuple[int, float]:
        from sqlalchemy import text

        with self.engine.connect() as c:
            n, age = c.execute(text(
                "SELECT count(*), EXTRACT(EPOCH FROM (now() - min(requested_at))) "
                "FROM forecast_refresh"
            )).one()  # fmt: skip
        return int(n), float(age or 0.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            n, age = self.look()
            self.max_len, self.max_age_s = max(self.max_len, n), max(self.max_age_s, age)
            self._stop.wait(self.period_s)

    def drained(self, timeout_s: float = 300.0) -> float:
        """Seconds until the queue is empty (from now)."""
        t0 = time.perf_counter()
        while self.look()[0] and time.perf_counter() - t0 < timeout_s:
            time.sleep(self.period_s)
        return time.perf_counter() - t0

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.engine.dispose()


def keys_for(url: str) -> dict:
    from app.db.session import make_engine, make_sessionmaker
    from app.services.keys import create_key

    eng = make_engine(url)
    with make_sessionmaker(eng)() as s:
        out = {r: create_key(s, r, name=f"bench {r}") for r in ("reader", "uploader")}
    eng.dispose()
    return out


def cursors(base: str, key: str, path: str) -> list[str | None]:
    import httpx

    out: list[str | None] = [None]
    with httpx.Client(base_url=base, headers={"X-API-Key": key}, timeout=60) as c:
        while True:
            q = {"limit": 500} | ({"cursor": out[-1]} if out[-1] else {})
            nxt = c.get(path, params=q).json().get("next_cursor")
            if not nxt:
                return out
            out.append(nxt)


def upload_items(n_trainsets: int, n: int, first_step: int = 0) -> list[tuple[dict, bytes]]:
    """*n* new profiles of the fleet's wheels in random order: every wheel at 125 000 km since
    re-profiling, then (if *n* asks for more) at 140 000 km, and so on; *first_step* k starts
    at 125 000 + 15 000·k km (new profiles for a fleet kept by ``--keep`` and measured
    before with steps below k)."""
    rng = random.Random(7 + first_step)
    base = demo.fleet_model()
    names = [ts.name for ts in demo.national_fleet(n_trainsets)]
    items: list[tuple[dict, bytes]] = []
    step = first_step
    while len(items) < n:
        mileage = 125_000.0 + 15_000.0 * step
        model = dataclasses.replace(base, mileages_km=(*base.mileages_km, mileage))
        j = len(model.mileages_km) - 1
        pairs = [(name, w) for name in names for w in model.wheels]
        rng.shuffle(pairs)
        for name, w in pairs[: n - len(items)]:
            spec = dataclasses.replace(w, trainset=name)
            m = dataclasses.replace(model, seed=model.seed + 7919 * names.index(name) + step)
            x, r = demo.profile_samples(m, spec, j)
            data = demo.profile_bytes(x, r, "dat", demo.profile_metadata(m, spec, j))
            fields = {"trainset": name, "car": str(spec.car), "axle": str(spec.axle),
                      "side": spec.side, "measured_at": m.measured_at(spec, mileage).isoformat(),
                      "mileage_km": str(m.odometer_km(mileage)),
                      "radius_m": str(spec.radius_m)}  # fmt: skip
            items.append((fields, data))
        step += 1
    return items


async def reads(base, key, health_cursors, plan_cursors, seconds) -> list:
    h = {"X-API-Key": key}

    def getter(path, cur):
        async def req(conn, i, rng):
            c = rng.choice(cur)
            return await conn.get(f"{path}?limit=500" + (f"&cursor={c}" if c else ""), h)

        return req

    # 64 dashboards polling a page each second (open loop: latency from when a poll is due,
    # queueing included), then the same 64 as fast as they can (closed loop: throughput)
    health = await sl.run_load("fleet health page (500), 64 pollers at 1/s", base,
                               getter("/api/v1/fleet/health", health_cursors), clients=64,
                               total=int(64 * seconds), max_seconds=seconds + 5,
                               rate=64.0)  # fmt: skip
    closed = await sl.run_load("fleet health page (500), 64 closed-loop", base,
                               getter("/api/v1/fleet/health", health_cursors), clients=64,
                               total=10**9, max_seconds=seconds)  # fmt: skip
    plan = await sl.run_load("plan page (500), 16 pollers at 1/s", base,
                             getter("/api/v1/fleet/reprofiling-plan", plan_cursors), clients=16,
                             total=int(16 * seconds), max_seconds=seconds + 5,
                             rate=16.0)  # fmt: skip
    return [health, plan, closed]


def encoded(base: str, key: str, fields: dict, data: bytes) -> tuple[dict[str, str], bytes]:
    """An upload's multipart request encoded by httpx beforehand: (headers, body)."""
    import httpx

    req = httpx.Request("POST", base + "/api/v1/profiles", data=fields,
                        files={"file": ("p.dat", data)}, headers={"X-API-Key": key})  # fmt: skip
    body = req.read()
    keep = ("x-api-key", "content-type")
    return {k: v for k, v in req.headers.items() if k.lower() in keep}, body


async def uploads(base, key, items, name, client: str = "raw",
                  rate: float | None = None) -> sl.Result:  # fmt: skip
    """*items* posted by 8 clients, closed loop (or open loop at *rate* uploads/s: upload i
    due at i/rate, its latency counted from then, queueing included): ``raw``, each its own
    keep-alive :class:`service_load.Connection` with the request encoded beforehand (the load
    generator's CPU per upload ≈ 0.1 ms: it shares the cores with the server), or
    ``httpx``, one shared httpx client (its pool of 8 connections; ≈ several ms of client
    CPU per upload, as the figures before 2026-12-21 night were measured)."""
    if client == "httpx":

        async def req(http, i, rng):
            fields, data = items[i]
            r = await http.post("/api/v1/profiles", data=fields,
                                files={"file": ("p.dat", data)},
                                headers={"X-API-Key": key})  # fmt: skip
            return r.status_code

        req.httpx = True
    else:
        bodies = [encoded(base, key, f, d) for f, d in items]

        async def req(conn, i, rng):
            headers, body = bodies[i]
            return await conn.post("/api/v1/profiles", headers, body)

    return await sl.run_load(name, base, req, clients=8, total=len(items), max_seconds=600,
                             rate=rate)  # fmt: skip


def memory(pid: int, phase: str) -> None:
    """Print the service's resident and peak memory (VmRSS, VmHWM; the largest of its
    processes) after *phase*."""
    procs = _tree(pid)
    rss = max((sl._proc_kb(p, "VmRSS") or 0) for p in procs) / 1024
    hwm = max((sl._proc_kb(p, "VmHWM") or 0) for p in procs) / 1024
    print(f"  memory after {phase}: VmRSS {rss:.0f} MB, VmHWM {hwm:.0f} MB", flush=True)


def pct(xs, q):
    return float(np.percentile(sorted(xs), q)) if xs else float("nan")


def one_fleet(n: int, args) -> dict:
    row: dict = {"trainsets": n, "wheels": 64 * n}
    if args.reuse:
        schema, _, data_dir = args.reuse.partition(":")
        tmp = Path(data_dir)
        url = schema_url(args.db, schema)[0]
        print(f"\n== {n} trainsets ({64 * n} wheels), reusing schema {schema}  [{load()}]",
              flush=True)  # fmt: skip
    else:
        tmp = Path(tempfile.mkdtemp(prefix="wp-fleet-"))
        url, schema = schema_url(args.db)
    try:
        if not args.reuse:
            print(f"\n== {n} trainsets ({64 * n} wheels)  [{load()}]", flush=True)
            row |= build_fleet(url, n, tmp)
            print(f"built: ingest {row['ingest_s']:.0f} s, clone {row['clone_s']:.0f} s",
                  flush=True)  # fmt: skip
        sz = sizes(url)
        (np_, sp), (nr, sr) = sz["profile"], sz["axlebox_recording"]
        row |= {
            "profiles": np_,
            "bytes_per_profile": sp / max(np_, 1),
            "bytes_per_recording": sr / max(nr, 1),
            "db_bytes": sz["database"],
        }
        fs = sample_file_sizes(tmp)
        (nfp, bfp), (nfr, bfr) = fs["profile"], fs["axlebox"]
        row |= {"file_bytes_per_profile": bfp / max(nfp, 1),
                "file_bytes_per_recording": bfr / max(nfr, 1)}  # fmt: skip
        print(f"sample files: {bfp / max(nfp, 1) / 1e3:.1f} kB per profile ({nfp} files), "
              f"{bfr / max(nfr, 1) / 1e3:.1f} kB per recording ({nfr})", flush=True)  # fmt: skip
        print(f"rows: {sp / max(np_, 1) / 1e3:.1f} kB per profile ({np_}), "
              f"{sr / max(nr, 1) / 1e3:.1f} kB per recording ({nr}), database "
              f"{sz['database'] / 1e6:.0f} MB", flush=True)  # fmt: skip
        dask = () if (args.no_dask or n > args.dask_max_trainsets) else (1, 2)
        if not args.no_trainset_jobs:
            jobs = fleet_jobs(url, tmp, n, dask)
            for k, (wall, cpu) in jobs.items():
                row[f"job_{k}_s"] = wall
                print(f"fleet forecast, one job per trainset ({k}): {wall:.1f} s wall, "
                      f"{wall / (64 * n) * 1e3:.1f} ms per wheel; coordinator CPU {cpu:.1f} s "
                      f"[{load()}]", flush=True)  # fmt: skip
        if args.fleet_job == "dask2":
            times = cpu_times()
            wall = fleet_job_dask(url, tmp, 2, plain=args.plain_workers)
            row["fleet_dask2_s"] = wall
            print(f"fleet job on 2 Dask workers (cold workers, no warm-up run): {wall:.1f} s, "
                  f"{wall / (64 * n) * 1e3:.1f} ms per wheel  [{load()}, {steal(times)}]",
                  flush=True)  # fmt: skip
        fj = fleet_job(url, tmp, dask) if args.fleet_job == "all" else None
        if fj is not None:
            row |= {f"fleet_{k}": v for k, v in fj.items()}
            print(f"fleet job ({fj['n']} wheels): coordinator {fj['coord_cpu_ms']:.2f} ms CPU / "
                  f"{fj['coord_wall_ms']:.2f} ms wall per wheel beyond the tasks; tasks "
                  f"{fj['task_cpu_ms']:.1f} ms CPU per wheel = analysis of the latest profile "
                  f"{fj['analysis_cpu_ms']:.1f} + forecast {fj['forecast_cpu_ms']:.1f} + held-out "
                  f"records {fj['records_cpu_ms']:.1f} (+ rest); 64 000 wheels on two cores "
                  f">= {64_000 * (fj['task_cpu_ms'] + fj['coord_cpu_ms']) / 2e3 / 60:.1f} min "
                  f"of CPU each (a lower bound: the database, the scheduler and the results' "
                  f"transfer share the cores; the Dask walls below are the measurement); wall 2 "
                  f"threads {fj['threads2_s']:.1f} s"
                  + "".join(f", Dask {k} {fj[f'dask{k}_s']:.1f} s" for k in dask)
                  + f"  [{load()}]", flush=True)  # fmt: skip
        if args.no_server:
            return row
        keys = keys_for(url)
        modes = tuple(args.upload_modes.split(","))
        per = args.uploads + args.upload_warmup
        items = upload_items(n, per * len(modes), args.upload_step)
        parts = [items[i * per : (i + 1) * per] for i in range(len(modes))]
        for mode, part in zip(modes, parts, strict=True):
            proc, base = start_server(url, tmp, mode, args.upload_workers, args.server_repo)
            drainer = (start_drainer(url, tmp, args.server_repo, args.drain_nice)
                       if mode == APART else None)  # fmt: skip

            def cpu_s_all(proc=proc, drainer=drainer) -> float:  # the service and its drain
                return cpu_s(proc.pid) + (cpu_s(drainer.pid) if drainer else 0.0)

            warm, part = part[: args.upload_warmup], part[args.upload_warmup :]
            try:
                memory(proc.pid, "start")
                if mode == "true" and not args.no_reads:
                    hc = cursors(base, keys["reader"], "/api/v1/fleet/health")
                    memory(proc.pid, "the health cursors (the first snapshot load)")
                    pc = cursors(base, keys["reader"], "/api/v1/fleet/reprofiling-plan")
                    c0 = cpu_s(proc.pid)
                    res = asyncio.run(reads(base, keys["reader"], hc, pc, args.seconds))
                    c1 = cpu_s(proc.pid)
                    memory(proc.pid, "the read scenarios")
                    for r in res:
                        print(r.line(), f"[{load()}]", flush=True)
                    row["health_p99_ms"] = pct(res[0].latencies_ms, 99)
                    row["plan_p99_ms"] = pct(res[1].latencies_ms, 99)
                    row["read_cpu_ms"] = (c1 - c0) * 1e3 / max(1, sum(r.n for r in res))
                    row["health_closed_rate"] = res[2].n / res[2].seconds
                    print(f"server CPU per read {row['read_cpu_ms']:.2f} ms", flush=True)
                if warm:  # a fresh server's first uploads: connections, statement caches
                    c0 = cpu_s_all()
                    w = asyncio.run(uploads(base, keys["uploader"], warm, f"warm-up, {mode}",
                                            args.upload_client))  # fmt: skip
                    c1 = cpu_s_all()
                    print(w.line(), f"server CPU {(c1 - c0) * 1e3 / max(w.n, 1):.1f} ms/upload "
                          "(untimed warm-up)", flush=True)  # fmt: skip
                if drainer is not None and warm:  # the warm-up's refreshes done first
                    first = QueueWatch(url)
                    first.drained()
                    first.close()
                watch = QueueWatch(url) if mode in ("deferred", APART) else None
                d0 = cpu_s(drainer.pid) if drainer else 0.0
                c0, p0, t0 = cpu_s_all(), postgres_cpu_s(), time.perf_counter()
                rated = f" at {args.upload_rate:g}/s" if args.upload_rate else ""
                up = asyncio.run(uploads(base, keys["uploader"], part,
                                         f"uploads, refresh {mode}{rated}", args.upload_client,
                                         args.upload_rate))  # fmt: skip
                c1, p1 = cpu_s_all(), postgres_cpu_s()
                d1 = cpu_s(drainer.pid) if drainer else 0.0
                apart = (f" (of which the drain process {(d1 - d0) * 1e3 / max(up.n, 1):.1f}, "
                         f"nice {args.drain_nice})" if drainer else "")  # fmt: skip
                print(up.line(), f"server CPU {(c1 - c0) * 1e3 / max(up.n, 1):.1f} ms/upload"
                      f"{apart}, PostgreSQL {(p1 - p0) * 1e3 / max(up.n, 1):.1f} ms/upload "
                      f"({args.upload_workers} worker(s)) [{load()}]", flush=True)  # fmt: skip
                row[f"upload_{mode}_rate"] = up.n / up.seconds
                row[f"upload_{mode}_p99_ms"] = pct(up.latencies_ms, 99)
                row[f"upload_{mode}_cpu_ms"] = (c1 - c0) * 1e3 / max(up.n, 1)
                if watch is not None:  # the refreshes the timed window left queued
                    tail = watch.drained()
                    c2, p2 = cpu_s_all(), postgres_cpu_s()
                    watch.close()
                    wall = time.perf_counter() - t0
                    row[f"upload_{mode}_drained_rate"] = up.n / wall
                    row[f"upload_{mode}_max_age_s"] = watch.max_age_s
                    print(f"  {mode}: queue empty {tail:.2f} s after the last upload; "
                          f"{up.n / wall:.1f} uploads/s counting the drain; server CPU with "
                          f"the drain {(c2 - c0) * 1e3 / max(up.n, 1):.1f} ms/upload, "
                          f"PostgreSQL {(p2 - p0) * 1e3 / max(up.n, 1):.1f}; oldest queued "
                          f"request at most {watch.max_age_s:.2f} s old, at most "
                          f"{watch.max_len} wheels queued (sampled every 50 ms)",
                          flush=True)  # fmt: skip
                memory(proc.pid, "the uploads")
                hwm = max((sl._proc_kb(p, "VmHWM") or 0) for p in _tree(proc.pid))  # per process
                row[f"peak_rss_mb_{mode}"] = (hwm or 0) / 1024
                print(f"service peak memory (VmHWM) {row[f'peak_rss_mb_{mode}']:.0f} MB",
                      flush=True)  # fmt: skip
            finally:
                proc.terminate()
                proc.wait(30)
                if drainer is not None:
                    drainer.terminate()
                    drainer.communicate(timeout=60)
    finally:
        if args.keep:
            print(f"kept: --reuse {schema}:{tmp}", flush=True)
        elif not args.reuse:
            drop_schema(args.db, schema)
    return row


def table(rows: list[dict]) -> str:
    from collections import defaultdict

    head = ("| trainsets | wheels | kB/profile row + file | kB/recording row + file | fleet job: "
            "coordinator CPU per wheel [ms]; analysis + forecast CPU per wheel [ms] | fleet job "
            "2 threads / Dask 1 / Dask 2 [s] | health page p99 [ms] | plan page p99 [ms] | "
            "uploads/s, p99 [ms], CPU [ms]: refresh in tx | deferred | no refresh | "
            "peak RSS [MB] |")  # fmt: skip
    lines = [head, "|" + "---|" * 12]
    for row in rows:
        r = defaultdict(lambda: float("nan"), row)
        jobs = " / ".join(f"{r[k]:.1f}" for k in ("fleet_threads2_s", "fleet_dask1_s",
                                                    "fleet_dask2_s"))  # fmt: skip
        ups = [f"{r[f'upload_{m}_rate']:.1f}, {r[f'upload_{m}_p99_ms']:.0f}, "
               f"{r[f'upload_{m}_cpu_ms']:.0f}" for m in ("true", "deferred", "false")]  # fmt: skip
        rss = max(r["peak_rss_mb_true"], r["peak_rss_mb_deferred"], r["peak_rss_mb_false"])
        lines.append(
            f"| {r['trainsets']} | {r['wheels']} | {r['bytes_per_profile'] / 1e3:.1f} + "
            f"{r['file_bytes_per_profile'] / 1e3:.1f} | {r['bytes_per_recording'] / 1e3:.0f} + "
            f"{r['file_bytes_per_recording'] / 1e3:.0f} | {r['fleet_coord_cpu_ms']:.2f}; "
            f"{r['fleet_analysis_cpu_ms']:.1f} + {r['fleet_forecast_cpu_ms']:.1f} | {jobs} | "
            f"{r['health_p99_ms']:.0f} | {r['plan_p99_ms']:.0f} | {ups[0]} | {ups[1]} | "
            f"{ups[2]} | {rss:.0f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trainsets", default="1,16,128",
                    help="comma-separated fleet sizes (1000 is opt-in)")  # fmt: skip
    ap.add_argument("--uploads", type=int, default=150, help="uploads per refresh mode")
    ap.add_argument("--upload-warmup", type=int, default=16,
                    help="uploads per fresh server before the timed ones (a fresh server's "
                    "first uploads open connections and fill statement caches)")  # fmt: skip
    ap.add_argument("--seconds", type=float, default=10.0, help="seconds per read scenario")
    ap.add_argument(
        "--db",
        default=os.environ.get(
            "WHEELPOLY_TEST_DATABASE_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
        ),
    )
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--dask-max-trainsets", type=int, default=10**6,
                    help="run the Dask clusters only for fleets up to this size")  # fmt: skip
    ap.add_argument(
        "--keep",
        action="store_true",
        help="keep the schemas and sample directories (prints the --reuse value)",
    )
    ap.add_argument(
        "--reuse",
        metavar="SCHEMA:DIR",
        help="measure a fleet kept by --keep instead of building one (one size)",
    )
    ap.add_argument(
        "--fleet-job",
        choices=("all", "dask2", "none"),
        default="all",
        help="the fleet-wide job: inline, 2 threads and Dask (all), one cold run "
        "on 2 Dask workers only (dask2: for 1 000 trainsets), or none",
    )
    ap.add_argument("--no-server", action="store_true",
                    help="sizes and forecast jobs only (no HTTP scenarios)")  # fmt: skip
    ap.add_argument("--no-trainset-jobs", action="store_true",
                    help="skip the one-job-per-trainset fleet forecast")  # fmt: skip
    ap.add_argument(
        "--upload-workers",
        type=int,
        default=1,
        help="uvicorn worker processes of the measured server (serve --workers)",
    )
    ap.add_argument(
        "--upload-modes",
        default="true,deferred,false",
        help="the refresh modes measured (WHEELPOLY_FORECAST_ON_UPLOAD), in order; "
        f"{APART}: deferred, drained by a `wheelpoly run-jobs` process beside the service",
    )
    ap.add_argument("--connection-max-age", type=int, default=None,
                    help="the server's keep-alive connection age limit [s] (default: "
                    "WHEELPOLY_CONNECTION_MAX_AGE_S's, as `serve` runs; 0: none)")  # fmt: skip
    ap.add_argument("--upload-client", choices=("raw", "httpx"), default="raw",
                    help="the 8 upload clients: raw keep-alive connections with requests "
                    "encoded beforehand (default), or one shared httpx client (as before "
                    "2026-12-21 night; its CPU shares the cores with the server)")  # fmt: skip
    ap.add_argument("--upload-rate", type=float, default=None,
                    help="offer the timed uploads at this rate [uploads/s] (open loop: each "
                    "upload due at i/rate, its latency counted from then, queueing included; "
                    "the p99 a depot sees at that rate) instead of as fast as the 8 "
                    "clients can (closed loop: the largest rate; its p99 is the saturated "
                    "one)")  # fmt: skip
    ap.add_argument("--upload-step", type=int, default=0,
                    help="first mileage step of the uploads (125 000 + 15 000·k km): new "
                    "profiles for a fleet kept by --keep and measured before")  # fmt: skip
    ap.add_argument("--drain-nice", type=int, default=0,
                    help=f"nice value of the drain process of mode {APART}")  # fmt: skip
    ap.add_argument(
        "--server-repo",
        type=Path,
        default=None,
        help="serve another checkout's code (old/new pairs with this script)",
    )
    ap.add_argument("--plain-workers", action="store_true",
                    help="--fleet-job dask2 on Dask's default worker config (default: the "
                         "config `wheelpoly worker` runs, WORKER_CONFIG)")  # fmt: skip
    ap.add_argument("--no-reads", action="store_true",
                    help="skip the health and plan page scenarios")  # fmt: skip
    args = ap.parse_args(argv)
    from app.core.config import Settings

    age = args.connection_max_age
    if age is None:
        age = Settings.model_fields["connection_max_age_s"].default
    CONNECTION_MAX_AGE_S[0] = age
    bad = set(args.upload_modes.split(",")) - {"true", "false", "deferred", APART}
    if bad:
        ap.error(f"--upload-modes: unknown {', '.join(sorted(bad))} (true, deferred, "
                 f"{APART}, false)")  # fmt: skip
    sizes_ = [int(x) for x in args.trainsets.split(",") if x]
    if any(not 1 <= n <= demo.MAX_TRAINSETS for n in sizes_):
        ap.error(f"--trainsets: each 1 to {demo.MAX_TRAINSETS}")
    if args.reuse and len(sizes_) != 1:  # (the default list measured a kept 64 000-wheel
        # fleet three times, labelled 1, 16 and 128 trainsets)
        ap.error("--reuse measures one kept fleet: give its size, e.g. --trainsets 1000")
    print(f"fleet_scale: {os.cpu_count()} cores, {load()}")
    rows = [one_fleet(n, args) for n in sizes_]
    print("\n" + table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
