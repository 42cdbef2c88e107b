"""Corrections and withdrawal of stored measurements, with their audit trail.

A stored profile or axle-box recording is never rewritten silently and never deleted:

- **correct** (``PATCH``): its ``mileage_km``, ``measured_at`` (``recorded_at``) or
  ``device`` change, checked like an upload (an ISO 8601 date, never a number; not in the
  future; not before a re-profiling whose mileage it exceeds; mileage plausible beside the
  wheel's other measurements, the record itself left out); ``revision`` grows (the
  ETag changes); ``mileage_since_reprofiling_km`` is recomputed;
- a new wheel position moves the record to that wheel (both wheels' health refreshed);
  ``restore`` brings a withdrawn record back;
- **withdraw** (``DELETE``): ``withdrawn_at`` is set; the row stays (its samples and
  analysis too) but leaves health, history, statistics and the wheel's lists; withdrawing
  twice is a no-op.

Both lock the record's row before reading it (``FOR UPDATE`` on PostgreSQL; SQLite's write
transaction holds the database), then its wheel(s) in id order, so concurrent changes of one
record take turns and each sees the one before it. ``If-Match`` with the record's ETag makes
a change conditional: 412 when the record changed since the client read it.

Each change is one ``RecordAudit`` row — who (API key id and name), when, the fields before
and after, the reason given — written in the same transaction as the change and the
wheel's health refresh.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy.orm import Session

from app.core.config import Settings
from app.core.errors import Problem, field_error
from app.db import repositories as repo
from app.db.base import utcnow
from app.db.models import AxleboxRecording, Profile, RecordAudit
from app.db.session import writing
from app.services.forecasts import refresh_forecast
from app.services.health import refresh_health
from app.services.ingest.validation import check_mileage, check_not_future

__all__ = [
    "actor_name",
    "check_if_match",
    "correct_record",
    "etag_matches",
    "record_etag",
    "record_type",
    "withdraw_record",
]


def record_etag(record) -> str:
    """The record's ETag: its content hash (32 hex digits) and its revision, quoted."""
    return f'"{record.content_hash[:32]}-{record.revision}"'


def etag_matches(etag: str, header: str | None) -> bool:
    """True when the ``If-Match``/``If-None-Match`` *header* lists *etag* (weak or strong) or
    is ``*``."""
    if header is None:
        return False
    tags = [t.strip().removeprefix("W/") for t in header.split(",")]
    return "*" in tags or etag in tags


def check_if_match(record, if_match: str | None) -> None:
    """412 naming ``If-Match`` when a given *if_match* does not name *record*'s current ETag
    (optimistic concurrency: the client's copy is stale)."""
    if if_match is None:
        return
    etag = record_etag(record)
    if not etag_matches(etag, if_match):
        raise Problem(
            412,
            f"If-Match {if_match.strip()[:80]} does not match the record's current ETag {etag} "
            f"(revision {record.revision}): it changed since you read it; GET it again",
            title="Precondition failed",
            errors=[field_error("If-Match", f"stale: the current ETag is {etag}")],
        )


def record_type(record) -> str:
    return "profile" if isinstance(record, Profile) else "axlebox_recording"


def _time_attr(record) -> str:
    return "measured_at" if isinstance(record, Profile) else "recorded_at"


def _state(record) -> dict[str, Any]:
    t = getattr(record, _time_attr(record))
    return {
        "wheel": record.wheel.key,
        "mileage_km": record.mileage_km,
        "measured_at": t.isoformat() if t else None,
        "device": record.device,
        "revision": record.revision,
        "withdrawn_at": record.withdrawn_at.isoformat() if record.withdrawn_at else None,
    }


def actor_name(session: Session, key_id: int | None) -> str:
    """``key 3 (depot-7)`` for the audit's *who* (``auth disabled`` without a key)."""
    if key_id is None:
        return "auth disabled (no key)"
    name = repo.key_name(session, key_id)
    return f"key {key_id}" + (f" ({name})" if name else "")


def correct_record(
    session: Session,
    settings: Settings,
    record: Profile | AxleboxRecording,
    *,
    key_id: int | None,
    mileage_km: float | None = None,
    measured_at: datetime | None = None,
    device: str | None = None,
    trainset: str | None = None,
    car: int | None = None,
    axle: int | None = None,
    side: str | None = None,
    restore: bool = False,
    reason: str | None = None,
    if_match: str | None = None,
):
    """Correct *record*'s metadata (see the module docstring); commits; returns it.

    A new wheel position (any of *trainset*, *car*, *axle*, *side*; the others kept) moves
    the record to that wheel (created on first sight): both wheels' health is refreshed.
    *restore* brings a withdrawn record back (checked like an upload). A withdrawn record
    can only be restored (409 otherwise). *if_match* (the ``If-Match`` header): 412 unless it
    names the record's current ETag (or is ``*``), checked under the record's lock.
    """
    rid = record.id
    session.rollback()
    with writing(session):
        record = repo.record_for_write(session, type(record), rid)
        check_if_match(record, if_match)
        old_wheel = repo.wheel_for_write(session, record.wheel_id)
        if record.withdrawn_at is not None and not restore:
            raise Problem(
                409,
                f"record {rid} is withdrawn; restore it first (PATCH with restore: true)",
                title="Withdrawn record",
                errors=[field_error("restore", "the record is withdrawn")],
            )
        before = _state(record)
        pos = repo.WheelPosition(
            trainset or old_wheel.trainset,
            old_wheel.car if car is None else car,
            old_wheel.axle if axle is None else axle,
            side or old_wheel.side,
        )
        wheel = old_wheel
        if pos.key != old_wheel.key:
            new_id = repo.get_or_create_wheel(session, pos).id
            old_wheel, wheel = repo.wheels_for_write(session, old_wheel.id, new_id)
        new_at = measured_at.astimezone(UTC) if measured_at else getattr(record, _time_attr(record))
        new_mileage = record.mileage_km if mileage_km is None else mileage_km
        if measured_at is not None:
            check_not_future(measured_at, "measured_at", settings)
        marks = check_mileage(
            session, wheel.id, new_at, new_mileage, settings, exclude=(record_type(record), rid)
        )
        setattr(record, _time_attr(record), new_at)
        record.mileage_km = new_mileage
        record.wheel = wheel
        if device is not None:
            record.device = device
        action = "correct"
        if restore and record.withdrawn_at is not None:
            record.withdrawn_at = None
            action = "restore"
        record.mileage_since_reprofiling_km = marks.since(new_mileage)
        record.revision = record.revision + 1
        _audit(session, record, wheel, action, key_id=key_id, before=before, reason=reason)
        _refresh(session, settings, wheel, *(() if wheel is old_wheel else (old_wheel,)))
        session.commit()
    return record


def _audit(session: Session, record, wheel, action: str, *, key_id, before, reason) -> None:
    """Add the audit row of *action* on *record* (who, when, before/after, why) and flush."""
    session.add(
        RecordAudit(
            record_type=record_type(record),
            record_id=record.id,
            wheel_id=wheel.id,
            action=action,
            key_id=key_id,
            actor=actor_name(session, key_id),
            before=before,
            after=_state(record),
            reason=reason,
        )
    )
    session.flush()


def _refresh(session: Session, settings: Settings, *wheels) -> None:
    """Forecast, then health, of every wheel a correction or withdrawal touched."""
    for wheel in wheels:
        refresh_forecast(session, wheel, settings)
        refresh_health(session, wheel, settings)


def withdraw_record(
    session: Session,
    settings: Settings,
    record: Profile | AxleboxRecording,
    *,
    key_id: int | None,
    reason: str | None = None,
    if_match: str | None = None,
):
    """Withdraw *record* (see the module docstring); commits; returns it. *if_match*: as for
    :func:`correct_record`."""
    rid = record.id
    session.rollback()
    with writing(session):
        record = repo.record_for_write(session, type(record), rid)
        check_if_match(record, if_match)
        wheel = repo.wheel_for_write(session, record.wheel_id)
        if record.withdrawn_at is not None:
            session.commit()
            return record
        before = _state(record)
        record.withdrawn_at = utcnow()
        record.revision = record.revision + 1
        _audit(session, record, wheel, "withdraw", key_id=key_id, before=before, reason=reason)
        _refresh(session, settings, wheel)
        session.commit()
    return record
