"""The CPU of a fleet job's tasks per wheel (issue 17: a 64 000-wheel plan in 10 minutes on two
workers needs the tasks at <= ~18 ms of CPU per wheel).

1. ``capture``: builds the demo trainset on SQLite (the real ingest, as ``fleet_scale.py``),
   runs one fleet job (``{"fleet": true, "adopt": true}``) whose executor runs each task at
   once and keeps its function name and arguments, and pickles them (``--out``);
2. ``replay``: runs the captured tasks again in this process (one warm-up pass, then
   ``--reps`` timed passes, the process-level fit cache emptied before each: a fleet job
   fits each wheel once) and prints the process CPU per wheel of the held-out records
   (``records_group``) and of the forecasts (``forecast_group``: the worker's analysis of
   the latest profile, the shape plan, the forecast, the document); ``--profile`` prints
   cProfile's top functions instead, ``--save`` pickles the results;
3. ``compare OLD_TREE``: replays the same tasks with the code of OLD_TREE (a checkout of the
   code before a change) and this tree, alternately in fresh processes (``--pairs``), and
   compares the results of the last pair (the largest relative difference of any number).

    python benchmarks/fleet_tasks.py capture --out /tmp/tasks.pkl [--trainsets 1]
    python benchmarks/fleet_tasks.py replay /tmp/tasks.pkl [--profile] [--reps 3]
    python benchmarks/fleet_tasks.py compare /tmp/tasks.pkl OLD_TREE [--pairs 3]

The cloned trainsets of ``--trainsets N > 1`` repeat the demo's histories, so the fit cache
serves their records: per-wheel figures of distinct wheels come from ``--trainsets 1``.
"""

from __future__ import annotations

import argparse
import math
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def capture(out: Path, n_trainsets: int) -> None:
    sys.path.insert(0, str(HERE))
    sys.path.insert(0, str(HERE.parent))
    import fleet_scale as fs

    from app.core.config import Settings
    from app.db.models import ForecastJob
    from app.db.session import make_engine, make_sessionmaker
    from app.jobs.tasks import run_forecast_job

    tmp = out.with_suffix(".d")  # the samples the tasks' start references read
    tmp.mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{tmp}/fleet.db"
    fs.build_fleet(url, n_trainsets, tmp)
    s = Settings(data_dir=tmp, database_url=url)
    factory = make_sessionmaker(make_engine(url))
    tasks = []

    with factory() as session:
        job = ForecastJob(request={"fleet": True, "speed_kmh": 300.0, "adopt": True})
        session.add(job)
        session.commit()
        jid = job.id
    assert run_forecast_job(jid, factory, s, fs.TimedInline(capture=tasks)) == "succeeded"
    with open(out, "wb") as f:
        pickle.dump(tasks, f)
    print(f"captured {len(tasks)} tasks of a {64 * n_trainsets}-wheel fleet job: {out}")


def replay(path: Path, reps: int, profile: bool, save: Path | None, tree: Path) -> None:
    sys.path.insert(0, str(tree))
    import app.jobs.tasks as tasks_mod
    import wheelpoly_core.prognosis.calibration as cb

    tasks = pickle.loads(path.read_bytes())

    def run():
        cb._FIT_CACHE.clear()
        cpu = {"records_group": 0.0, "forecast_group": 0.0}
        n = dict.fromkeys(cpu, 0)
        res = []
        for name, args in tasks:
            c0 = time.process_time()
            r = getattr(tasks_mod, name)(*args)
            cpu[name] += time.process_time() - c0
            n[name] += len(r)
            res.append(r)
        return res, cpu, n

    run()  # warm: imports, the screening table, numpy's caches
    if profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        res, _, _ = run()
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(30)
    else:
        for _ in range(reps):
            res, cpu, n = run()
            per = {k: cpu[k] / max(1, n[k]) * 1e3 for k in cpu}
            print(f"records {per['records_group']:.2f} ms/wheel, forecasts "
                  f"{per['forecast_group']:.2f} ms/wheel, tasks "
                  f"{sum(per.values()):.2f} ms/wheel ({n['forecast_group']} wheels) "
                  f"[load {os.getloadavg()[0]:.1f}]", flush=True)  # fmt: skip
    if save is not None:
        save.write_bytes(pickle.dumps(res))


def _largest_difference(a, b) -> float:
    """The largest relative difference of any number of two results (inf: not the same
    structure, keys, strings or None-ness)."""
    import numpy as np

    if type(a) is not type(b):
        return math.inf
    if isinstance(a, dict):
        if a.keys() != b.keys():
            return math.inf
        return max((_largest_difference(a[k], b[k]) for k in a), default=0.0)
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return math.inf
        return max((_largest_difference(x, y) for x, y in zip(a, b, strict=True)), default=0.0)
    if hasattr(a, "text") and hasattr(a, "fields"):  # an Encoded document: its JSON, its fields
        import json

        return max(_largest_difference(json.loads(a.text), json.loads(b.text)),
                   _largest_difference(a.fields, b.fields))  # fmt: skip
    if hasattr(a, "error_db"):  # SkillRecords
        return max(_largest_difference(a.horizon_km.tolist(), b.horizon_km.tolist()),
                   _largest_difference(a.error_db.tolist(), b.error_db.tolist()))  # fmt: skip
    if isinstance(a, float):
        if a == b or (math.isnan(a) and math.isnan(b)):
            return 0.0
        return abs(a - b) / max(abs(a), abs(b))
    if isinstance(a, np.ndarray):
        return _largest_difference(a.tolist(), b.tolist())
    return 0.0 if a == b else math.inf


def compare(path: Path, old: Path, pairs: int) -> None:
    me = [sys.executable, str(Path(__file__).resolve()), "replay", str(path), "--reps", "2"]
    for i in range(pairs):
        for side, tree in (("old", old), ("new", HERE.parent)):
            save = path.with_suffix(f".{side}.res")
            cmd = [*me, "--tree", str(tree)] + (["--save", str(save)] if i == pairs - 1 else [])
            out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd="/")
            print(f"{side}: {out.stdout.strip().splitlines()[-1]}", flush=True)
    a = pickle.loads(path.with_suffix(".old.res").read_bytes())
    b = pickle.loads(path.with_suffix(".new.res").read_bytes())
    print(f"largest relative difference of any number, old vs new: {_largest_difference(a, b):.2e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture")
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--trainsets", type=int, default=1)
    r = sub.add_parser("replay")
    r.add_argument("tasks", type=Path)
    r.add_argument("--reps", type=int, default=3)
    r.add_argument("--profile", action="store_true")
    r.add_argument("--save", type=Path)
    r.add_argument("--tree", type=Path, default=HERE.parent, help="the code to run")
    m = sub.add_parser("compare")
    m.add_argument("tasks", type=Path)
    m.add_argument("old", type=Path, help="a tree with the code before")
    m.add_argument("--pairs", type=int, default=3)
    args = ap.parse_args(argv)
    if args.cmd == "capture":
        capture(args.out, args.trainsets)
    elif args.cmd == "replay":
        replay(args.tasks, args.reps, args.profile, args.save, args.tree)
    else:
        compare(args.tasks, args.old, args.pairs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
