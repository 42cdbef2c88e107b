"""Queries over both kinds of measurement (profiles and axle-box recordings) of a wheel: the
upload's pre-analysis context and the neighbours in time of the mileage plausibility check."""

from __future__ import annotations

import functools
from collections import namedtuple
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import Float, Integer, String, bindparam, func, literal, select, union_all
from sqlalchemy.orm import Session

from app.db.base import UTCDateTime
from app.db.models import AxleboxRecording, Profile, Reprofiling, Wheel
from app.db.session import core_execute

__all__ = ["Neighbour", "mileage_neighbours", "reprofilings_and_neighbours", "upload_context"]


@functools.cache
def _upload_context_statement(model):
    key = bindparam("key", type_=String)
    mileage = bindparam("mileage_km", type_=Float)
    wheel_id = select(Wheel.id).where(Wheel.key == key).scalar_subquery()
    rp_radius = (
        select(Reprofiling.radius_m)
        .where(
            Reprofiling.wheel_id == wheel_id,
            Reprofiling.mileage_km <= mileage,
            Reprofiling.radius_m.is_not(None),
        )
        .order_by(Reprofiling.mileage_km.desc(), Reprofiling.id.desc())
        .limit(1)
        .scalar_subquery()
    )
    profile_radius = (
        select(Profile.radius_m)
        .where(Profile.wheel_id == wheel_id, Profile.withdrawn_at.is_(None))
        .order_by(Profile.mileage_km.desc(), Profile.measured_at.desc(), Profile.id.desc())
        .limit(1)
        .scalar_subquery()
    )
    return select(
        select(model.id)
        .where(model.content_hash == bindparam("content_hash", type_=String))
        .scalar_subquery()
        .label("duplicate_id"),
        wheel_id.label("wheel_id"),
        select(Wheel.nominal_radius_m).where(Wheel.key == key).scalar_subquery().label("nominal"),
        rp_radius.label("reprofiling_radius_m"),
        profile_radius.label("profile_radius_m"),
    )


def upload_context(session: Session, model, content_hash: str, key: str, mileage_km: float):
    """One query before an upload's analysis: ``duplicate_id`` (the *model* row with these
    samples, or None), ``wheel_id`` (None: first sight), ``nominal`` (the wheel's nominal
    radius), ``reprofiling_radius_m`` (of the latest re-profiling at or before
    *mileage_km* that gave one) and ``profile_radius_m`` (of the latest active profile)."""
    params = {"key": key, "content_hash": content_hash, "mileage_km": mileage_km}
    return core_execute(session, _upload_context_statement(model), params).one()


@dataclass(frozen=True)
class Neighbour:
    """An active measurement next in time to another, within its re-profiling interval."""

    kind: str  # "profile" | "axlebox_recording"
    id: int
    at: datetime
    mileage_km: float


def _measurements_of_wheel():
    """The wheel's active measurements (kind, id, at, mileage_km), less the excluded one."""
    wheel_id = bindparam("wheel_id", type_=Integer)
    ex_kind, ex_id = bindparam("ex_kind", type_=String), bindparam("ex_id", type_=Integer)
    parts = []
    for kind, model, col in (
        ("profile", Profile, Profile.measured_at),
        ("axlebox_recording", AxleboxRecording, AxleboxRecording.recorded_at),
    ):
        parts.append(
            select(
                literal(kind).label("kind"),
                model.id.label("id"),
                col.label("at"),
                model.mileage_km.label("mileage_km"),
            ).where(
                model.wheel_id == wheel_id,
                model.withdrawn_at.is_(None),
                ~((literal(kind) == ex_kind) & (model.id == ex_id)),
            )
        )
    return union_all(*parts).subquery()


def _interval_bounds(wheel_id, at):
    """The re-profiling dates around *at* as scalar subqueries: the latest done at or before
    it, the first done after it (NULL when there is none)."""
    start = (
        select(func.max(Reprofiling.done_at))
        .where(Reprofiling.wheel_id == wheel_id, Reprofiling.done_at <= at)
        .scalar_subquery()
    )
    end = (
        select(func.min(Reprofiling.done_at))
        .where(Reprofiling.wheel_id == wheel_id, Reprofiling.done_at > at)
        .scalar_subquery()
    )
    return start, end


@functools.cache
def _neighbour_statements():
    wheel_id = bindparam("wheel_id", type_=Integer)
    at = bindparam("at", type_=UTCDateTime())
    m = _measurements_of_wheel()
    start, end = _interval_bounds(wheel_id, at)
    prev = (
        select(m)
        .where(m.c.at < at, (start.is_(None)) | (m.c.at >= start))
        .order_by(m.c.at.desc(), m.c.mileage_km.desc())
        .limit(1)
    )
    nxt = (
        select(m)
        .where(m.c.at > at, (end.is_(None)) | (m.c.at < end))
        .order_by(m.c.at, m.c.mileage_km)
        .limit(1)
    )
    return prev, nxt


@functools.cache
def _neighbour_pair_statement(has_start: bool, has_end: bool):
    """Both neighbours in one round trip, the interval's bounds given (``start``, ``end``:
    the re-profiling dates around ``at``, from :func:`~.wheels.reprofiling_marks`)."""
    at = bindparam("at", type_=UTCDateTime())
    m = _measurements_of_wheel()
    prev = select(literal(0).label("side"), m).where(m.c.at < at)
    if has_start:
        prev = prev.where(m.c.at >= bindparam("start", type_=UTCDateTime()))
    nxt = select(literal(1).label("side"), m).where(m.c.at > at)
    if has_end:
        nxt = nxt.where(m.c.at < bindparam("end", type_=UTCDateTime()))
    prev = prev.order_by(m.c.at.desc(), m.c.mileage_km.desc()).limit(1).subquery()
    nxt = nxt.order_by(m.c.at, m.c.mileage_km).limit(1).subquery()
    return union_all(select(prev), select(nxt))


def mileage_neighbours(
    session: Session,
    wheel_id: int,
    at: datetime,
    exclude: tuple[str, int] | None = None,
    *,
    bounds: tuple[datetime | None, datetime | None] | None = None,
) -> tuple[Neighbour | None, Neighbour | None]:
    """(previous, next) active measurement of the wheel strictly before and after *at* (equal
    times are not ordered, so not compared; profiles and
    recordings alike), both within the re-profiling interval that contains *at* (intervals
    are bounded by the re-profiling dates); *exclude* = (kind, id) leaves one record out
    (the one being corrected). *bounds*: the interval's (start, end) re-profiling dates when
    the caller has them (:class:`~.wheels.ReprofilingMarks`): then one round trip for both
    neighbours instead of two, each with the bounds' subqueries."""
    kind, rid = exclude or ("", 0)
    params = {"wheel_id": wheel_id, "at": at, "ex_kind": kind, "ex_id": rid}
    if bounds is not None:
        start, end = bounds
        stmt = _neighbour_pair_statement(start is not None, end is not None)
        found: list[Neighbour | None] = [None, None]
        params |= {k: v for k, v in (("start", start), ("end", end)) if v is not None}
        for row in core_execute(session, stmt, params):
            found[row.side] = Neighbour(row.kind, row.id, row.at, row.mileage_km)
        return found[0], found[1]
    prev, nxt = _neighbour_statements()
    out = []
    for stmt in (prev, nxt):
        row = session.execute(stmt, params).first()
        out.append(None if row is None else Neighbour(row.kind, row.id, row.at, row.mileage_km))
    return out[0], out[1]


#: A re-profiling of :func:`reprofilings_and_neighbours` (the columns of
#: :func:`~.wheels.reprofiling_marks`' rows).
MarkRow = namedtuple("MarkRow", ["id", "done_at", "mileage_km"])


@functools.cache
def _marks_and_neighbours_statement():
    """The wheel's re-profilings (``side`` 2) and both neighbours of ``at`` (``side`` 0:
    before, 1: after) in one statement: the neighbours bounded by the re-profiling dates
    around ``at`` as :func:`_neighbour_statements` bounds them (the latest done at or before
    ``at``, the first after it: the dates :class:`~.wheels.ReprofilingMarks` gives
    :func:`_neighbour_pair_statement`)."""
    wheel_id = bindparam("wheel_id", type_=Integer)
    at = bindparam("at", type_=UTCDateTime())
    m = _measurements_of_wheel()
    start, end = _interval_bounds(wheel_id, at)
    prev = (
        select(literal(0).label("side"), m)
        .where(m.c.at < at, (start.is_(None)) | (m.c.at >= start))
        .order_by(m.c.at.desc(), m.c.mileage_km.desc())
        .limit(1)
        .subquery()
    )
    nxt = (
        select(literal(1).label("side"), m)
        .where(m.c.at > at, (end.is_(None)) | (m.c.at < end))
        .order_by(m.c.at, m.c.mileage_km)
        .limit(1)
        .subquery()
    )
    marks = select(
        literal(2).label("side"),
        literal("reprofiling").label("kind"),
        Reprofiling.id.label("id"),
        Reprofiling.done_at.label("at"),
        Reprofiling.mileage_km.label("mileage_km"),
    ).where(Reprofiling.wheel_id == wheel_id)
    return union_all(select(prev), select(nxt), marks)


def reprofilings_and_neighbours(
    session: Session, wheel_id: int, at: datetime, exclude: tuple[str, int] | None = None
):
    """``(marks, previous, next)`` in one round trip: the wheel's re-profilings as
    :func:`~.wheels.reprofiling_marks` gives them (:class:`~.wheels.ReprofilingMarks`) and
    :func:`mileage_neighbours` of *at* (less *exclude*) within the re-profiling interval
    that holds it — the mileage check's two reads (the neighbours' bounds computed in the
    statement from the same re-profilings)."""
    from app.db.repositories.wheels import ReprofilingMarks

    kind, rid = exclude or ("", 0)
    params = {"wheel_id": wheel_id, "at": at, "ex_kind": kind, "ex_id": rid}
    found: list[Neighbour | None] = [None, None]
    marks = []
    for row in core_execute(session, _marks_and_neighbours_statement(), params):
        if row.side == 2:
            marks.append(MarkRow(row.id, row.at, row.mileage_km))
        else:
            found[row.side] = Neighbour(row.kind, row.id, row.at, row.mileage_km)
    return ReprofilingMarks(tuple(marks)), found[0], found[1]
