"""Small jobs keep moving (issue 16, item 9): a job whose estimated worker time is at most
``small_job_cost_s`` runs in its own lane — its own coordinator threads and task thread in
process, a higher task priority on Dask — so a one-wheel forecast is not queued behind
another caller's hours-long full-mode job.

Each test fails before the lanes existed: the coordinator pool (2 threads) or the task pool
(``forecast_workers`` threads) was shared first-come first-served."""

from __future__ import annotations

import threading
import time

import pytest

from app.db.models import ForecastJob
from tests.app.fleet_helpers import TRAINSET, load_fleet
from tests.app.helpers import wait_for

pytestmark = pytest.mark.committed  # runner threads read and write through their own sessions

WAIT_S = 60.0  # only stops a hung test; every wait is on a state


def _wait(predicate, what: str, timeout_s: float = WAIT_S):
    return wait_for(predicate, what, timeout_s, poll_s=0.02)


def _job(factory, request: dict, n_wheels: int) -> int:
    with factory() as s:
        job = ForecastJob(request=request, status="queued", n_wheels=n_wheels)
        s.add(job)
        s.commit()
        return job.id


def _status(factory, jid: int) -> str:
    with factory() as s:
        return s.get(ForecastJob, jid).status


FULL_CAR = {"trainset": TRAINSET, "mode": "full", "speed_kmh": 300.0}  # 8 × 50 × 11 × 0.025 s


def test_full_cost_estimate_counts_the_loop_defaults(app, settings):
    """A full job that leaves iterations and revolutions out runs WearLoopConfig's defaults
    (50 iterations of 10 worn revolutions + 1 run-in): the estimate counts the same,
    8 cars × 50 × 11 × 0.025 s = 110 s at 300 km/h."""
    from app.schemas.forecasts import ForecastIn
    from app.services.forecast_jobs import estimate_cost_s

    factory = app.state.sessionmaker
    load_fleet(factory, settings)
    with factory() as s:
        cost, how = estimate_cost_s(s, ForecastIn(**FULL_CAR), 64)
    assert cost == pytest.approx(110.0, rel=1e-12) and "(10 + 1 run-in)" in how
    assert "0.025 s per car-revolution at 300 km/h" in how


@pytest.mark.parametrize(
    ("speed", "per_revolution"),
    [(300.0, 0.025), (150.0, 0.05), (100.0, 0.075), (30.0, 0.25)],
)
def test_full_cost_per_revolution_grows_as_the_speed_falls(speed, per_revolution):
    """The engine's time step is fixed, so a revolution at 30 km/h takes 10× the steps of one
    at 300 km/h: 0.025 s × 300 / v (benchmarks/job_cost.py: medians 0.025-0.031, 0.064-0.093
    and 0.21-0.28 s at 300, 100 and 30 km/h; one 0.5 s at every speed before)."""
    from app.services.forecast_jobs import full_s_per_car_revolution

    assert full_s_per_car_revolution(speed) == pytest.approx(per_revolution, rel=1e-12)


def test_screening_cost_estimate_per_wheel():
    """0.02 s per wheel (benchmarks/job_cost.py: medians 12-17 ms at 64 wheels; was 0.03 s)."""
    from app.schemas.forecasts import ForecastIn
    from app.services.forecast_jobs import estimate_cost_s

    body = ForecastIn(trainset=TRAINSET, speed_kmh=300.0)
    cost, how = estimate_cost_s(None, body, 64)  # a screening estimate reads no database
    assert cost == pytest.approx(1.28, rel=1e-12) and how == "64 wheels × 0.02 s"
    assert estimate_cost_s(None, body, 3000)[0] == pytest.approx(60.0)  # the small lane's edge


def test_lane_follows_the_cost_estimate(app, settings):
    from app.jobs.runner import LARGE, SMALL, InlineRunner

    factory = app.state.sessionmaker
    keys = load_fleet(factory, settings)
    one = _job(factory, {"wheels": keys[:1], "speed_kmh": 300.0}, 1)  # 1 × 0.02 s
    trainset = _job(factory, {"trainset": TRAINSET, "speed_kmh": 300.0}, 64)  # 1.28 s
    full = _job(factory, FULL_CAR, 64)  # 110 s
    # 1 car × 2 iterations × (3 + 1) revolutions × 0.25 s at 30 km/h = 2 s
    short_full = _job(factory, {"wheels": keys[:2], "mode": "full", "speed_kmh": 30.0,
                                "iterations": 2, "revolutions": 3}, 2)  # fmt: skip
    broken = _job(factory, {"speed_kmh": "fast"}, 1)  # no longer reads as a request
    cases = [(one, SMALL), (trainset, SMALL), (full, LARGE), (short_full, SMALL), (broken, LARGE)]
    runner = InlineRunner(factory, task=lambda *a: None, settings=settings)
    off = InlineRunner(
        factory, task=lambda *a: None, settings=settings.model_copy(update={"small_job_cost_s": 0})
    )
    tight = InlineRunner(
        factory, task=lambda *a: None, settings=settings.model_copy(update={"small_job_cost_s": 2})
    )
    try:
        with factory() as s:
            assert [runner.lane(s, jid) for jid, _ in cases] == [lane for _, lane in cases]
            assert {off.lane(s, jid) for jid, _ in cases} == {LARGE}  # 0 turns the lane off
            assert tight.lane(s, short_full) == SMALL  # at most the limit: 2 s ≤ 2 s
            assert tight.lane(s, trainset) == SMALL  # 1.28 s ≤ 2 s
            assert tight.lane(s, full) == LARGE
    finally:
        for r in (runner, off, tight):
            r.shutdown()


def test_a_small_job_starts_while_both_large_coordinators_are_busy(app, settings):
    """Two large jobs hold the large lane's two coordinator threads; a one-wheel job starts
    and ends at once (before: it waited for one of them to finish)."""
    from app.jobs.runner import InlineRunner

    factory = app.state.sessionmaker
    keys = load_fleet(factory, settings)
    release = threading.Event()
    started: list[int] = []
    large = {_job(factory, FULL_CAR, 64), _job(factory, FULL_CAR, 64)}

    def task(job_id, _factory):
        started.append(job_id)
        if job_id in large:
            release.wait(WAIT_S)

    runner = InlineRunner(factory, task=task, workers=2, settings=settings)
    try:
        for jid in sorted(large):
            runner.submit(jid)
        _wait(lambda: large <= set(started), "both large jobs to start")
        small = _job(factory, {"wheels": keys[:1], "speed_kmh": 300.0}, 1)
        runner.submit(small)
        runner.futures[small].result(timeout=WAIT_S)
        assert small in started
        assert not any(runner.futures[j].done() for j in large)  # still running
    finally:
        release.set()
        runner.shutdown()


def test_a_one_wheel_forecast_is_not_queued_behind_a_full_job(app, settings, monkeypatch):
    """The real coordinator: a full-mode car task holds the only large-lane task thread (as
    an hours-long car would); a one-wheel screening job's task runs on the small lane's own
    thread and the job succeeds (before: its task waited in the same pool)."""
    import app.jobs.tasks as tasks
    from app.jobs.runner import InlineRunner

    factory = app.state.sessionmaker
    keys = load_fleet(factory, settings)
    in_car = threading.Event()
    release = threading.Event()

    def endless_car(*args, **kwargs):
        in_car.set()
        release.wait(WAIT_S)
        raise RuntimeError("stopped by the test")

    monkeypatch.setattr(tasks, "full_car_group", endless_car)
    s = settings.model_copy(update={"forecast_workers": 1, "forecast_task_timeout_s": 600.0})
    runner = InlineRunner(factory, settings=s, workers=2)
    car1 = [k for k in keys if k.startswith(f"{TRAINSET}/1/")]
    try:
        # one car's default loop at 30 km/h: 50 × 11 × 0.25 s = 137.5 s, the large lane
        big = _job(factory, {"wheels": car1, "mode": "full", "speed_kmh": 30.0}, len(car1))
        runner.submit(big)
        _wait(in_car.is_set, "the full job's car task to start")
        small = _job(factory, {"wheels": keys[-1:], "speed_kmh": 300.0}, 1)
        runner.submit(small)
        runner.futures[small].result(timeout=WAIT_S)
        assert _status(factory, small) == "succeeded"
        assert _status(factory, big) == "running"
        assert (runner.lanes[big], runner.lanes[small]) == ("large", "small")
    finally:
        release.set()
        runner.shutdown()


class _Client:
    """A stand-in ``distributed.Client`` that records each submission's keyword arguments."""

    status = "running"

    def __init__(self):
        self.calls: list[dict] = []

    def submit(self, fn, *args, **kwargs):
        self.calls.append(kwargs)
        return None


def test_dask_small_lane_tasks_carry_a_higher_priority(app, settings):
    from app.jobs.dask_runner import DaskRunner
    from app.jobs.runner import SMALL_JOB_PRIORITY

    client = _Client()
    runner = DaskRunner(
        app.state.sessionmaker, settings=settings.model_copy(update={"dask_scheduler": "x"}),
        client=client,
    )  # fmt: skip
    try:
        runner._executor.submit(print, 1)
        runner._small_executor.submit(print, 2)
        assert [c["priority"] for c in client.calls] == [0, SMALL_JOB_PRIORITY]
        assert all(c["pure"] is False for c in client.calls)
        assert SMALL_JOB_PRIORITY > 0  # distributed runs higher priorities first
        assert runner._small_executor.local is False  # the rest is the shared executor's
    finally:
        runner._executor.client = None  # nothing to close
        runner.shutdown()


def test_dask_runs_the_small_lane_first(settings):
    """On a real (in-process, one-thread) cluster, with the worker busy, a small-lane task
    submitted after five large-lane tasks runs before those still in the scheduler's queue
    (the order among the ones already on the worker is the worker's: not asserted).
    (The priority orders the scheduler's queue: a task already sent to a worker is not
    overtaken. Which ones are sent early is Dask's queuing heuristic — the first tasks of a
    group, until it counts as "root-ish" (more tasks than 2 × threads); seen here: two.)"""
    distributed = pytest.importorskip("distributed")
    import dask

    from app.jobs.dask_runner import DaskExecutor
    from app.jobs.runner import SMALL_JOB_PRIORITY, PriorityView

    with (
        dask.config.set({"distributed.scheduler.worker-saturation": 1.0}),  # the default 1.1
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster, set_as_default=False) as client,
    ):
        ex = DaskExecutor(client)
        gate = distributed.Event("gate", client=client)
        order = distributed.Queue("order", client=client)

        def blocker():
            distributed.Event("gate").wait(WAIT_S)

        def mark(name):
            distributed.Queue("order").put(name)

        first = ex.submit(blocker)
        _wait(lambda: client.processing() and any(client.processing().values()), "the blocker")
        late = [ex.submit(mark, f"large{i}") for i in range(5)]
        small = PriorityView(ex, SMALL_JOB_PRIORITY).submit(mark, "small")
        keys = [f.key for f in (*late, small)]

        def known(dask_scheduler, keys=keys):
            return all(k in dask_scheduler.tasks for k in keys)

        _wait(lambda: client.run_on_scheduler(known), "the scheduler to hold every task")
        gate.set()
        distributed.wait([first, *late, small], timeout=WAIT_S)
        got = [order.get(timeout=WAIT_S) for _ in range(6)]
        assert got.index("small") <= 2, got  # before three of the five (FIFO: after all)
        assert sorted(g for g in got if g != "small") == [f"large{i}" for i in range(5)]


def test_a_one_wheel_job_overtakes_the_tasks_of_a_larger_small_job(app, settings, monkeypatch):
    """Inside the small lane the cheaper job's tasks go first: a one-wheel job submitted while
    a trainset screening (16 bogie tasks, here 0.25 s each) holds the lane's task thread has
    its forecast run after a few of them, not after all 16 (FIFO before: and a 3 000-wheel
    screening, or a one-car full loop of up to a minute, is a small job too). The task
    running is not pre-empted."""
    import app.jobs.tasks as tasks
    from app.jobs.runner import InlineRunner

    factory = app.state.sessionmaker
    keys = load_fleet(factory, settings)
    real = tasks.forecast_group
    started = threading.Event()
    order: list[int] = []  # wheels per forecast task, in the order the thread ran them

    def slow_group(payload, *args, **kwargs):
        order.append(len(payload))
        if len(payload) > 1:  # a bogie of the trainset job (the one-wheel job's has one)
            started.set()
            time.sleep(0.25)
        return real(payload, *args, **kwargs)

    monkeypatch.setattr(tasks, "forecast_group", slow_group)
    runner = InlineRunner(factory, settings=settings, workers=2)
    try:
        big = _job(factory, {"trainset": TRAINSET, "speed_kmh": 300.0}, 64)  # 1.28 s
        runner.submit(big)
        _wait(started.is_set, "the trainset job's first forecast task")
        small = _job(factory, {"wheels": keys[-1:], "speed_kmh": 300.0}, 1)  # 0.02 s
        runner.submit(small)
        assert (runner.lanes[big], runner.lanes[small]) == ("small", "small")
        runner.futures[small].result(timeout=WAIT_S)
        runner.futures[big].result(timeout=WAIT_S)
        assert (_status(factory, small), _status(factory, big)) == ("succeeded", "succeeded")
        assert sorted(order) == [1] + [4] * 16
        # its records task and then its forecast each wait for the one task running (FIFO:
        # after all 16); the slack is for a loaded machine's coordinator threads
        assert order.index(1) < 10, order
    finally:
        runner.shutdown()
