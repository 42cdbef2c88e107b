"""Roughness profiles. Withdrawn profiles (``withdrawn_at`` set) stay in the table but are
left out of every list and "latest" query; :func:`get_profile` still returns them."""

from __future__ import annotations

from collections import namedtuple
from functools import cache

from sqlalchemy import Float, Integer, bindparam, func, select
from sqlalchemy.orm import Session, load_only

from app.db.models import Profile, Wheel
from app.db.repositories.samples import stored_arrays
from app.db.session import core_execute
from app.schemas.common import MAX_ID

__all__ = [
    "active_profiles_of_wheels",
    "analyses_of_profiles",
    "get_by_hash",
    "get_profile",
    "get_profile_by_hash",
    "health_rows_of_profiles",
    "input_rows_of_wheel",
    "input_rows_of_wheels",
    "latest_profile",
    "list_profiles",
    "order_amplitudes_of_profiles",
    "profile_blobs",
    "profile_for_samples",
    "profile_samples",
    "profiles_by_ids",
    "profiles_with_wheels",
    "wheels_with_profiles",
]


def get_profile(session: Session, profile_id: int) -> Profile | None:
    if not 1 <= profile_id <= MAX_ID:
        return None
    return session.get(Profile, profile_id)


def get_by_hash(session: Session, model, content_hash: str):
    """The *model* row (profile or recording) with these samples, or None."""
    return session.scalar(select(model).where(model.content_hash == content_hash))


def get_profile_by_hash(session: Session, content_hash: str) -> Profile | None:
    return session.scalar(select(Profile).where(Profile.content_hash == content_hash))


def list_profiles(
    session: Session, wheel_id: int, *, since_mileage_km: float | None = None, options=()
) -> list[Profile]:
    """The wheel's active profiles by mileage, then time (*options*: loader options, e.g.
    ``load_only`` of the columns a caller reads)."""
    stmt = select(Profile).where(Profile.wheel_id == wheel_id, Profile.withdrawn_at.is_(None))
    if options:
        stmt = stmt.options(*options)
    if since_mileage_km is not None:
        stmt = stmt.where(Profile.mileage_km >= since_mileage_km)
    return list(session.scalars(stmt.order_by(Profile.mileage_km, Profile.measured_at)))


def wheels_with_profiles(session: Session, at_least: int) -> list[Wheel]:
    """The wheels with at least *at_least* active profiles, by id."""
    n = func.count(Profile.id)
    ids = (
        select(Profile.wheel_id)
        .where(Profile.withdrawn_at.is_(None))
        .group_by(Profile.wheel_id)
        .having(n >= int(at_least))
    )
    return list(session.scalars(select(Wheel).where(Wheel.id.in_(ids)).order_by(Wheel.id)))


def latest_profile(session: Session, wheel_id: int) -> Profile | None:
    return session.scalar(
        select(Profile)
        .where(Profile.wheel_id == wheel_id, Profile.withdrawn_at.is_(None))
        .order_by(Profile.mileage_km.desc(), Profile.measured_at.desc(), Profile.id.desc())
    )


def analyses_of_profiles(session: Session, profile_ids) -> list[tuple[int, dict | None]]:
    """(id, stored analysis JSON) of the given profiles (one query per 2 000)."""
    from app.db.repositories.wheels import _chunks

    out: list[tuple[int, dict | None]] = []
    for chunk in _chunks(sorted(profile_ids)):
        out += session.execute(
            select(Profile.id, Profile.analysis).where(Profile.id.in_(chunk))
        ).all()
    return out


def order_amplitudes_of_profiles(session: Session, profile_ids) -> dict[int, bytes | None]:
    """Profile id → its ``order_amplitudes_um`` column (None: NULL, read the analysis) of the
    given profiles (one query of plain columns per 2 000)."""
    from app.db.repositories.wheels import _chunks

    out: dict[int, bytes | None] = {}
    for chunk in _chunks(sorted(profile_ids)):
        rows = session.execute(
            select(Profile.id, Profile.order_amplitudes_um).where(Profile.id.in_(chunk))
        )
        out.update({int(i): None if b is None else bytes(b) for i, b in rows})
    return out


def active_profiles_of_wheels(session: Session, wheel_ids, *, options=()) -> list[Profile]:
    """The active profiles of many wheels, by wheel, mileage, then time (one query per
    2 000 wheels; *options* as for :func:`list_profiles`)."""
    from app.db.repositories.wheels import _chunks

    out: list[Profile] = []
    for chunk in _chunks(wheel_ids):
        stmt = select(Profile).where(Profile.wheel_id.in_(chunk), Profile.withdrawn_at.is_(None))
        if options:
            stmt = stmt.options(*options)
        out += session.scalars(
            stmt.order_by(Profile.wheel_id, Profile.mileage_km, Profile.measured_at)
        )
    return out


#: The profile columns a forecast's inputs read (``app.services.forecasts``): the history's
#: mileages, times, key figures and band amplitudes, and where the latest one's samples are.
INPUT_COLUMNS = (
    Profile.id, Profile.wheel_id, Profile.measured_at, Profile.mileage_km, Profile.radius_m,
    Profile.spacing_mm, Profile.content_hash, Profile.samples_uri, Profile.band_max_level_db,
    Profile.band_max_order, Profile.oor_mm, Profile.order_amplitudes_um,
)  # fmt: skip


#: A row of :data:`INPUT_COLUMNS` (a named tuple: its fields are read several times per
#: profile, and a named tuple's attribute is ≈ 10× cheaper to read than a SQLAlchemy Row's).
InputRow = namedtuple("InputRow", [c.key for c in INPUT_COLUMNS])


@cache
def _input_rows_statement(since: bool):
    """:func:`list_profiles`' statement (the same conditions and order) of the
    :data:`INPUT_COLUMNS` only, ``:wheel_id`` (and ``:since``) bound per call."""
    stmt = select(*INPUT_COLUMNS).where(
        Profile.wheel_id == bindparam("wheel_id", type_=Integer), Profile.withdrawn_at.is_(None)
    )
    if since:
        stmt = stmt.where(Profile.mileage_km >= bindparam("since", type_=Float))
    return stmt.order_by(Profile.mileage_km, Profile.measured_at)


def input_rows_of_wheel(
    session: Session, wheel_id: int, *, since_mileage_km: float | None = None
) -> list[InputRow]:
    """The :data:`INPUT_COLUMNS` of :func:`list_profiles`' profiles (the wheel's active ones
    since *since_mileage_km*, by mileage, then time) as plain rows (:data:`InputRow`): no ORM
    objects enter the session (building them, and the ORM's per-statement work, was most of
    the upload-time refresh's read of its inputs)."""
    params: dict = {"wheel_id": wheel_id}
    if since_mileage_km is not None:
        params["since"] = since_mileage_km
    rows = core_execute(session, _input_rows_statement(since_mileage_km is not None), params)
    return list(map(InputRow._make, rows))


def profile_for_samples(session: Session, profile_id: int) -> Profile | None:
    """The profile with what :func:`profile_samples` reads loaded (its sample blob or file
    key, spacing and device metadata; not its analysis): the session's object when it holds
    one."""
    cols = (Profile.samples, Profile.samples_uri, Profile.spacing_mm, Profile.content_hash,
            Profile.device_metadata)  # fmt: skip
    return session.get(Profile, profile_id, options=[load_only(*cols)])


def input_rows_of_wheels(session: Session, wheel_ids) -> list[InputRow]:
    """The :data:`INPUT_COLUMNS` of the active profiles of many wheels as plain rows
    (:data:`InputRow`; no ORM objects), in the order of :func:`active_profiles_of_wheels`:
    by wheel, mileage, then time (one query per 2 000 wheels)."""
    from app.db.repositories.wheels import _chunks

    out: list[InputRow] = []
    for chunk in _chunks(wheel_ids):
        out += map(
            InputRow._make,
            session.execute(
                select(*INPUT_COLUMNS)
                .where(Profile.wheel_id.in_(chunk), Profile.withdrawn_at.is_(None))
                .order_by(Profile.wheel_id, Profile.mileage_km, Profile.measured_at)
            ),
        )
    return out


#: The profile columns a health refresh reads (``app.services.health``; the analysis JSON only
#: where the band maximum columns cannot be shown to be the band's, by ``analyses_of_profiles``).
HEALTH_COLUMNS = (
    Profile.id, Profile.measured_at, Profile.mileage_km, Profile.verdicts,
    Profile.band_max_order, Profile.band_max_level_db, Profile.order_amplitudes_um,
)  # fmt: skip


#: A row of :data:`HEALTH_COLUMNS` (a named tuple, as :data:`InputRow`).
HealthRow = namedtuple("HealthRow", [c.key for c in HEALTH_COLUMNS])


def health_rows_of_profiles(session: Session, profile_ids) -> list[HealthRow]:
    """The :data:`HEALTH_COLUMNS` of the given profiles as plain rows (:data:`HealthRow`; no
    ORM objects; one query per 2 000)."""
    from app.db.repositories.wheels import _chunks

    out: list[HealthRow] = []
    for chunk in _chunks(sorted(set(profile_ids))):
        rows = session.execute(select(*HEALTH_COLUMNS).where(Profile.id.in_(chunk)))
        out += map(HealthRow._make, rows)
    return out


def profile_blobs(session: Session, profile_ids) -> dict[int, bytes]:
    """Profile id → the in-row sample blob of the given profiles that keep one."""
    from app.db.repositories.wheels import _chunks

    out: dict[int, bytes] = {}
    for chunk in _chunks(sorted(profile_ids)):
        rows = session.execute(
            select(Profile.id, Profile.samples).where(
                Profile.id.in_(chunk), Profile.samples.is_not(None)
            )
        )
        out.update({int(i): bytes(b) for i, b in rows})
    return out


def profiles_with_wheels(
    session: Session, *, trainset: str | None = None, ordered: bool = True
) -> list[tuple[Profile, Wheel]]:
    """Every active profile with its wheel (statistics); by id when *ordered* (a stable
    order of pairs on every back end)."""
    q = (
        select(Profile, Wheel)
        .join(Wheel, Profile.wheel_id == Wheel.id)
        .where(Profile.withdrawn_at.is_(None))
    )
    if ordered:
        q = q.order_by(Profile.id)
    if trainset:
        q = q.where(Wheel.trainset == trainset)
    return list(session.execute(q).all())


def profile_samples(profile: Profile, store=None):
    """The stored samples of *profile* as a ``wheelpoly_core.profiles.RoughnessProfile``."""
    from wheelpoly_core.profiles import RoughnessProfile

    arrays = stored_arrays(profile, store)
    kwargs = dict(
        position_mm=arrays["position_mm"],
        radius_deviation_um=arrays["radius_deviation_um"],
        spacing_mm=profile.spacing_mm,
        metadata=dict(profile.device_metadata or {}),
    )
    if "track_mm" in arrays:
        kwargs["track_mm"] = arrays["track_mm"]
    return RoughnessProfile(**kwargs)


def profiles_by_ids(session: Session, profile_ids) -> list[Profile]:
    """The profiles with the given ids (one query per 2 000; kept in the session's identity
    map while the caller holds the list)."""
    from app.db.repositories.wheels import _chunks

    out: list[Profile] = []
    for chunk in _chunks(sorted(set(profile_ids))):
        out += session.scalars(select(Profile).where(Profile.id.in_(chunk)))
    return out
