"""The forecast jobs' cost constants measured (issue 16, item 9): the service estimates a job's
worker time before it accepts it (``app.services.forecast_jobs.estimate_cost_s``) as

- screening: wheels × ``SCREENING_S_PER_WHEEL``;
- full: cars × iterations × (revolutions + 1 run-in) × the CPU of one car-revolution at the
  job's speed (``full_s_per_car_revolution``: ∝ 1 / speed, as the engine's time step is
  fixed: a revolution at 30 km/h takes 10× the steps of one at 300),

and refuses a job above ``WHEELPOLY_MAX_JOB_COST_S`` (422) and runs one at most
``WHEELPOLY_SMALL_JOB_COST_S`` in the small lane. This script builds the demo trainset (64
wheels, the real ingest) on a temporary SQLite database and runs real jobs through the job
coordinator (:func:`app.jobs.tasks.run_forecast_job`) with an executor that runs each task in
this process at once, so the process CPU time (``time.process_time``, all threads) is the
job's whole worker time: coordinator and tasks.

- screening: the whole trainset as one job (one untimed warm-up job first: imports, the
  screening table), CPU per wheel;
- full: car 1 (8 wheels) at each of ``--speeds`` (one untimed warm-up job of one iteration
  first at each, with the timed runs' revolutions: the compiled kernels loaded from their
  cache; the first timed job at a speed still costs up to 2× the next, so take the medians
  of ``--reps`` ≥ 3) at ``--iterations`` and
  twice that many iterations: the CPU per car-revolution of the longer job (what the estimate
  assumes: the job's start and forecasts included) and the marginal CPU per car-revolution
  between the two (the loop alone); then the least-squares line through the speeds.

It prints measured vs assumed and their ratio. CPU, not wall time: the machine may be shared
(the load average is printed).

    python benchmarks/job_cost.py [--reps 3] [--iterations 2] [--revolutions 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))


def _run(factory, settings, request: dict, n_wheels: int) -> tuple[float, str]:
    from fleet_scale import TimedInline  # each task at once in this thread

    from app.db.models import ForecastJob
    from app.jobs.tasks import run_forecast_job

    with factory() as s:
        job = ForecastJob(request=request, status="queued", n_wheels=n_wheels)
        s.add(job)
        s.commit()
        jid = job.id
    c0 = time.process_time()
    status = run_forecast_job(jid, factory, settings, TimedInline())
    return time.process_time() - c0, str(status)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=3, help="timed runs of each kind")
    ap.add_argument("--iterations", type=int, default=2, help="full: iterations of the short run")
    ap.add_argument("--revolutions", type=int, default=10, help="full: worn revolutions")
    ap.add_argument("--speeds", type=float, nargs="+", default=[300.0, 100.0, 30.0],
                    help="full: running speeds [km/h]")  # fmt: skip
    ap.add_argument("--skip-full", action="store_true", help="screening only")
    args = ap.parse_args()

    from app import demo
    from app.core.config import Settings
    from app.db.migrate import upgrade
    from app.db.session import make_engine, make_sessionmaker
    from app.services.forecast_jobs import (
        FULL_S_PER_CAR_REVOLUTION_AT_300,
        SCREENING_S_PER_WHEEL,
        full_s_per_car_revolution,
    )

    tmp = Path(tempfile.mkdtemp(prefix="job_cost-"))
    url = f"sqlite:///{tmp}/fleet.db"
    upgrade(url)
    settings = Settings(data_dir=tmp, database_url=url, forecast_on_upload=False,
                        forecast_task_timeout_s=1e6, shape_choice_interval_s=0)  # fmt: skip
    factory = make_sessionmaker(make_engine(url))
    demo.load_demo(factory, settings, with_recordings=False)
    wheels = [w.key for w in demo.fleet_model().wheels]
    car1 = [w.key for w in demo.fleet_model().wheels if w.car == 1]
    print(f"demo trainset {demo.TRAINSET}: {len(wheels)} wheels, car 1: {len(car1)} wheels")

    screening = {"trainset": demo.TRAINSET, "speed_kmh": 300.0}
    _run(factory, settings, screening, len(wheels))  # warm-up
    per_wheel = []
    for _ in range(args.reps):
        cpu, status = _run(factory, settings, screening, len(wheels))
        per_wheel.append(cpu / len(wheels))
        print(f"screening job: {cpu:.2f} s CPU, {cpu / len(wheels) * 1e3:.1f} ms per wheel "
              f"({status}) [load {os.getloadavg()[0]:.1f}]", flush=True)  # fmt: skip
    med = sorted(per_wheel)[len(per_wheel) // 2]
    ratio = SCREENING_S_PER_WHEEL / med
    print(
        f"SCREENING_S_PER_WHEEL: assumed {SCREENING_S_PER_WHEEL} s, measured {med:.4f} s "
        f"(median of {args.reps}): assumed / measured = {ratio:.2f}"
    )
    if args.skip_full:
        return

    r = args.revolutions
    a, b = args.iterations, 2 * args.iterations
    measured = {}
    for v in args.speeds:
        warm = {"wheels": car1, "mode": "full", "speed_kmh": v, "iterations": 1,
                "revolutions": r}  # fmt: skip
        cpu, _ = _run(factory, settings, warm, len(car1))  # kernels loaded, this run's rail
        print(f"full job at {v:g} km/h, warm-up (1 iteration × ({r} + 1) revolutions): "
              f"{cpu:.1f} s CPU")  # fmt: skip
        runs: dict[int, list[float]] = {}
        for _ in range(args.reps):
            for n_it in (a, b):
                full = {"wheels": car1, "mode": "full", "speed_kmh": v, "iterations": n_it,
                        "revolutions": r}  # fmt: skip
                cpu, status = _run(factory, settings, full, len(car1))
                runs.setdefault(n_it, []).append(cpu)
                print(f"  1 car, {n_it} iterations × ({r} + 1) revolutions: {cpu:.2f} s CPU, "
                      f"{cpu / (n_it * (r + 1)):.3f} s per car-revolution ({status}) "
                      f"[load {os.getloadavg()[0]:.1f}]", flush=True)  # fmt: skip
        med_a, med_b = (sorted(runs[n])[len(runs[n]) // 2] for n in (a, b))
        whole = med_b / (b * (r + 1))
        marginal = (med_b - med_a) / ((b - a) * (r + 1))
        measured[v] = whole
        assumed = full_s_per_car_revolution(v)
        print(f"  at {v:g} km/h: measured {whole:.3f} s per car-revolution (whole job of {b} "
              f"iterations, medians), {marginal:.3f} s marginal ({a} -> {b} iterations); "
              f"assumed {assumed:.3f} s: assumed / measured = {assumed / whole:.2f}")  # fmt: skip
    if len(measured) >= 2:  # least squares of s = fixed + steps · (300 / v)
        import numpy as np

        x = np.array([300.0 / v for v in measured])
        y = np.array(list(measured.values()))
        steps, fixed = np.polyfit(x, y, 1)
        print(
            f"fit s per car-revolution = {fixed:.4f} + {steps:.4f} × (300 km/h / v); "
            f"assumed 0 + {FULL_S_PER_CAR_REVOLUTION_AT_300} × (300 km/h / v)"
        )


if __name__ == "__main__":
    main()
