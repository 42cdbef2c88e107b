"""Queries. Functions take a ``Session`` and never commit (the unit of work does)."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, selectinload

from app.db import samples as sample_codec
from app.db.models import (
    ApiKey,
    AxleboxRecording,
    Profile,
    Reprofiling,
    Wheel,
    WheelHealth,
)

#: Largest id a column holds (32-bit INTEGER on PostgreSQL); larger ids name nothing.
MAX_ID = 2**31 - 1

TRAINSET_RE = re.compile(r"^[A-Za-z0-9_-]{1,40}$")
_KEY_RE = re.compile(
    r"^(?P<t>[A-Za-z0-9_-]{1,40})[./](?P<c>\d{1,3})[./](?P<a>\d{1,3})[./](?P<s>[LR])$"
)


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


def list_wheels(session: Session, trainset: str | None = None) -> list[Wheel]:
    """Wheels in position order, their health loaded in the same round trip (no N+1)."""
    stmt = (
        select(Wheel)
        .options(selectinload(Wheel.health))
        .order_by(Wheel.trainset, Wheel.car, Wheel.axle, Wheel.side)
    )
    if trainset:
        stmt = stmt.where(Wheel.trainset == trainset)
    return list(session.scalars(stmt))


def count_measurements(session: Session, wheel_id: int) -> tuple[int, int]:
    n_p = session.scalar(select(func.count()).where(Profile.wheel_id == wheel_id))
    n_r = session.scalar(select(func.count()).where(AxleboxRecording.wheel_id == wheel_id))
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


# profiles -------------------------------------------------------------------------------


def get_profile(session: Session, profile_id: int) -> Profile | None:
    if not 1 <= profile_id <= MAX_ID:
        return None
    return session.get(Profile, profile_id)


def get_profile_by_hash(session: Session, content_hash: str) -> Profile | None:
    return session.scalar(select(Profile).where(Profile.content_hash == content_hash))


def list_profiles(
    session: Session, wheel_id: int, *, since_mileage_km: float | None = None
) -> list[Profile]:
    stmt = select(Profile).where(Profile.wheel_id == wheel_id)
    if since_mileage_km is not None:
        stmt = stmt.where(Profile.mileage_km >= since_mileage_km)
    return list(session.scalars(stmt.order_by(Profile.mileage_km, Profile.measured_at)))


def latest_profile(session: Session, wheel_id: int) -> Profile | None:
    return session.scalar(
        select(Profile)
        .where(Profile.wheel_id == wheel_id)
        .order_by(Profile.mileage_km.desc(), Profile.measured_at.desc(), Profile.id.desc())
    )


def profile_samples(profile: Profile):
    """The stored samples of *profile* as a ``wheelpoly_core.profiles.RoughnessProfile``."""
    from wheelpoly_core.profiles import RoughnessProfile

    arrays = sample_codec.decode(profile.samples)
    kwargs = dict(
        position_mm=arrays["position_mm"],
        radius_deviation_um=arrays["radius_deviation_um"],
        spacing_mm=profile.spacing_mm,
        metadata=dict(profile.device_metadata or {}),
    )
    if "track_mm" in arrays:
        kwargs["track_mm"] = arrays["track_mm"]
    return RoughnessProfile(**kwargs)


# axle-box recordings --------------------------------------------------------------------


def get_recording(session: Session, recording_id: int) -> AxleboxRecording | None:
    if not 1 <= recording_id <= MAX_ID:
        return None
    return session.get(AxleboxRecording, recording_id)


def get_recording_by_hash(session: Session, content_hash: str) -> AxleboxRecording | None:
    return session.scalar(
        select(AxleboxRecording).where(AxleboxRecording.content_hash == content_hash)
    )


def list_recordings(
    session: Session, wheel_id: int, *, since_mileage_km: float | None = None
) -> list[AxleboxRecording]:
    stmt = select(AxleboxRecording).where(AxleboxRecording.wheel_id == wheel_id)
    if since_mileage_km is not None:
        stmt = stmt.where(AxleboxRecording.mileage_km >= since_mileage_km)
    return list(
        session.scalars(stmt.order_by(AxleboxRecording.mileage_km, AxleboxRecording.recorded_at))
    )


def latest_recording(session: Session, wheel_id: int) -> AxleboxRecording | None:
    return session.scalar(
        select(AxleboxRecording)
        .where(AxleboxRecording.wheel_id == wheel_id)
        .order_by(
            AxleboxRecording.mileage_km.desc(),
            AxleboxRecording.recorded_at.desc(),
            AxleboxRecording.id.desc(),
        )
    )


def recording_samples(rec: AxleboxRecording):
    """The stored samples of *rec* as a ``wheelpoly_core.axlebox.AxleboxRecording``
    (acceleration, speed and, when the upload had them, the sample times ``time_s``)."""
    from wheelpoly_core.axlebox import AxleboxRecording as CoreRecording

    arrays = sample_codec.decode(rec.samples)
    speed = arrays.get("speed_kmh")
    if speed is not None and speed.ndim == 0:
        speed = float(speed)
    meta = dict(rec.device_metadata or {})
    return CoreRecording(
        acceleration=arrays["acceleration"],
        sample_rate_hz=rec.sample_rate_hz,
        speed_kmh=speed,
        time_s=arrays.get("time_s"),  # the sample times when the upload had them (gaps)
        metadata=meta,
        **({"unit": meta["unit"]} if "unit" in meta and _takes_unit() else {}),
    )


def _takes_unit() -> bool:
    import dataclasses

    from wheelpoly_core.axlebox import AxleboxRecording as CoreRecording

    return any(f.name == "unit" for f in dataclasses.fields(CoreRecording))


# health ---------------------------------------------------------------------------------


def get_health(session: Session, wheel_id: int) -> WheelHealth | None:
    return session.scalar(select(WheelHealth).where(WheelHealth.wheel_id == wheel_id))


def fleet_health(
    session: Session, *, trainset: str | None = None, status: str | None = None
) -> list[WheelHealth]:
    stmt = select(WheelHealth).order_by(WheelHealth.wheel_key)
    if trainset:
        stmt = stmt.where(WheelHealth.trainset == trainset)
    if status:
        stmt = stmt.where(WheelHealth.status == status)
    return list(session.scalars(stmt))


def fleet_health_tag(
    session: Session, *, trainset: str | None = None, status: str | None = None
) -> tuple[int, int, int]:
    """(rows, sum of versions, max version) of the selection: changes whenever any row does.

    Each row's version only grows, so the sum strictly increases on every update of a
    selected row; a row entering or leaving the selection changes the count or the sum.
    """
    stmt = select(
        func.count(),
        func.coalesce(func.sum(WheelHealth.version), 0),
        func.coalesce(func.max(WheelHealth.version), 0),
    )
    if trainset:
        stmt = stmt.where(WheelHealth.trainset == trainset)
    if status:
        stmt = stmt.where(WheelHealth.status == status)
    n, s, m = session.execute(stmt).one()
    return int(n), int(s), int(m)


# keys -----------------------------------------------------------------------------------


def get_key_by_hash(session: Session, key_hash: str) -> ApiKey | None:
    return session.scalar(
        select(ApiKey).where(ApiKey.key_hash == key_hash, ApiKey.revoked_at.is_(None))
    )


def as_float_array(x) -> np.ndarray:
    return np.asarray(x, dtype=float)
