"""Job running for forecasts.

The database is the record of job state: a ``forecast_job`` row is committed before
submission; runners receive the job *id* only; the task loads its inputs by id, writes
``forecast_result`` rows idempotently (unique per job and wheel) and reports progress.
On start-up :func:`recover_interrupted` fails jobs left ``running`` by a dead process.

Only the in-process runner exists yet; the forecast task itself and a Dask runner are later
work (the task below fails the job with an explicit message instead of pretending).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Protocol

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from app.db.base import utcnow
from app.db.models import ForecastJob

log = logging.getLogger("wheelpoly.jobs")

Task = Callable[[int, sessionmaker], None]


class JobRunner(Protocol):
    """Runs a job by id, in the background."""

    name: str

    def submit(self, job_id: int) -> None: ...

    def shutdown(self) -> None: ...


def run_forecast(job_id: int, session_factory: sessionmaker) -> None:
    """The forecast task (placeholder until the forecasting issue lands): marks the job
    failed with an explicit message."""
    with session_factory() as session:
        job = session.get(ForecastJob, job_id)
        if job is None:
            return
        job.status = "failed"
        job.error = "forecasting is not implemented in this version"
        job.finished_at = utcnow()
        session.commit()


class InlineRunner:
    """Runs tasks in a small thread pool inside the service process."""

    name = "inline"

    def __init__(self, session_factory: sessionmaker, task: Task = run_forecast, workers: int = 1):
        self._factory = session_factory
        self._task = task
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="wheelpoly-job")
        self.futures: dict[int, Future] = {}

    def submit(self, job_id: int) -> None:
        with self._factory() as session:
            session.execute(
                update(ForecastJob).where(ForecastJob.id == job_id).values(runner=self.name)
            )
            session.commit()
        self.futures[job_id] = self._pool.submit(self._run, job_id)

    def _run(self, job_id: int) -> None:
        try:
            with self._factory() as session:
                job = session.get(ForecastJob, job_id)
                if job is None or job.status != "queued":
                    return
                job.status = "running"
                job.started_at = utcnow()
                session.commit()
            self._task(job_id, self._factory)
        except Exception as exc:  # the job row records the failure
            log.exception("job %s failed", job_id)
            with self._factory() as session:
                job = session.get(ForecastJob, job_id)
                if job is not None:
                    job.status = "failed"
                    job.error = f"{type(exc).__name__}: {exc}"[:2000]
                    job.finished_at = utcnow()
                    session.commit()

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=False)


def recover_interrupted(session: Session) -> list[int]:
    """Fail jobs left ``running`` by a process that died; re-queue nothing silently."""
    ids = list(session.scalars(select(ForecastJob.id).where(ForecastJob.status == "running")))
    if ids:
        session.execute(
            update(ForecastJob)
            .where(ForecastJob.id.in_(ids))
            .values(
                status="failed",
                error="interrupted: the service stopped while it ran",
                finished_at=utcnow(),
            )
        )
    session.commit()
    return ids
