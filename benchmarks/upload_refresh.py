"""Server CPU per profile upload with the upload-time forecast refresh on and off (issue 17,
"uploads at speed": the refresh should cost within +10 % of an upload without it).

Builds the demo trainset (64 wheels, 448 profiles) in a fresh database (a temporary SQLite
file, or a fresh schema of ``--db`` PostgreSQL), then posts new profiles of its wheels
through the API in-process (``fastapi.testclient.TestClient``, one client: CPU, not
concurrency) alternately with ``forecast_on_upload`` true and false (``--rounds`` rounds of
``--uploads`` each), and prints the process CPU time per upload of each mode and their ratio
(medians over the rounds), with the load average. ``--cold``: the process caches of
fits and stored fits emptied before every upload (a wheel's first refresh since the start).
``--profile OUT`` also writes a cProfile of the refresh-on uploads' write and refresh
(``python -m pstats OUT``).

Usage::

    python benchmarks/upload_refresh.py [--db postgresql+psycopg://postgres@127.0.0.1:5432/test]
        [--uploads 40] [--rounds 3] [--cold] [--profile out.prof]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import fleet_scale as fs  # noqa: E402  (schema_url, drop_schema, upload_items)


def build(url: str, tmp: Path) -> None:
    from app import demo
    from app.core.config import Settings
    from app.db.migrate import upgrade
    from app.db.session import make_engine, make_sessionmaker

    upgrade(url)
    s = Settings(data_dir=tmp, database_url=url, forecast_on_upload=False)
    engine = make_engine(url)
    demo.load_demo(make_sessionmaker(engine), s, with_recordings=False)
    engine.dispose()


def run(url: str, tmp: Path, args) -> dict:
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app
    from app.services.keys import create_key

    modes = ("true", "false")
    items = fs.upload_items(1, args.uploads * args.rounds * len(modes) + args.warmup)
    apps = {}
    for m in modes:
        s = Settings(data_dir=tmp, database_url=url, forecast_on_upload=m, migrate_on_startup=False)
        apps[m] = create_app(s)
    clients = {m: TestClient(a).__enter__() for m, a in apps.items()}
    with apps["true"].state.sessionmaker() as session:
        key = create_key(session, "uploader", name="bench")
    h = {"X-API-Key": key}

    from app.services import forecasts as fsvc
    from wheelpoly_core.prognosis import calibration as cb

    caches = [c for c in (getattr(cb, "_FIT_CACHE", None), getattr(fsvc, "_OWN_CACHE", None))
              if c is not None]  # fmt: skip

    def post(m, fields, data):
        if args.cold:  # as the first refresh of each wheel (and trainset) in this process
            for c in caches:
                c.clear()
        r = clients[m].post(
            "/api/v1/profiles", data=fields, files={"file": ("p.dat", data)}, headers=h
        )
        assert r.status_code in (200, 201), r.text

    it = iter(items)
    for _ in range(args.warmup):  # caches, imports, the H(f) table
        post("true", *next(it))
    prof = cProfile.Profile() if args.profile else None
    profiling = [False]
    if prof is not None:  # the upload's write + refresh, on the app's worker thread
        from app.services.ingest import storage

        real = storage.write_new

        def write_new(*a, **k):
            if not profiling[0]:
                return real(*a, **k)
            prof.enable()
            try:
                return real(*a, **k)
            finally:
                prof.disable()

        storage.write_new = write_new
    cpu: dict[str, list[float]] = {m: [] for m in modes}
    loads = []
    for _ in range(args.rounds):
        for m in modes:
            batch = [next(it) for _ in range(args.uploads)]
            profiling[0] = m == "true"
            c0 = time.process_time()
            for fields, data in batch:
                post(m, fields, data)
            c1 = time.process_time()
            profiling[0] = False
            cpu[m].append((c1 - c0) * 1e3 / args.uploads)
            loads.append(os.getloadavg()[0])
    for c in clients.values():
        c.__exit__(None, None, None)
    for a in apps.values():
        a.state.engine.dispose()
    if prof is not None:
        prof.dump_stats(args.profile)
    on, off = statistics.median(cpu["true"]), statistics.median(cpu["false"])
    return {"on": on, "off": off, "ratio": on / off, "rounds": cpu, "load": loads}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--db", default=None, help="PostgreSQL URL (default: a temp SQLite file)")
    ap.add_argument("--uploads", type=int, default=40, help="uploads per mode and round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--cold", action="store_true",
                    help="empty the fit and stored-fit caches before every upload (the first "
                    "refresh of a wheel after a restart or an eviction)")  # fmt: skip
    ap.add_argument("--profile", default=None, help="write a cProfile of the refresh-on uploads")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        schema = None
        if args.db:
            url, schema = fs.schema_url(args.db)
        else:
            url = f"sqlite:///{tmp / 'bench.db'}"
        try:
            build(url, tmp)
            r = run(url, tmp, args)
        finally:
            if schema:
                fs.drop_schema(args.db, schema)
    rounds = " | ".join(
        f"{m}: " + ", ".join(f"{x:.1f}" for x in xs) for m, xs in r["rounds"].items()
    )
    print(
        f"{'PostgreSQL' if args.db else 'SQLite'}: server CPU per upload, refresh on "
        f"{r['on']:.1f} ms, off {r['off']:.1f} ms, ratio {r['ratio']:.2f} "
        f"(rounds {rounds}; load {min(r['load']):.1f}-{max(r['load']):.1f})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
