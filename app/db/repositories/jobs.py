"""Forecast jobs and their per-wheel results: the compare-and-set statements of the lease
(claim, heartbeat, take-over, finish) and the idempotent result rows."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import select, text, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db.base import utcnow
from app.db.models import ForecastJob, ForecastResult, Wheel

__all__ = [
    "add_result",
    "add_results",
    "any_result_ok",
    "beat",
    "cancel_job",
    "claim_job",
    "count_active_jobs",
    "count_results",
    "done_wheel_ids",
    "fast_compression",
    "job_by_idempotency_key",
    "job_results",
    "job_step",
    "lock_job_creation",
    "mark_runner",
    "queued_job_ids",
    "stale_jobs",
    "take_over",
]


def job_by_idempotency_key(session: Session, key: str) -> ForecastJob | None:
    return session.scalar(select(ForecastJob).where(ForecastJob.idempotency_key == key))


def cancel_job(session: Session, job_id: int) -> None:
    """Set a queued or running job ``cancelled`` (no commit)."""
    session.execute(
        update(ForecastJob)
        .where(ForecastJob.id == job_id, ForecastJob.status.in_(("queued", "running")))
        .values(status="cancelled", finished_at=utcnow(), lease_owner=None)
    )


def job_results(session: Session, job_id: int):
    """(wheel key, error, result document, km to alarm) of each result of the job, in
    position order."""
    return session.execute(
        select(Wheel.key, ForecastResult.error, ForecastResult.result, ForecastResult.km_to_alarm)
        .join(Wheel, Wheel.id == ForecastResult.wheel_id)
        .where(ForecastResult.job_id == job_id)
        .order_by(Wheel.car, Wheel.axle, Wheel.side)
    ).all()


def mark_runner(session: Session, job_id: int, runner: str) -> None:
    session.execute(
        update(ForecastJob)
        .where(ForecastJob.id == job_id, ForecastJob.status == "queued")
        .values(runner=runner)
    )


def queued_job_ids(session: Session) -> list[int]:
    return list(session.scalars(select(ForecastJob.id).where(ForecastJob.status == "queued")))


def claim_job(session: Session, job_id: int, owner: str, now: datetime) -> bool:
    """Take a queued job (compare-and-set; no commit): True when this caller got it."""
    res = session.execute(
        update(ForecastJob)
        .where(ForecastJob.id == job_id, ForecastJob.status == "queued")
        .values(
            status="running",
            lease_owner=owner,
            heartbeat_at=now,
            attempts=ForecastJob.attempts + 1,
            started_at=now,
        )
    )
    return res.rowcount == 1


def stale_jobs(session: Session, cutoff: datetime) -> list[tuple[int, str | None, int]]:
    """(id, lease owner, attempts) of running jobs whose heartbeat is older than *cutoff*."""
    return list(
        session.execute(
            select(ForecastJob.id, ForecastJob.lease_owner, ForecastJob.attempts).where(
                ForecastJob.status == "running",
                (ForecastJob.heartbeat_at.is_(None)) | (ForecastJob.heartbeat_at < cutoff),
            )
        ).all()
    )


def take_over(
    session: Session, job_id: int, old_owner: str | None, attempts: int, values: dict[str, Any]
) -> bool:
    """Compare-and-set on (status running, lease owner, attempts); True when this caller
    changed the job to *values* (no commit)."""
    owner_match = (
        ForecastJob.lease_owner.is_(None)
        if old_owner is None
        else ForecastJob.lease_owner == old_owner
    )
    res = session.execute(
        update(ForecastJob)
        .where(
            ForecastJob.id == job_id,
            ForecastJob.status == "running",
            ForecastJob.attempts == attempts,
            owner_match,
        )
        .values(**values)
    )
    return res.rowcount == 1


def beat(session: Session, job_id: int, owner: str, **values) -> bool:
    """Refresh the heartbeat (and set *values*) while the job is running under *owner*;
    False when it is not (cancelled, or the lease was lost). No commit."""
    res = session.execute(
        update(ForecastJob)
        .where(
            ForecastJob.id == job_id,
            ForecastJob.status == "running",
            ForecastJob.lease_owner == owner,
        )
        .values(heartbeat_at=utcnow(), **values)
    )
    return res.rowcount == 1


def job_step(session: Session, job_id: int) -> dict | None:
    return session.scalar(select(ForecastJob.step).where(ForecastJob.id == job_id))


def done_wheel_ids(session: Session, job_id: int) -> set[int]:
    """The wheels that already have a result in the job (a resumed job skips them)."""
    return set(
        session.scalars(select(ForecastResult.wheel_id).where(ForecastResult.job_id == job_id))
    )


def count_active_jobs(session: Session, key_id: int | None) -> int:
    """Queued or running jobs created by API key *key_id* (None: without a key)."""
    from sqlalchemy import func

    who = (
        ForecastJob.created_by_key_id.is_(None)
        if key_id is None
        else ForecastJob.created_by_key_id == key_id
    )
    return int(
        session.scalar(
            select(func.count()).where(who, ForecastJob.status.in_(("queued", "running")))
        )
        or 0
    )


#: First key of the PostgreSQL advisory locks that serialise one caller's job creations
#: (the second is the API key's id, 0 without a key): "wp" and 16 in ASCII.
JOB_CREATION_LOCK = 0x77701600


def lock_job_creation(session: Session, key_id: int | None) -> None:
    """Make the rest of *session*'s write transaction the only job creation of caller
    *key_id* at a time, so its count of active jobs and its insert are not interleaved with
    another request's: a transaction-scoped advisory lock per API key on PostgreSQL (other
    callers are not held back; released at commit or rollback). On SQLite the transaction is
    ``BEGIN IMMEDIATE`` (:func:`app.db.session.writing`), one writer at a time across
    processes, which serialises it already."""
    from sqlalchemy import text

    if session.get_bind().dialect.name != "postgresql":
        return
    session.execute(
        text("SELECT pg_advisory_xact_lock(:ns, :key)"),
        {"ns": JOB_CREATION_LOCK, "key": int(key_id or 0)},
    )


def count_results(session: Session, job_id: int) -> tuple[int, int]:
    """(succeeded, failed) wheels of the job."""
    from sqlalchemy import case, func

    row = session.execute(
        select(
            func.count(case((ForecastResult.error.is_(None), 1))),
            func.count(case((ForecastResult.error.is_not(None), 1))),
        ).where(ForecastResult.job_id == job_id)
    ).one()
    return int(row[0]), int(row[1])


def any_result_ok(session: Session, job_id: int) -> bool:
    """True when at least one wheel of the job succeeded."""
    return (
        session.scalar(
            select(ForecastResult.id)
            .where(ForecastResult.job_id == job_id, ForecastResult.error.is_(None))
            .limit(1)
        )
        is not None
    )


def _km_to_alarm(doc) -> float | None:
    """The result row's ``km_to_alarm`` from a document, or from the fields kept beside an
    encoded one (``json_codec.Encoded``: a fleet job's task encodes its documents)."""
    if doc is None:
        return None
    fields = getattr(doc, "fields", None)
    return (fields if fields is not None else doc).get("km_to_alarm")


def add_result(
    session: Session, job_id: int, wheel_id: int, doc: dict | None, error: str | None
) -> bool:
    """Insert the (job, wheel) result once: False (nothing written) when it exists."""
    row = ForecastResult(
        job_id=job_id,
        wheel_id=wheel_id,
        result=doc if doc is not None else {"error": error},
        km_to_alarm=_km_to_alarm(doc),
        error=error,
    )
    try:
        with session.begin_nested():
            session.add(row)
    except IntegrityError:
        return False
    return True


def add_results(session: Session, job_id: int, rows, encoded=None) -> set[int]:
    """Insert many (job, wheel) results — *rows*: ``(wheel_id, doc, error)`` — in one
    statement; the wheel ids written. When one of them exists already (a process that took
    the job over wrote it), each is inserted on its own as :func:`add_result` does.
    *encoded*: wheel id → its document already encoded (``app.db.json_codec.Encoded``; a
    row's *doc* may be one itself, with its fields kept)."""
    from sqlalchemy import insert

    encoded = encoded or {}
    values = [
        dict(
            job_id=job_id,
            wheel_id=wid,
            result=encoded.get(wid, doc) if doc is not None else {"error": err},
            km_to_alarm=_km_to_alarm(doc),
            error=err,
            created_at=utcnow(),
        )
        for wid, doc, err in rows
    ]
    if not values:
        return set()
    try:
        with session.begin_nested():
            session.execute(insert(ForecastResult), values)
    except IntegrityError:
        return {wid for wid, doc, err in rows if add_result(session, job_id, wid, doc, err)}
    return {wid for wid, _, _ in rows}


#: Database URL → whether its PostgreSQL server can compress with lz4 (asked once).
_LZ4: dict[str, bool] = {}


def fast_compression(session: Session) -> bool:
    """On PostgreSQL built with lz4 (14+), the values this transaction writes out of line
    (TOAST: the job's ≈ 30 kB JSON documents, each written twice) are compressed with lz4
    instead of the default pglz (``SET LOCAL default_toast_compression``): ≈ 0.4 against
    1.4 ms per document on the server, ≈ 15 % larger (docs/decisions/fleet.md). Values read
    back are the same whatever compressed them. True when set; SQLite (no TOAST) is left
    alone."""
    bind = session.get_bind()
    if bind.dialect.name != "postgresql":
        return False
    key = bind.engine.url.render_as_string(hide_password=True)
    ok = _LZ4.get(key)
    if ok is None:
        ok = bool(session.scalar(text(
            "SELECT 'lz4' = ANY(enumvals) FROM pg_settings "
            "WHERE name = 'default_toast_compression'"
        )))  # fmt: skip
        _LZ4[key] = ok
    if ok:
        session.execute(text("SET LOCAL default_toast_compression = 'lz4'"))
    return ok
