"""Job running for forecasts.

The database is the record of job state: a ``forecast_job`` row is committed before
submission; runners receive the job *id* only; the task loads its inputs by id, writes
``forecast_result`` rows idempotently (unique per job and wheel) and reports progress.
On start-up and every third of the lease, the runner's sweep re-queues jobs whose heartbeat
is older than the lease (once; failed on a second interruption) and submits queued jobs
(:mod:`app.jobs.tasks`: compare-and-set claims, so several processes never both run a job).

Runners: :class:`InlineRunner` (threads in the service) and
:class:`app.jobs.dask_runner.DaskRunner` (``WHEELPOLY_DASK_SCHEDULER``); both run the same
coordinator, only the executor of the per-bogie tasks differs. A process with
``WHEELPOLY_RUN_JOBS=false`` has a :class:`QueueRunner`: it accepts jobs and leaves them queued
for a process that runs them (``wheelpoly run-jobs``: :func:`run_jobs_until`), so the
coordinator of a national fleet's job does not share the memory and the GIL of the processes
that serve reads and uploads.

Two lanes (issue 16, item 9: "keep small jobs moving"): a job whose estimated worker time
(:func:`app.services.forecast_jobs.stored_job_cost_s`) is at most ``small_job_cost_s`` runs in
the *small* lane — its own coordinator threads and, in process, its own task thread(s)
(``small_job_workers``); on Dask its tasks carry a higher scheduler priority
(:data:`SMALL_JOB_PRIORITY`). A one-wheel job then starts at once even while the large lane
is busy with another caller's full-mode job for hours; the large lane is FIFO as before.
Inside the small lane the in-process task threads take the cheapest job's tasks first
(:class:`PriorityThreadExecutor`): a one-wheel job does not wait for every task of a
3 000-wheel screening or a one-car full loop that are small jobs too (a running task is not
pre-empted).
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
import weakref
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Protocol

from sqlalchemy.orm import Session, sessionmaker

from app.db import repositories as repo
from app.db.base import utcnow
from app.db.models import ForecastJob

log = logging.getLogger("wheelpoly.jobs")

Task = Callable[[int, sessionmaker], None]

SMALL, LARGE = "small", "large"
#: Dask task priority of the small lane's tasks (the large lane's are 0; higher runs first)
SMALL_JOB_PRIORITY = 10


class ExecutorUnavailable(RuntimeError):
    """The executor of the tasks cannot take work now (e.g. the Dask scheduler is down):
    the job waits in the queue instead of failing (issue 16, item 14)."""


class JobRunner(Protocol):
    """Runs a job by id, in the background."""

    name: str

    def submit(self, job_id: int) -> None: ...

    def shutdown(self) -> None: ...


class ThreadExecutor:
    """Tasks in a bounded thread pool (the in-process runner's executor)."""

    local = True  # tasks run in this process (they may call back into the database)

    def __init__(self, workers: int):
        self.workers = int(workers)
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="wheelpoly-task")

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def slots(self) -> int:
        """Tasks that run at once (the job's coordinator keeps a few times as many queued)."""
        return getattr(self, "workers", 1)

    @staticmethod
    def as_completed(futures, timeout: float):
        from concurrent.futures import TimeoutError as FuturesTimeout
        from concurrent.futures import as_completed

        try:
            yield from as_completed(futures, timeout=timeout)
        except FuturesTimeout as exc:
            raise TimeoutError(str(exc)) from exc

    @staticmethod
    def running(futures) -> list:
        """The futures whose task has started and not finished."""
        return [f for f in futures if f.running()]

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class PriorityThreadExecutor(ThreadExecutor):
    """Tasks in *workers* threads that take the highest ``priority`` first (FIFO among
    equals): the small lane's executor, where each job submits with the priority of its cost
    (:meth:`InlineRunner._run`), so a one-wheel job's tasks overtake those of a larger small
    job still waiting (a :class:`concurrent.futures.ThreadPoolExecutor` runs them FIFO)."""

    prioritised = True

    def __init__(self, workers: int):
        self.workers = int(workers)
        self._queue: queue.PriorityQueue = queue.PriorityQueue()
        self._seq = itertools.count()
        self._threads = [
            threading.Thread(target=self._work, name=f"wheelpoly-small-task_{i}", daemon=True)
            for i in range(workers)
        ]
        for t in self._threads:
            t.start()

    def submit(self, fn, *args, priority: int = 0):
        f: Future = Future()
        self._queue.put((-int(priority), next(self._seq), f, fn, args))
        return f

    def _work(self) -> None:
        while True:
            _, _, f, fn, args = self._queue.get()
            if f is None:  # shutdown
                return
            if not f.set_running_or_notify_cancel():  # cancelled while waiting
                continue
            try:
                result = fn(*args)
            except BaseException as exc:  # the future carries it, as a pool's would
                f.set_exception(exc)
            else:
                f.set_result(result)

    def shutdown(self) -> None:
        """Cancel the tasks still waiting, let the running ones end, stop the threads."""
        while True:
            try:
                _, _, f, _, _ = self._queue.get_nowait()
            except queue.Empty:
                break
            if f is not None:
                f.cancel()
        for _ in self._threads:
            self._queue.put((float("inf"), next(self._seq), None, None, None))
        for t in self._threads:
            t.join()


def job_priority(cost_s: float | None) -> int:
    """The small lane's task priority of a job estimated at *cost_s*: the cheaper, the
    higher (milliseconds, negated)."""
    return 0 if cost_s is None else -round(cost_s * 1000)


class PriorityView:
    """An executor seen with one task priority: ``submit`` passes ``priority=`` to *base*
    (a :class:`app.jobs.dask_runner.DaskExecutor`); everything else is *base*'s. Its
    ``shutdown`` does nothing (the base belongs to the runner)."""

    def __init__(self, base, priority: int):
        self._base = base
        self.priority = int(priority)

    def submit(self, fn, *args):
        return self._base.submit(fn, *args, priority=self.priority)

    def shutdown(self) -> None:
        pass

    def __getattr__(self, name):
        return getattr(self._base, name)


def make_forecast_task(settings, executor) -> Task:
    """The forecast task (:func:`app.jobs.tasks.run_forecast_job`) on *executor*."""
    from app.jobs.tasks import run_forecast_job

    def task(job_id: int, factory: sessionmaker) -> None:
        run_forecast_job(job_id, factory, settings, executor, claimed=True)

    return task


#: Runners whose periodic sweep is running (a process normally has one; tests stop every
#: one left behind, e.g. by an app whose lifespan started twice).
_SWEEPING: weakref.WeakSet = weakref.WeakSet()


def stop_all_sweeps() -> None:
    """Stop the periodic sweep of every runner of this process."""
    for runner in list(_SWEEPING):
        runner.stop_sweeping()


class InlineRunner:
    """Runs jobs in the service process: coordinators in a small thread pool, their tasks in
    a bounded pool of ``settings.forecast_workers`` threads (or *task* for tests); small jobs
    in their own lane (module docstring): two coordinator threads and
    ``settings.small_job_workers`` task threads."""

    name = "inline"

    def __init__(
        self,
        session_factory: sessionmaker,
        task: Task | None = None,
        workers: int = 1,
        settings=None,
    ):
        from app.core.config import Settings

        self._factory = session_factory
        self.settings = settings or Settings()
        self._executor = self._small_executor = None
        small_task = task
        if task is None:
            self._executor = self._make_executor()
            self._small_executor = self._make_small_executor()
            task = make_forecast_task(self.settings, self._executor)
            small_task = make_forecast_task(self.settings, self._small_executor)
        self._task = task
        self._small_task = small_task
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="wheelpoly-job")
        self._small_pool = ThreadPoolExecutor(
            max_workers=2, thread_name_prefix="wheelpoly-small-job"
        )
        self.futures: dict[int, Future] = {}
        self.lanes: dict[int, str] = {}
        self._stop = threading.Event()
        self._sweeper: threading.Thread | None = None

    def _make_executor(self):
        return ThreadExecutor(self.settings.forecast_workers)

    def _make_small_executor(self):
        return PriorityThreadExecutor(self.settings.small_job_workers)

    def use_executor(self, executor, small_executor=None) -> None:
        """Run both lanes' tasks on *executor* (and *small_executor* for the small lane when
        given), shutting down the ones they replace (tests: an executor with faults)."""
        for old in {id(e): e for e in (self._executor, self._small_executor) if e}.values():
            if old not in (executor, small_executor):
                old.shutdown()
        self._executor = executor
        self._small_executor = small_executor or executor
        self._task = make_forecast_task(self.settings, self._executor)
        self._small_task = make_forecast_task(self.settings, self._small_executor)

    def lane(self, session: Session, job_id: int) -> str:
        """:data:`SMALL` when job *job_id*'s estimated cost is at most
        ``settings.small_job_cost_s``, else :data:`LARGE` (also when it cannot be estimated)."""
        return self._lane_and_cost(session, job_id)[0]

    def _lane_and_cost(self, session: Session, job_id: int) -> tuple[str, float | None]:
        from app.services.forecast_jobs import stored_job_cost_s

        limit = self.settings.small_job_cost_s
        job = session.get(ForecastJob, job_id)
        if job is None or limit <= 0:
            return LARGE, None
        cost = stored_job_cost_s(session, job)
        return (SMALL if cost is not None and cost <= limit else LARGE), cost

    def submit(self, job_id: int) -> None:
        with self._factory() as session:
            repo.mark_runner(session, job_id, self.name)
            session.commit()
            lane, cost = self._lane_and_cost(session, job_id)
            session.rollback()
        self.lanes[job_id] = lane
        pool = self._small_pool if lane == SMALL else self._pool
        self.futures[job_id] = pool.submit(self._run, job_id, lane, cost)

    def readiness(self) -> str | None:
        """None when the runner can take work, else the reason (``/readyz``)."""
        check = getattr(self._executor, "readiness", None)
        return None if check is None else check()

    def _run(self, job_id: int, lane: str = LARGE, cost_s: float | None = None) -> None:
        from app.jobs.tasks import OWNER, claim

        try:
            cause = self.readiness()
            if cause is not None:  # left queued; the sweep submits it again
                self._report_unavailable(cause)
                return
            if not claim(self._factory, job_id):
                return  # cancelled, finished or taken by another process
            task = self._task
            if lane == SMALL:
                task = self._small_task
                if getattr(self._small_executor, "prioritised", False):
                    # the cheaper job's tasks first inside the lane
                    view = PriorityView(self._small_executor, job_priority(cost_s))
                    task = make_forecast_task(self.settings, view)
            task(job_id, self._factory)
        except ExecutorUnavailable as exc:  # lost during the job: back to the queue
            self._report_unavailable(str(exc))
            from app.db.session import writing

            with self._factory() as session, writing(session):
                if repo.requeue_running_job(
                    session, job_id, OWNER, f"waiting for the runner: {exc}"
                ):
                    log.warning("job %s back in the queue: %s", job_id, exc)
                session.commit()
        except Exception as exc:  # the job row records the failure
            log.exception("job %s failed", job_id)
            with self._factory() as session:
                job = session.get(ForecastJob, job_id)
                if job is not None and job.status == "running":
                    job.status = "failed"
                    job.error = f"{type(exc).__name__}: {exc}"[:2000]
                    job.finished_at = utcnow()
                    session.commit()

    def _report_unavailable(self, cause: str) -> None:
        """Log the executor's outage once per change of cause (not once per job)."""
        if getattr(self, "_last_outage", None) != cause:
            self._last_outage = cause
            log.warning("forecast jobs wait in the queue: %s", cause)

    def sweep(self) -> list[int]:
        """Take over stale running jobs (re-queue once) and submit every queued job (the
        claim makes a double submission harmless)."""
        from app.jobs.tasks import recover_stale

        recover_stale(self._factory, self.settings.forecast_lease_s)
        with self._factory() as session:
            queued = repo.queued_job_ids(session)
        for jid in queued:
            f = self.futures.get(jid)
            if f is None or f.done():
                self.submit(jid)
        return queued

    def start_sweeping(self, interval_s: float | None = None) -> None:
        """Sweep now and then every *interval_s* (default a third of the lease) in a thread."""
        interval = interval_s or self.settings.forecast_lease_s / 3.0

        def loop():
            while not self._stop.wait(interval):
                try:
                    self.sweep()
                except Exception as exc:  # the next sweep tries again: one line, no traceback
                    if self._stop.is_set():
                        return
                    log.warning("job sweep failed (retried in %.0f s): %s: %s", interval,
                                type(exc).__name__, " ".join(str(exc).split())[:300])  # fmt: skip

        self.sweep()
        self._sweeper = threading.Thread(target=loop, name="wheelpoly-sweep", daemon=True)
        self._sweeper.start()
        _SWEEPING.add(self)

    def stop_sweeping(self) -> None:
        """Stop the periodic sweep (jobs already submitted keep running)."""
        _SWEEPING.discard(self)
        self._stop.set()
        if self._sweeper is not None:
            self._sweeper.join(timeout=5)

    def shutdown(self) -> None:
        _SWEEPING.discard(self)
        self._stop.set()
        self._pool.shutdown(wait=True, cancel_futures=False)
        self._small_pool.shutdown(wait=True, cancel_futures=False)
        for executor in {id(e): e for e in (self._executor, self._small_executor) if e}.values():
            executor.shutdown()


class QueueRunner:
    """The runner of a process that runs no jobs (``settings.run_jobs`` false): a job it is
    given stays queued (committed by the route) for the sweep of a process that runs jobs
    (``wheelpoly run-jobs``); it neither claims, sweeps nor re-queues anything."""

    name = "queue"

    def __init__(self, session_factory: sessionmaker | None = None, settings=None):
        self.settings = settings

    def submit(self, job_id: int) -> None:
        """Nothing: the job's row, committed ``queued``, is the hand-over."""

    def readiness(self) -> str | None:
        return None

    def start_sweeping(self, interval_s: float | None = None) -> None:
        """Nothing: a process that runs jobs sweeps the queue."""

    def stop_sweeping(self) -> None:
        pass

    def shutdown(self) -> None:
        pass


def make_runner(session_factory: sessionmaker, settings) -> JobRunner:
    """:class:`QueueRunner` when ``settings.run_jobs`` is false; else the Dask runner when
    ``settings.dask_scheduler`` is set, else the in-process one."""
    if not settings.run_jobs:
        return QueueRunner(session_factory, settings)
    if settings.dask_scheduler:
        from app.jobs.dask_runner import DaskRunner

        return DaskRunner(session_factory, settings=settings)
    return InlineRunner(session_factory, settings=settings, workers=2)


def recover_interrupted(session: Session, lease_s: float = 30.0) -> list[int]:
    """Re-queue (once; then fail) jobs left ``running`` whose heartbeat is older than
    *lease_s* (:func:`app.jobs.tasks.recover_stale`); returns the re-queued ids."""
    from sqlalchemy.orm import sessionmaker as _sm

    from app.jobs.tasks import recover_stale

    session.commit()
    return recover_stale(_sm(bind=session.get_bind()), lease_s)


def run_jobs_until(session_factory: sessionmaker, settings, stop: threading.Event,
                   interval_s: float | None = None) -> None:  # fmt: skip
    """Run this process as a job runner (``wheelpoly run-jobs``) until *stop* is set: the
    runner of *settings* (in-process or Dask; ``run_jobs`` is implied) sweeps the queue now
    and every *interval_s* (default a third of the lease), claims what is queued and
    re-queues what another process left stale; on *stop* it stops taking jobs and waits for
    the jobs it runs (their leases keep them from being taken over meanwhile).

    It also drains the deferred forecast refresh queue (:func:`app.services.forecasts.
    drain_until`, on a thread of its own): service processes started with
    ``forecast_refresh_drain`` false leave it to this process, so their uploads do not
    share the GIL with the refreshes; on *stop* the batch being refreshed is committed
    first."""
    from app.services.forecasts import drain_until

    if not settings.run_jobs:
        settings = settings.model_copy(update={"run_jobs": True})
    from app.core.preload import freeze_heap
    from app.services.forecast_warmup import warm_up

    runner = make_runner(session_factory, settings)
    warmer = warm_up(session_factory, settings)  # its drain refreshes as uploads do
    if settings.gc_freeze:
        freeze_heap()
    drainer = threading.Thread(
        target=drain_until, args=(session_factory.kw["bind"], settings, stop),
        name="wheelpoly-refresh", daemon=True,
    )  # fmt: skip
    runner.start_sweeping(interval_s)
    drainer.start()
    try:
        stop.wait()
    finally:
        runner.stop_sweeping()
        if warmer is not None:
            warmer.stop()
        drainer.join()
        runner.shutdown()
