"""Coordinator CPU of reading a fleet's forecast inputs (issue 17): ``load_inputs_bulk`` over
every wheel of a PostgreSQL fleet, the band-amplitude cache emptied before each call — the
read a fleet job's coordinator does first (≈ 2.2 ms per wheel at 64 000 wheels when it parsed
every profile's analysis JSON for the band amplitudes; ``profile.order_amplitudes_um``, 0009).

Two code trees compared in alternating pairs of processes on the same fleet (a tree before
0009 ignores the column)::

    python benchmarks/fleet_inputs.py build --trainsets 16      # prints the schema's name
    python benchmarks/fleet_inputs.py alternate SCHEMA --before TREE_A --after TREE_B \\
        --pairs 5 [--repeats 2]
    python benchmarks/fleet_inputs.py drop SCHEMA

``build`` clones the demo trainset as ``fleet_scale.py`` does (the column copied with the
rows) in a schema of its own (``wp_inputs_…``) and runs ``VACUUM ANALYZE`` (autovacuum may be
off); ``alternate`` runs ``measure`` in a fresh process per tree and pair (``PYTHONPATH`` the
tree), each a warm-up call and then *repeats* timed calls (``time.process_time``), and prints
every call's CPU per wheel, the medians and the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

DB = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


def _url(base: str, schema: str) -> str:
    from sqlalchemy.engine import make_url

    u = make_url(base).update_query_dict({"options": f"-csearch_path={schema}"})
    return u.render_as_string(hide_password=False)


def build(base: str, trainsets: int) -> str:
    from sqlalchemy import create_engine, text

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import fleet_scale

    schema = f"wp_inputs_{uuid.uuid4().hex[:10]}"
    eng = create_engine(base, isolation_level="AUTOCOMMIT")
    with eng.connect() as c:
        c.execute(text(f'CREATE SCHEMA "{schema}"'))
    print(f"schema {schema}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        t = fleet_scale.build_fleet(_url(base, schema), trainsets, Path(tmp))
    with eng.connect() as c:
        for table in ("wheel", "reprofiling", "profile", "wheel_health", "trainset"):
            c.execute(text(f'VACUUM ANALYZE "{schema}".{table}'))
        n, col = c.execute(text(
            f'SELECT count(*), avg(pg_column_size(order_amplitudes_um)) FROM "{schema}".profile'
        )).one()  # fmt: skip
    eng.dispose()
    print(json.dumps({"schema": schema, "profiles": n, "column_bytes_per_profile": float(col),
                      **t}))  # fmt: skip
    return schema


def drop(base: str, schema: str) -> None:
    from sqlalchemy import create_engine, text

    if not schema.startswith("wp_inputs_"):
        raise SystemExit("drops only the schemas this script builds (wp_inputs_…)")
    eng = create_engine(base, isolation_level="AUTOCOMMIT")
    with eng.connect() as c:
        c.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
    eng.dispose()


def measure(base: str, schema: str, repeats: int) -> dict:
    """In this process (the tree on ``PYTHONPATH``): a warm-up call, then *repeats* calls,
    each after emptying the band cache; CPU and wall per wheel [ms]."""
    from app.core.config import Settings
    from app.db import repositories as repo
    from app.db.session import make_engine, make_sessionmaker
    from app.services import forecasts as fsvc

    url = _url(base, schema)
    s = Settings(database_url=url, data_dir=Path(tempfile.gettempdir()) / "wp_fleet_inputs")
    engine = make_engine(url)
    factory = make_sessionmaker(engine)
    cpu, wall = [], []
    with factory() as session:
        wheels = repo.all_wheels(session)
    for i in range(repeats + 1):
        fsvc._BAND_CACHE.clear()
        with factory() as session:
            c0, w0 = time.process_time(), time.perf_counter()
            got = fsvc.load_inputs_bulk(session, wheels, s)
            c1, w1 = time.process_time(), time.perf_counter()
        assert len(got) == len(wheels)
        if i:  # the first call warms the process up
            cpu.append((c1 - c0) / len(wheels) * 1e3)
            wall.append((w1 - w0) / len(wheels) * 1e3)
        del got
    engine.dispose()
    return {"wheels": len(wheels), "cpu_ms": cpu, "wall_ms": wall,
            "column": hasattr(fsvc, "order_amplitudes")}  # fmt: skip


def alternate(base: str, schema: str, trees: dict[str, str], pairs: int, repeats: int) -> None:
    res: dict[str, list] = {k: [] for k in trees}
    for p in range(pairs):
        for name, tree in trees.items() if p % 2 == 0 else reversed(trees.items()):
            env = os.environ | {"PYTHONPATH": tree, "OMP_NUM_THREADS": "1"}
            before = os.getloadavg()[0]
            out = subprocess.run(
                [sys.executable, __file__, "measure", schema, "--db", base,
                 "--repeats", str(repeats)],
                env=env, check=True, capture_output=True, text=True,
            ).stdout  # fmt: skip
            r = json.loads(out.strip().splitlines()[-1])
            r["load"] = (before, os.getloadavg()[0])
            res[name].append(r)
            cpu = ", ".join(f"{x:.3f}" for x in r["cpu_ms"])
            wall = ", ".join(f"{x:.3f}" for x in r["wall_ms"])
            print(f"pair {p + 1} {name:6s} column={r['column']} wheels {r['wheels']}: CPU {cpu} "
                  f"ms/wheel; wall {wall} ms/wheel; load {r['load'][0]:.1f}→{r['load'][1]:.1f}",
                  flush=True)  # fmt: skip
    for name, rs in res.items():
        cpu = [x for r in rs for x in r["cpu_ms"]]
        wall = [x for r in rs for x in r["wall_ms"]]
        print(f"{name}: CPU per wheel median {statistics.median(cpu):.3f} ms "
              f"(range {min(cpu):.3f}–{max(cpu):.3f}, {len(cpu)} calls); wall median "
              f"{statistics.median(wall):.3f} ms")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("action", choices=("build", "measure", "alternate", "drop"))
    ap.add_argument("schema", nargs="?")
    ap.add_argument("--db", default=os.environ.get("WHEELPOLY_BENCH_DB", DB))
    ap.add_argument("--trainsets", type=int, default=16)
    ap.add_argument("--before")
    ap.add_argument("--after")
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    if a.action == "build":
        build(a.db, a.trainsets)
    elif a.action == "measure":
        print(json.dumps(measure(a.db, a.schema, a.repeats)))
    elif a.action == "alternate":
        alternate(a.db, a.schema, {"before": a.before, "after": a.after}, a.pairs, a.repeats)
    else:
        drop(a.db, a.schema)


if __name__ == "__main__":
    main()
