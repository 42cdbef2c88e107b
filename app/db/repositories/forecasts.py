"""The latest forecast per wheel (``wheel_forecast``) and the re-profiling plan's rows."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select, tuple_
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, defer

from app.db.base import utcnow
from app.db.models import (
    AxleboxRecording,
    ForecastRefresh,
    Profile,
    Trainset,
    Wheel,
    WheelForecast,
    WheelHealth,
)
from app.db.repositories.calendar import latest_time
from app.db.session import core_execute

__all__ = [
    "NOT_READ",
    "claim_refreshes",
    "delete_forecast",
    "delete_refreshes",
    "done_refresh",
    "enqueue_refresh",
    "forecast_profile_ids",
    "forecast_row",
    "insert_forecast",
    "insert_forecasts",
    "latest_forecast",
    "model_disagrees",
    "oldest_refresh",
    "pending_refreshes",
    "plan_page",
    "plan_source_rows",
    "stored_own_fit_texts",
    "stored_own_fits",
    "stored_own_fits_except",
    "trainset_forecast_rows",
    "update_forecasts",
]


def latest_forecast(session: Session, wheel_id: int) -> WheelForecast | None:
    return session.scalar(select(WheelForecast).where(WheelForecast.wheel_id == wheel_id))


def forecast_row(session: Session, wheel_id: int) -> WheelForecast | None:
    """The wheel's stored forecast row without parsing its result document or own fit (for a
    caller that replaces or deletes it)."""
    return session.scalar(
        select(WheelForecast)
        .where(WheelForecast.wheel_id == wheel_id)
        .options(defer(WheelForecast.result), defer(WheelForecast.own_fit))
    )


def forecast_profile_ids(session: Session, wheel_ids) -> dict[int, int | None]:
    """Wheel id → the profile id of its stored forecast row, for the wheels of *wheel_ids*
    that have one (plain values: no row object enters the session)."""
    from app.db.repositories.wheels import _chunks

    fc = WheelForecast
    out: dict[int, int | None] = {}
    for chunk in _chunks(wheel_ids):
        q = select(fc.wheel_id, fc.profile_id).where(fc.wheel_id.in_(chunk))
        out.update(dict(session.execute(q).all()))
    return out


def update_forecasts(session: Session, rows: list[dict[str, Any]]) -> None:
    """Update many wheels' forecast rows in one executemany statement (no commit): *rows*
    each ``{"wheel_id": …, column: value, …}``, every row with the same columns."""
    from sqlalchemy import bindparam

    if not rows:
        return
    t = WheelForecast.__table__
    cols = [k for k in rows[0] if k != "wheel_id"]
    stmt = (
        t.update()
        .where(t.c.wheel_id == bindparam("b_wheel_id"))
        .values({c: bindparam(f"b_{c}", type_=t.c[c].type) for c in cols})
    )
    params = [{f"b_{k}": v for k, v in r.items()} for r in rows]
    session.execute(stmt, params)


def insert_forecasts(session: Session, rows: list[dict[str, Any]], fallback) -> None:
    """Insert many wheels' forecast rows in one statement (no commit); when one exists
    already (a concurrent writer inserted it), that row goes through *fallback(row)* instead
    (:func:`insert_forecast`'s update of the existing row).

    PostgreSQL and SQLite (≥ 3.35: ``RETURNING``): ``INSERT … ON CONFLICT (wheel_id) DO
    NOTHING RETURNING wheel_id``, the rows not returned through *fallback* — one statement
    where a savepoint around the insert took three round trips (``SAVEPOINT``, the insert,
    ``RELEASE``; an upload's first forecast of its wheel). Elsewhere, the insert in a
    savepoint and, on a conflict, every row through *fallback*: the same end state."""
    from sqlalchemy import insert

    if not rows:
        return
    t = WheelForecast.__table__
    dialect = session.get_bind().dialect
    if dialect.name in ("postgresql", "sqlite") and dialect.insert_executemany_returning:
        if dialect.name == "postgresql":
            from sqlalchemy.dialects.postgresql import insert as upsert
        else:
            from sqlalchemy.dialects.sqlite import insert as upsert
        stmt = (
            upsert(t).on_conflict_do_nothing(index_elements=[t.c.wheel_id]).returning(t.c.wheel_id)
        )
        params = rows[0] if len(rows) == 1 else rows
        done = set(core_execute(session, stmt, params).scalars())
        for r in rows:
            if r["wheel_id"] not in done:
                fallback(r)
        return
    try:
        with session.begin_nested():
            session.execute(insert(t), rows)
    except IntegrityError:
        for r in rows:
            fallback(r)


def insert_forecast(session: Session, wheel_id: int, values: dict[str, Any]) -> WheelForecast:
    """Insert the wheel's forecast row; when a concurrent writer inserted it first, update
    that one with *values* instead (no commit)."""
    row = WheelForecast(wheel_id=wheel_id, **values)
    try:
        with session.begin_nested():
            session.add(row)
    except IntegrityError:
        row = latest_forecast(session, wheel_id)
        for k, v in values.items():
            setattr(row, k, v)
    return row


def stored_own_fits(session: Session, trainsets) -> list[tuple[int, dict | None]]:
    """(wheel id, stored own fit JSON) of every forecast row of *trainsets*, by wheel id (the
    order in which the fleet prior sums them: :func:`trainset_forecast_rows`)."""
    return list(
        session.execute(
            select(WheelForecast.wheel_id, WheelForecast.own_fit)
            .where(WheelForecast.trainset.in_(sorted(set(trainsets))))
            .order_by(WheelForecast.wheel_id)
        ).all()
    )


def stored_own_fits_except(
    session: Session, trainsets, skip, *, batch: int = 2_000
) -> list[tuple[int, dict | None]]:
    """:func:`stored_own_fits` with None instead of the own fit of the wheels in *skip* (a
    job's wheels, whose fits it computes itself): the same rows, by wheel id (PostgreSQL's
    heap order moved with every UPDATE, and the fleet prior's sums with it), read
    *batch* at a time as text and only the others' parsed — a national fleet's 64 000 stored
    own fits with their held-out records are ≈ 7 kB each parsed (≈ 460 MB at once)."""
    from sqlalchemy import Text, cast

    from app.db import json_codec

    skip = set(skip)
    stmt = (
        select(WheelForecast.wheel_id, cast(WheelForecast.own_fit, Text))
        .where(WheelForecast.trainset.in_(sorted(set(trainsets))))
        .order_by(WheelForecast.wheel_id)  # the prior's sums in one order, whatever the heap's
    )
    out: list[tuple[int, dict | None]] = []
    for wid, text in session.execute(stmt.execution_options(yield_per=batch)):
        keep = text is not None and wid not in skip
        out.append((wid, json_codec.loads(text) if keep else None))
    return out


def stored_own_fit_texts(session: Session, trainsets) -> list[tuple[int, str | None]]:
    """:func:`stored_own_fits` with each own fit as its stored JSON text, not parsed (the
    same rows in the same statement shape; the upload-time refresh parses only the texts it
    has not seen, ``app.services.forecasts``)."""
    from sqlalchemy import Text, cast

    return list(
        session.execute(
            select(WheelForecast.wheel_id, cast(WheelForecast.own_fit, Text))
            .where(WheelForecast.trainset.in_(sorted(set(trainsets))))
            .order_by(WheelForecast.wheel_id)
        ).all()
    )


#: :func:`trainset_forecast_rows`' second value when the trainset has no forecast row
#: (the latest shape choice was not read)
NOT_READ = object()


def trainset_forecast_rows(session: Session, trainset: str) -> tuple[list[tuple], Any]:
    """``(rows, shapes)``: (wheel id, own fit as its stored JSON text, profile id) of every
    forecast row of *trainset* — :func:`stored_own_fit_texts` with the profile id the row was
    made from, so the upload-time refresh also learns whether its own wheel has a row (and
    from which profile) without a query of its own — and, in the same statement, the
    ``shapes`` of the latest stored shape choice (None when none is stored; :data:`NOT_READ`
    when the trainset has no row to carry it). Ordered by wheel id: the fleet prior and the
    pooled records sum over these rows, so an unordered read (PostgreSQL's heap order, which
    UPDATEs and page pruning move) changed the last bit of an upload's forecast from run to
    run (as :func:`stored_own_fits_except` orders them)."""
    from sqlalchemy import Text, cast

    from app.db.models import ShapeChoice

    fc = WheelForecast
    latest = select(ShapeChoice.shapes).order_by(ShapeChoice.id.desc()).limit(1).scalar_subquery()
    got = session.execute(
        select(fc.wheel_id, cast(fc.own_fit, Text), fc.profile_id, latest)
        .where(fc.trainset == trainset)
        .order_by(fc.wheel_id)
    ).all()
    if not got:
        return [], NOT_READ
    return [tuple(r[:3]) for r in got], got[0][3]


def delete_forecast(session: Session, wheel_id: int) -> None:
    """Delete the wheel's forecast row (no commit; a row object in the session is deleted
    through the session, so it does not go stale)."""
    row = forecast_row(session, wheel_id)  # (the session's row object, if it holds one)
    if row is not None:
        session.delete(row)
        session.flush()


def plan_source_rows(session: Session, trainset: str | None):
    """(wheel, its forecast or None, its health status or None) of every wheel (of
    *trainset*): the re-profiling plan's input."""
    stmt = (
        select(Wheel, WheelForecast, WheelHealth.status)
        .outerjoin(WheelForecast, WheelForecast.wheel_id == Wheel.id)
        .outerjoin(WheelHealth, WheelHealth.wheel_id == Wheel.id)
    )
    if trainset:
        stmt = stmt.where(Wheel.trainset == trainset)
    return list(session.execute(stmt).all())


def model_disagrees(fc=WheelForecast):
    """SQL: the stored forecast document's ``model_disagrees`` (None for documents written
    before it existed)."""
    return fc.result["model_disagrees"].as_boolean()


def plan_page(
    session: Session,
    *,
    trainset: str | None = None,
    status: str | None = None,
    depot: str | None = None,
    due_before: str | None = None,
    after: tuple | None = None,
    limit: int = 500,
    full: bool = False,
):
    """One page of the re-profiling plan in plan order (recommended date, distance to it,
    wheel key; wheels with neither a recommended date nor mileage last): at most *limit*
    rows after the order key *after* = (group, day, distance, wheel key). Keyset pagination
    on the health row's indexed plan columns; no result document is read unless *full*
    (the growth column). Rows: (WheelHealth columns, Wheel, WheelForecast columns, type,
    depot, the latest profile's and recording's times: ``last_profile_at``,
    ``last_recording_at``)."""
    h, fc = WheelHealth, WheelForecast
    cols = [
        h.wheel_key, h.status, h.plan_group, h.plan_day, h.plan_distance_km, h.due_date,
        Wheel.car, Wheel.axle, Wheel.side, Wheel.trainset,
        fc.mode, fc.recommended_mileage_km, fc.recommended_date, fc.recommended_distance_km,
        fc.band_low_km, fc.band_high_km, fc.limiting_threshold, fc.calibration_source,
        fc.dominant_order, fc.start_mileage_km, fc.updated_at, fc.id.label("fc_id"),
        fc.no_alarm_within_km,
        model_disagrees(fc).label("model_disagrees"),
        Trainset.type_code, Trainset.depot,
        latest_time(Profile, Profile.measured_at, h.wheel_id).label("last_profile_at"),
        latest_time(AxleboxRecording, AxleboxRecording.recorded_at, h.wheel_id).label(
            "last_recording_at"),
    ]  # fmt: skip
    if full:
        cols.append(fc.result)
    order = (h.plan_group, h.plan_day, h.plan_distance_km, h.wheel_key)
    stmt = (
        select(*cols)
        .join(Wheel, Wheel.id == h.wheel_id)
        .outerjoin(fc, fc.wheel_id == h.wheel_id)
        .outerjoin(Trainset, Trainset.name == h.trainset)
    )
    if trainset:
        stmt = stmt.where(h.trainset == trainset)
    if status:
        stmt = stmt.where(h.status == status)
    if depot:
        stmt = stmt.where(Trainset.depot == depot)
    if due_before:
        stmt = stmt.where(h.due_date < due_before)
    if after is not None:
        stmt = stmt.where(tuple_(*order) > tuple_(*after))
    return session.execute(stmt.order_by(*order).limit(limit)).all()


# the deferred refresh queue (forecast_on_upload=deferred) ---------------------------------


def enqueue_refresh(session: Session, wheel_id: int) -> None:
    """Ask for a refresh of the wheel's forecast and health (in the caller's transaction,
    committed with it, under the wheel's row lock): a new row, or none when the wheel is
    queued already — its ``requested_at`` stays the first request's, so the age of the
    oldest row is the staleness of the oldest upload not yet refreshed (the bound's
    measure). The drainer removes a row under the same lock (:func:`delete_refreshes`), so
    a request after its refresh started waits for it and queues the wheel again."""
    if session.get(ForecastRefresh, wheel_id) is not None:
        return
    try:
        with session.begin_nested():
            session.add(ForecastRefresh(wheel_id=wheel_id, requested_at=utcnow()))
    except IntegrityError:  # a concurrent upload of the wheel queued it first
        pass


def claim_refreshes(session: Session, limit: int) -> list[tuple[Wheel, object]]:
    """(wheel, requested_at) of the oldest *limit* queued wheels that no other transaction
    is writing, their wheel rows locked for the rest of this transaction: on PostgreSQL
    ``FOR UPDATE OF wheel SKIP LOCKED`` (a wheel an upload or another process's drainer
    holds is left to it; never waits, so never deadlocks); SQLite has one writer."""
    q = ForecastRefresh
    stmt = (
        select(Wheel, q.requested_at)
        .join(q, q.wheel_id == Wheel.id)
        .order_by(q.requested_at, q.wheel_id)
        .limit(limit)
        .execution_options(populate_existing=True)
    )
    if session.get_bind().dialect.name != "sqlite":
        stmt = stmt.with_for_update(of=Wheel, skip_locked=True)
    return [(w, t) for w, t in session.execute(stmt).all()]


def oldest_refresh(session: Session):
    """``requested_at`` of the oldest queued refresh (None: the queue is empty)."""
    from sqlalchemy import func

    return session.scalar(select(func.min(ForecastRefresh.requested_at)))


def delete_refreshes(session: Session, wheel_ids) -> None:
    """Remove the wheels' queued refreshes (no commit): called under their row locks by the
    transaction that refreshes them."""
    from sqlalchemy import delete

    ids = list(wheel_ids)
    if ids:
        session.execute(
            delete(ForecastRefresh)
            .where(ForecastRefresh.wheel_id.in_(ids))
            .execution_options(synchronize_session=False)
        )
        for obj in [o for o in session.identity_map.values() if type(o) is ForecastRefresh]:
            if obj.wheel_id in ids:
                session.expunge(obj)


def pending_refreshes(session: Session, limit: int = 64) -> list[tuple[int, object]]:
    """(wheel id, requested_at) of the oldest *limit* queued refreshes."""
    q = ForecastRefresh
    return list(
        session.execute(
            select(q.wheel_id, q.requested_at).order_by(q.requested_at, q.wheel_id).limit(limit)
        ).all()
    )


def done_refresh(session: Session, wheel_id: int, requested_at) -> bool:
    """Remove the queued refresh if nobody asked again since it was read (compare-and-set on
    ``requested_at``); False when a later upload moved it (it stays queued)."""
    from sqlalchemy import delete

    q = ForecastRefresh
    res = session.execute(delete(q).where(q.wheel_id == wheel_id, q.requested_at == requested_at))
    return res.rowcount == 1
