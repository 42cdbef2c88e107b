"""Where a fleet job's time goes on a local Dask cluster (issue 17: the 64 000-wheel plan).

Builds one fleet (``fleet_scale.build_fleet``: the demo trainset ingested, N − 1 clones) in a
fresh PostgreSQL schema, starts a ``LocalCluster`` of W single-threaded worker processes,
and runs the same fleet screening job (``{"fleet": true, "adopt": true}``) several times on
it, printing for each run: the wall time per wheel, and the CPU time per wheel of the
workers (their ``getrusage``), of the coordinator's process (the service; with a
``LocalCluster`` it also hosts the scheduler, and the nannies) and of the PostgreSQL
backends of its connections (application name ``wp_dask_PID``; the server's background
processes apart, shared with any other work on it). The job's tables are vacuumed before
each run (``--no-vacuum``: not; on a server without autovacuum each run's updates cost more
than the last's). ``--profile`` runs cProfile in each worker during the last run, on the
event loop and on the task thread, and prints the top functions summed over the workers;
``--pickle`` prints the pickled size and time of the tasks' arguments and results of one
job (run inline); ``--inline`` times one job with its tasks run inline first.

Usage::

    python benchmarks/fleet_dask.py [--trainsets 16] [--workers 2] [--runs 2] [--profile]
        [--keep STATE.json [--drop]] [--db postgresql+psycopg://postgres@127.0.0.1:5432/test]

Old and new code alternately on one kept fleet: copy ``fleet_dask.py``, ``fleet_scale.py``
and ``service_load.py`` to a directory outside any tree (``fleet_scale`` puts its own tree
first on the path) and run that copy with ``PYTHONPATH=TREE`` and the same ``--keep``. The
machine's load average is printed beside every figure.
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import fleet_scale as fs  # noqa: E402


def proc_cpu_s(pid: int) -> float:
    """utime + stime [s] of process *pid* (its threads included), from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    tick = os.sysconf("SC_CLK_TCK")
    return (int(parts[11]) + int(parts[12])) / tick


def postgres_cpu_s(engine, app: str) -> tuple[dict[int, float], dict[int, float]]:
    """CPU [s] now of the PostgreSQL backends of this benchmark's connections (application
    name *app*; the pool keeps them open across runs) and of the server's background
    processes (WAL writer, checkpointer …: shared with any other work on the server)."""
    from sqlalchemy import text

    with engine.connect() as c:
        rows = c.execute(
            text("SELECT pid, application_name = :a, backend_type = 'client backend' "
                 "FROM pg_stat_activity"), {"a": app}
        ).all()  # fmt: skip
    mine, bg = {}, {}
    for pid, ours, client in rows:
        try:
            if ours:
                mine[pid] = proc_cpu_s(pid)
            elif not client:
                bg[pid] = proc_cpu_s(pid)
        except OSError:
            continue
    return mine, bg


def thread_cpu_s() -> dict[str, float]:
    """CPU [s] now of each thread of this process by name (Python threads by their
    ``threading`` name with digits dropped — ``Dask-Offload_0`` → ``Dask-Offload_`` — others
    by their kernel name), summed over the threads of a name; threads that ended are lost."""
    import re
    import threading

    names = {t.native_id: re.sub(r"[0-9]+", "", t.name) for t in threading.enumerate()}
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                head, rest = f.read().rsplit(")", 1)
        except OSError:
            continue
        parts = rest.split()
        name = names.get(int(tid)) or head.split("(", 1)[1]
        out[name] = out.get(name, 0.0) + (int(parts[11]) + int(parts[12])) / tick
    return out


def _thread_delta(before: dict[str, float], after: dict[str, float]) -> dict[str, float]:
    return {k: v - before.get(k, 0.0) for k, v in after.items() if v - before.get(k, 0.0) > 0}


def _show_threads(label: str, d: dict[str, float], ms: float) -> str:
    top = sorted(d.items(), key=lambda kv: -kv[1])
    return f"{label}: " + ", ".join(f"{k} {v * ms:.1f}" for k, v in top if v * ms >= 0.05)


def _delta(before: dict[int, float], after: dict[int, float]) -> float:
    return sum(v - before.get(pid, 0.0) for pid, v in after.items())


def _worker_rusage() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _time_tasks(profile: bool = False) -> None:
    """In a worker: wrap the task functions (looked up by name when a task is unpickled) so
    that their thread CPU is summed, and with *profile* run under one cProfile (the task
    thread's; the event loop's is ``_profile_start``'s)."""
    import cProfile

    from app.jobs import tasks

    g = tasks.__dict__  # the state lives in the worker's module (this function is pickled)
    g["_wp_task_cpu_s"] = 0.0
    g["_wp_task_prof"] = cProfile.Profile() if profile else None
    for name in ("forecast_group", "records_group"):
        orig = getattr(tasks, f"_wp_orig_{name}", None) or getattr(tasks, name)
        setattr(tasks, f"_wp_orig_{name}", orig)

        def timed(*a, _f=orig, **k):
            c0 = time.thread_time()
            pr = g["_wp_task_prof"]
            if pr is not None:
                pr.enable()
            try:
                return _f(*a, **k)
            finally:
                if pr is not None:
                    pr.disable()
                g["_wp_task_cpu_s"] += time.thread_time() - c0

        timed.__name__ = timed.__qualname__ = name
        timed.__module__ = tasks.__name__
        setattr(tasks, name, timed)


def _task_cpu(path: str | None = None) -> float:
    from app.jobs import tasks

    g = tasks.__dict__
    if path and g.get("_wp_task_prof") is not None:
        g["_wp_task_prof"].dump_stats(f"{path}.task.{os.getpid()}")
    return g.get("_wp_task_cpu_s", 0.0)


def _profile_start(dask_worker=None) -> None:
    import cProfile

    dask_worker._wp_prof = cProfile.Profile()
    dask_worker._wp_prof.enable()


def _profile_stop(path: str, dask_worker=None) -> str:
    dask_worker._wp_prof.disable()
    out = f"{path}.{os.getpid()}"
    dask_worker._wp_prof.dump_stats(out)
    return out


#: The tables a fleet job updates (vacuumed before each run: a server without autovacuum
#: keeps every dead version of the forecast and health rows, and each job's updates then
#: cost more than the one before).
JOB_TABLES = ("wheel_forecast", "wheel_health", "forecast_result", "forecast_job")


def vacuum(url: str) -> None:
    from sqlalchemy import create_engine, text

    eng = create_engine(url, isolation_level="AUTOCOMMIT")
    with eng.connect() as c:
        c.execute(text(f"VACUUM (ANALYZE) {', '.join(JOB_TABLES)}"))
    eng.dispose()


def run_job(factory, settings, executor) -> tuple[float, int]:
    from app.db.models import ForecastJob
    from app.jobs.tasks import run_forecast_job

    with factory() as session:
        job = ForecastJob(request={"fleet": True, "speed_kmh": 300.0, "adopt": True})
        session.add(job)
        session.commit()
        jid = job.id
    t0 = time.perf_counter()
    assert run_forecast_job(jid, factory, settings, executor) == "succeeded"
    wall = time.perf_counter() - t0
    with factory() as session:
        n = session.get(ForecastJob, jid).n_wheels
    return wall, n


def pickle_sizes(factory, settings) -> None:
    """The tasks' arguments and results of one job (inline), pickled as Dask would."""
    import cloudpickle

    cap: list = []
    ex = fs.TimedInline(capture=cap)
    results: list = []
    submit = ex.submit

    def submit_keep(fn, *args):
        f = submit(fn, *args)
        results.append((getattr(fn, "__name__", "task"), f.result()))
        return f

    ex.submit = submit_keep
    _, n = run_job(factory, settings, ex)
    by: dict[str, list[float]] = {}
    for (name, args), (_, res) in zip(cap, results, strict=True):
        if name == "forecast_group":  # the pool goes to each worker once (a future per task)
            args = (*args[:3], None, *args[4:])
        t0 = time.perf_counter()
        a = cloudpickle.dumps(args, protocol=5)
        t1 = time.perf_counter()
        r = cloudpickle.dumps(res, protocol=5)
        t2 = time.perf_counter()
        pickle.loads(a)
        t3 = time.perf_counter()
        pickle.loads(r)
        t4 = time.perf_counter()
        s = by.setdefault(name, [0, 0, 0, 0, 0, 0, 0])
        s[0] += 1
        s[1] += len(a)
        s[2] += len(r)
        s[3] += t1 - t0
        s[4] += t2 - t1
        s[5] += t3 - t2
        s[6] += t4 - t3
    for name, (k, ba, br, da, dr, la, lr) in by.items():
        print(f"  {name}: {k} tasks; per wheel: args {ba / n / 1e3:.1f} kB "
              f"(dumps {da / n * 1e3:.3f} ms, loads {la / n * 1e3:.3f} ms), results "
              f"{br / n / 1e3:.1f} kB (dumps {dr / n * 1e3:.3f} ms, loads "
              f"{lr / n * 1e3:.3f} ms)", flush=True)  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trainsets", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--pickle", action="store_true")
    ap.add_argument("--top", type=int, default=40)
    ap.add_argument("--db", default="postgresql+psycopg://postgres@127.0.0.1:5432/test")
    ap.add_argument("--keep", type=Path, default=None,
                    help="a state file: the fleet built is kept (schema and sample files) and "
                         "reused by the next run given the same file; --drop drops it")  # fmt: skip
    ap.add_argument("--drop", action="store_true")
    ap.add_argument("--no-vacuum", action="store_true",
                    help="no VACUUM of the job's tables before each run")  # fmt: skip
    ap.add_argument(
        "--inline",
        action="store_true",
        help="first one job with the tasks run inline in this process (timed)",
    )
    ap.add_argument(
        "--lean-workers",
        action="store_true",
        help="the workers' Dask settings of `wheelpoly worker` (app.jobs.dask_runner."
        "WORKER_CONFIG: profiler off, system monitor every 5 s without disk counters)",
    )
    ap.add_argument(
        "--no-worker-profiler",
        action="store_true",
        help="the workers' statistical profiler off (distributed.worker.profile)",
    )
    args = ap.parse_args(argv)

    import json

    import distributed
    from sqlalchemy.engine import make_url

    from app.core.config import Settings
    from app.db.session import make_engine, make_sessionmaker
    from app.jobs.dask_runner import DaskExecutor

    kept = json.loads(args.keep.read_text()) if args.keep and args.keep.exists() else None
    if kept:
        tmp, schema = Path(kept["tmp"]), kept["schema"]
        url = make_url(args.db).update_query_dict({"options": f"-csearch_path={schema}"})
        url = url.render_as_string(hide_password=False)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="wp-dask-"))
        url, schema = fs.schema_url(args.db)
    try:
        if args.drop:
            return 0
        if not kept:
            t0 = time.perf_counter()
            fs.build_fleet(url, args.trainsets, tmp)
            print(f"built {args.trainsets} trainsets in {time.perf_counter() - t0:.0f} s "
                  f"[{fs.load()}]", flush=True)  # fmt: skip
            if args.keep:
                args.keep.write_text(json.dumps({"tmp": str(tmp), "schema": schema}))
        from sqlalchemy.engine import make_url

        app = f"wp_dask_{os.getpid()}"
        url = make_url(url).update_query_dict({"application_name": app})
        url = url.render_as_string(hide_password=False)
        settings = Settings(data_dir=tmp, database_url=url)
        engine = make_engine(url)
        factory = make_sessionmaker(engine)
        if args.pickle:
            pickle_sizes(factory, settings)
        if args.inline:
            ex = fs.TimedInline()
            c0 = time.process_time()
            wall, n = run_job(factory, settings, ex)
            cpu = time.process_time() - c0
            print(f"inline ({n} wheels): wall {wall:.1f} s; CPU per wheel: tasks "
                  f"{ex.cpu_s / n * 1e3:.1f}, coordinator beyond them "
                  f"{(cpu - ex.cpu_s) / n * 1e3:.1f}  [{fs.load()}]", flush=True)  # fmt: skip
        if args.no_worker_profiler:
            import dask

            dask.config.set({"distributed.worker.profile.enabled": False})
        if args.lean_workers:  # (a tree without them: nothing set, said so)
            import dask

            from app.jobs import dask_runner

            lean = getattr(dask_runner, "WORKER_CONFIG", None)
            print(f"lean workers: {lean}", flush=True)
            if lean:
                dask.config.set(lean)
        cluster = distributed.LocalCluster(
            n_workers=args.workers, threads_per_worker=1, processes=True,
            dashboard_address=None, silence_logs=40,
        )  # fmt: skip
        with cluster as cl, distributed.Client(cl, set_as_default=False) as c:
            ex = DaskExecutor(c)
            prof = str(tmp / "prof")
            for i in range(args.runs):
                last = i == args.runs - 1
                if args.profile and last:
                    c.run(_profile_start)
                if not args.no_vacuum:
                    vacuum(url)
                c.run(_time_tasks, bool(args.profile and last))
                w0 = sum(c.run(_worker_rusage).values())
                wt0 = c.run(thread_cpu_s)
                p0, m0 = postgres_cpu_s(engine, app), time.process_time()
                mt0 = thread_cpu_s()
                wall, n = run_job(factory, settings, ex)
                mt1 = thread_cpu_s()
                m1, p1 = time.process_time(), postgres_cpu_s(engine, app)
                wt1 = c.run(thread_cpu_s)
                pg, bg = _delta(p0[0], p1[0]), _delta(p0[1], p1[1])
                w1 = sum(c.run(_worker_rusage).values())
                tk = sum(c.run(_task_cpu, prof if (args.profile and last) else None).values())
                ms = 1e3 / n
                print(f"run {i + 1} ({n} wheels, {args.workers} workers): wall "
                      f"{wall:.1f} s = {wall * ms:.1f} ms per wheel; CPU per wheel: workers "
                      f"{(w1 - w0) * ms:.1f} (of which the tasks {tk * ms:.1f}), "
                      f"coordinator+scheduler {(m1 - m0) * ms:.1f}, "
                      f"postgres backends {pg * ms:.1f}, sum "
                      f"{(w1 - w0 + m1 - m0 + pg) * ms:.1f} (+ the server's background "
                      f"processes {bg * ms:.1f}, shared)  [{fs.load()}]",
                      flush=True)  # fmt: skip
                wt: dict[str, float] = {}
                for addr, after in wt1.items():
                    for k, v in _thread_delta(wt0.get(addr, {}), after).items():
                        wt[k] = wt.get(k, 0.0) + v
                print("  CPU per wheel by thread [ms]: "
                      + _show_threads("coordinator's process", _thread_delta(mt0, mt1), ms)
                      + "; " + _show_threads("workers", wt, ms), flush=True)  # fmt: skip
                if args.profile and last:
                    files = list(c.run(_profile_stop, prof).values())
                    import pstats

                    print("== the workers' event loops (cProfile: wall time, GIL waits in)")
                    st = pstats.Stats(*files)
                    st.sort_stats("cumulative").print_stats(args.top)
                    st.sort_stats("tottime").print_stats(args.top)
                    print("== the workers' task threads")
                    st = pstats.Stats(*[str(p) for p in tmp.glob("prof.task.*")])
                    st.sort_stats("cumulative").print_stats(args.top)
                    st.sort_stats("tottime").print_stats(args.top)
        engine.dispose()
    finally:
        if args.drop or not args.keep:
            fs.drop_schema(args.db, schema)
            shutil.rmtree(tmp, ignore_errors=True)
            if args.keep:
                args.keep.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
