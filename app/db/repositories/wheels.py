"""Wheels (the position aggregate) and their re-profiling events."""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, selectinload

from app.db.models import AxleboxRecording, Profile, Reprofiling, Wheel
from app.db.session import core_execute
from app.schemas.common import MAX_ID, TRAINSET_PATTERN

__all__ = [
    "MAX_ID",
    "TRAINSET_RE",
    "ReprofilingMarks",
    "WheelPosition",
    "all_wheels",
    "count_cars_of_trainset",
    "count_measurements",
    "count_wheels",
    "count_wheels_of_trainset",
    "existing_wheel_keys",
    "find_reprofiling",
    "get_or_create_wheel",
    "get_wheel_by_key",
    "last_reprofiling",
    "last_reprofiling_mileages",
    "list_reprofilings",
    "list_wheels",
    "mileage_since_reprofiling",
    "record_for_write",
    "reprofiling_marks",
    "reprofilings_around",
    "wheel_for_write",
    "wheels_by_ids",
    "wheels_by_keys",
    "wheels_for_write",
    "wheels_of_trainset",
]

TRAINSET_RE = re.compile(TRAINSET_PATTERN)
_KEY_RE = re.compile(
    TRAINSET_PATTERN.removeprefix("^").removesuffix("$").join(("^(?P<t>", ")"))
    + r"[./](?P<c>[0-9]{1,3})[./](?P<a>[0-9]{1,3})[./](?P<s>[LR])$"
)  # [0-9], not \d: \d and int() accept every Unicode digit (٠١٢, ０１２), which would let
# CR400-0101.١.1.L resolve to CR400-0101/1/1/L (issue 16, item 10)


@dataclass(frozen=True)
class WheelPosition:
    trainset: str
    car: int
    axle: int
    side: str

    @property
    def key(self) -> str:
        return f"{self.trainset}/{self.car}/{self.axle}/{self.side}"

    @classmethod
    def parse(cls, key: str) -> WheelPosition | None:
        """Parse ``CR400-0101/1/4/L`` or the URL form ``CR400-0101.1.4.L`` (None if neither)."""
        m = _KEY_RE.match(key)
        if not m:
            return None
        return cls(m["t"], int(m["c"]), int(m["a"]), m["s"])


# wheels ---------------------------------------------------------------------------------


def get_wheel_by_key(session: Session, key: str) -> Wheel | None:
    pos = WheelPosition.parse(key)
    if pos is None:
        return None
    return session.scalar(select(Wheel).where(Wheel.key == pos.key))


def get_or_create_wheel(
    session: Session, pos: WheelPosition, nominal_radius_m: float | None = None
) -> Wheel:
    """The wheel at *pos*, created on first sight (race-safe via the unique key)."""
    wheel = session.scalar(select(Wheel).where(Wheel.key == pos.key))
    if wheel is not None:
        return wheel
    from app.db.repositories.trainsets import ensure_trainset

    ensure_trainset(session, pos.trainset)  # the trainset is created on first sight too
    try:
        with session.begin_nested():
            wheel = Wheel(
                key=pos.key,
                trainset=pos.trainset,
                car=pos.car,
                axle=pos.axle,
                side=pos.side,
                nominal_radius_m=nominal_radius_m,
            )
            session.add(wheel)
    except IntegrityError:
        wheel = session.scalar(select(Wheel).where(Wheel.key == pos.key))
        if wheel is None:  # pragma: no cover - the conflict was something else
            raise
    return wheel


def wheels_for_write(session: Session, *wheel_ids: int) -> list[Wheel]:
    """:func:`wheel_for_write` of each wheel, locked in id order (two writers locking the same
    pair of wheels cannot deadlock); in the order given."""
    got = {wid: wheel_for_write(session, wid) for wid in sorted(set(wheel_ids))}
    return [got[wid] for wid in wheel_ids]


def record_for_write(session: Session, model, record_id: int):
    """The profile or recording *record_id*, locked (``FOR UPDATE``) on PostgreSQL and read
    after the lock: a correction or withdrawal that waited sees the committed result of the
    one before it (read first and locked later, ten concurrent PATCHes each saw revision 1).
    SQLite's write transaction already holds the database."""
    lock = session.get_bind().dialect.name != "sqlite"
    return session.get(model, record_id, with_for_update=lock, populate_existing=True)


def wheel_for_write(session: Session, wheel_id: int) -> Wheel:
    """The wheel, locked for the rest of the transaction on PostgreSQL (``FOR UPDATE``:
    writers of one wheel take turns; SQLite has one writer anyway)."""
    lock = session.get_bind().dialect.name != "sqlite"
    return session.get(Wheel, wheel_id, with_for_update=lock, populate_existing=lock)


def list_wheels(session: Session, trainset: str | None = None) -> list[Wheel]:
    """Wheels in position order, their health loaded in the same round trip (no N+1)."""
    stmt = (
        select(Wheel)
        .options(selectinload(Wheel.health), selectinload(Wheel.trainset_info))
        .order_by(Wheel.trainset, Wheel.car, Wheel.axle, Wheel.side)
    )
    if trainset:
        stmt = stmt.where(Wheel.trainset == trainset)
    return list(session.scalars(stmt))


def existing_wheel_keys(session: Session, keys) -> set[str]:
    """The subset of *keys* (``CR400-0101/1/4/L``) that are stored wheels."""
    return set(session.scalars(select(Wheel.key).where(Wheel.key.in_(list(keys)))))


def wheels_by_keys(session: Session, keys) -> dict[str, Wheel]:
    """Stored wheels by key, for the *keys* that exist."""
    return {w.key: w for w in session.scalars(select(Wheel).where(Wheel.key.in_(list(keys))))}


def wheels_of_trainset(session: Session, trainset: str) -> list[Wheel]:
    """The trainset's wheels by car, axle, side."""
    return list(
        session.scalars(
            select(Wheel)
            .where(Wheel.trainset == trainset)
            .order_by(Wheel.car, Wheel.axle, Wheel.side)
        )
    )


def count_cars_of_trainset(session: Session, trainset: str) -> int:
    return int(
        session.scalar(
            select(func.count(func.distinct(Wheel.car))).where(Wheel.trainset == trainset)
        )
        or 0
    )


def count_wheels_of_trainset(session: Session, trainset: str) -> int:
    return int(session.scalar(select(func.count()).where(Wheel.trainset == trainset)) or 0)


def count_measurements(session: Session, wheel_id: int) -> tuple[int, int]:
    n_p = session.scalar(
        select(func.count()).where(Profile.wheel_id == wheel_id, Profile.withdrawn_at.is_(None))
    )
    n_r = session.scalar(
        select(func.count()).where(
            AxleboxRecording.wheel_id == wheel_id, AxleboxRecording.withdrawn_at.is_(None)
        )
    )
    return int(n_p or 0), int(n_r or 0)


# re-profiling ---------------------------------------------------------------------------


def list_reprofilings(session: Session, wheel_id: int) -> list[Reprofiling]:
    return list(
        session.scalars(
            select(Reprofiling)
            .where(Reprofiling.wheel_id == wheel_id)
            .order_by(Reprofiling.mileage_km, Reprofiling.id)
        )
    )


def last_reprofiling(
    session: Session, wheel_id: int, at_mileage_km: float | None = None
) -> Reprofiling | None:
    """The latest re-profiling at or before *at_mileage_km* (the latest overall if None)."""
    stmt = select(Reprofiling).where(Reprofiling.wheel_id == wheel_id)
    if at_mileage_km is not None:
        stmt = stmt.where(Reprofiling.mileage_km <= at_mileage_km)
    return session.scalar(stmt.order_by(Reprofiling.mileage_km.desc(), Reprofiling.id.desc()))


def mileage_since_reprofiling(session: Session, wheel_id: int, mileage_km: float):
    """*mileage_km* minus the latest re-profiling mileage at or before it (None if none)."""
    rp = session.scalar(
        select(func.max(Reprofiling.mileage_km)).where(
            Reprofiling.wheel_id == wheel_id, Reprofiling.mileage_km <= mileage_km
        )
    )
    return None if rp is None else mileage_km - rp


@dataclass(frozen=True)
class ReprofilingMarks:
    """A wheel's re-profilings as ``(id, done_at, mileage_km)`` rows (one round trip:
    :func:`reprofiling_marks`), with the lookups an upload's mileage check and its record's
    mileage since re-profiling need — the same answers as :func:`reprofilings_around`,
    :func:`last_reprofiling` and :func:`mileage_since_reprofiling` (a wheel has a handful of
    re-profilings, so one read of all of them replaces four queries)."""

    rows: tuple

    def done_at_or_before(self, at: datetime):
        """The latest re-profiling done at or before *at* (None if none)."""
        rows = [r for r in self.rows if r.done_at <= at]
        return max(rows, key=lambda r: (r.done_at, r.id)) if rows else None

    def first_after(self, at: datetime):
        """The first re-profiling done after *at* (None if none)."""
        rows = [r for r in self.rows if r.done_at > at]
        return min(rows, key=lambda r: (r.done_at, r.id)) if rows else None

    def last_at_mileage(self, mileage_km: float):
        """The latest re-profiling at or before *mileage_km* (by mileage, then id)."""
        rows = [r for r in self.rows if r.mileage_km <= mileage_km]
        return max(rows, key=lambda r: (r.mileage_km, r.id)) if rows else None

    def since(self, mileage_km: float) -> float | None:
        """*mileage_km* minus the latest re-profiling mileage at or before it (None if
        none), as :func:`mileage_since_reprofiling`."""
        rp = self.last_at_mileage(mileage_km)
        return None if rp is None else mileage_km - rp.mileage_km


def reprofiling_marks(session: Session, wheel_id: int) -> ReprofilingMarks:
    """Every re-profiling of the wheel as ``(id, done_at, mileage_km)`` (one round trip)."""
    stmt = select(Reprofiling.id, Reprofiling.done_at, Reprofiling.mileage_km).where(
        Reprofiling.wheel_id == wheel_id
    )
    return ReprofilingMarks(tuple(core_execute(session, stmt, {})))


def reprofilings_around(
    session: Session, wheel_id: int, at: datetime
) -> tuple[Reprofiling | None, Reprofiling | None]:
    """(latest re-profiling done at or before *at*, first one after it) of the wheel: the
    bounds of the interval that holds a measurement taken at *at*."""
    base = select(Reprofiling).where(Reprofiling.wheel_id == wheel_id)
    before = session.scalar(
        base.where(Reprofiling.done_at <= at).order_by(Reprofiling.done_at.desc()).limit(1)
    )
    after = session.scalar(
        base.where(Reprofiling.done_at > at).order_by(Reprofiling.done_at).limit(1)
    )
    return before, after


def find_reprofiling(
    session: Session, wheel_id: int, mileage_km: float, done_at: datetime
) -> Reprofiling | None:
    """The re-profiling of the wheel at exactly this mileage and time (idempotence)."""
    return session.scalar(
        select(Reprofiling).where(
            Reprofiling.wheel_id == wheel_id,
            Reprofiling.mileage_km == mileage_km,
            Reprofiling.done_at == done_at,
        )
    )


#: ids per ``IN (...)`` of the bulk queries (SQLite's default variable limit is 32 766)
BULK_CHUNK = 2_000


def _chunks(ids) -> list[list[int]]:
    ids = list(ids)
    return [ids[i : i + BULK_CHUNK] for i in range(0, len(ids), BULK_CHUNK)]


def all_wheels(session: Session) -> list[Wheel]:
    """Every wheel of the fleet by trainset, car, axle, side."""
    return list(
        session.scalars(select(Wheel).order_by(Wheel.trainset, Wheel.car, Wheel.axle, Wheel.side))
    )


def count_wheels(session: Session) -> int:
    return int(session.scalar(select(func.count()).select_from(Wheel)) or 0)


def last_reprofiling_mileages(session: Session, wheel_ids) -> dict[int, float]:
    """Wheel id → mileage of its latest re-profiling (wheels without one are left out); one
    query per 2 000 wheels."""
    out: dict[int, float] = {}
    for chunk in _chunks(wheel_ids):
        rows = session.execute(
            select(Reprofiling.wheel_id, func.max(Reprofiling.mileage_km))
            .where(Reprofiling.wheel_id.in_(chunk))
            .group_by(Reprofiling.wheel_id)
        )
        out.update({int(w): float(m) for w, m in rows})
    return out


def wheels_by_ids(session: Session, wheel_ids, *, for_write: bool = False) -> dict[int, Wheel]:
    """Wheel id → wheel, for many wheels (one query per 2 000). *for_write*: as
    :func:`wheels_for_write`, each row locked (``FOR UPDATE`` on PostgreSQL) in id order
    and read after the lock, one query per chunk instead of one per wheel."""
    lock = for_write and session.get_bind().dialect.name != "sqlite"
    out: dict[int, Wheel] = {}
    for chunk in _chunks(sorted(set(wheel_ids)) if lock else wheel_ids):
        stmt = select(Wheel).where(Wheel.id.in_(chunk))
        if lock:  # rows are locked as the sorted scan returns them: in id order
            stmt = (
                stmt.order_by(Wheel.id).with_for_update().execution_options(populate_existing=True)
            )
        out.update({w.id: w for w in session.scalars(stmt)})
    return out
