"""SQLAlchemy 2 models (see docs/decisions/service.md for the choices).

Raw samples are stored losslessly as a compressed ``.npz`` of float64 arrays
(:mod:`app.db.samples`); the content hash is the SHA-256 of those arrays' bytes, unique per
table, so an identical re-upload finds the existing row (and a race ends in the constraint).
The analysis is stored whole as JSON (``to_dict()`` of the core result) and its key figures
as indexed columns.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from app.db.base import Base, UTCDateTime, utcnow

HEALTH_STATUSES = ("ok", "watch", "alarm", "unknown")
ROLES = ("reader", "uploader", "planner", "admin")
JOB_STATUSES = ("queued", "running", "succeeded", "partial", "failed", "cancelled")
RECORD_TYPES = ("profile", "axlebox_recording")
AUDIT_ACTIONS = ("correct", "withdraw", "restore")
#: Sentinels of the plan order for a wheel without a recommended date / distance.
PLAN_NO_DAY = 99_999_999
PLAN_NO_DISTANCE_KM = 1e12


def _in(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class Trainset(Base):
    """A trainset (unit): its name (the prefix of its wheels' keys), its type (which fixes the
    composition of motor and trailer cars, hence each wheel's car type) and its home depot.
    A row is created on first sight of the name (type and depot unknown until registered);
    ``version`` grows on every change (fleet reads' ETags)."""

    __tablename__ = "trainset"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(40), unique=True)
    type_code: Mapped[str | None] = mapped_column(String(40), index=True)
    depot: Mapped[str | None] = mapped_column(String(80), index=True)
    version: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Wheel(Base):
    """A wheel position (trainset, car, axle, side); ``key`` like ``CR400-0101/1/4/L``."""

    __tablename__ = "wheel"
    __table_args__ = (
        UniqueConstraint("trainset", "car", "axle", "side"),
        CheckConstraint(_in("side", ("L", "R")), name="side"),
        CheckConstraint("car >= 0 AND axle >= 0", name="position"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    key: Mapped[str] = mapped_column(String(80), unique=True)
    trainset: Mapped[str] = mapped_column(String(40), index=True)
    car: Mapped[int] = mapped_column(Integer)
    axle: Mapped[int] = mapped_column(Integer)
    side: Mapped[str] = mapped_column(String(1))
    nominal_radius_m: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    health: Mapped[WheelHealth | None] = relationship(back_populates="wheel", uselist=False)
    trainset_info: Mapped[Trainset | None] = relationship(
        primaryjoin="foreign(Wheel.trainset) == Trainset.name", viewonly=True, uselist=False
    )

    @property
    def url_key(self) -> str:
        """The key as used in URL paths: ``CR400-0101.1.4.L``."""
        return f"{self.trainset}.{self.car}.{self.axle}.{self.side}"


class Reprofiling(Base):
    """A re-profiling (turning) event; growth is measured from the latest one."""

    __tablename__ = "reprofiling"
    __table_args__ = (
        Index(None, "wheel_id", "mileage_km"),
        # the same event posted twice is one row (idempotent re-profiling)
        UniqueConstraint("wheel_id", "mileage_km", "done_at"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    wheel_id: Mapped[int] = mapped_column(ForeignKey("wheel.id", ondelete="CASCADE"))
    done_at: Mapped[datetime] = mapped_column(UTCDateTime)
    mileage_km: Mapped[float] = mapped_column(Float)
    radius_m: Mapped[float | None] = mapped_column(Float)
    note: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Profile(Base):
    """A roughness profile measurement with its analysis."""

    __tablename__ = "profile"
    __table_args__ = (Index(None, "wheel_id", "measured_at"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    wheel_id: Mapped[int] = mapped_column(ForeignKey("wheel.id", ondelete="CASCADE"))
    measured_at: Mapped[datetime] = mapped_column(UTCDateTime)
    mileage_km: Mapped[float] = mapped_column(Float, index=True)
    mileage_since_reprofiling_km: Mapped[float | None] = mapped_column(Float)
    device: Mapped[str | None] = mapped_column(String(120))
    filename: Mapped[str | None] = mapped_column(String(255))
    source_format: Mapped[str] = mapped_column(String(8))
    spacing_mm: Mapped[float] = mapped_column(Float)
    n_samples: Mapped[int] = mapped_column(Integer)
    radius_m: Mapped[float] = mapped_column(Float)
    content_hash: Mapped[str] = mapped_column(String(64), unique=True)
    samples: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    #: where the samples live when not in ``samples`` (a path under the sample root; 0004)
    samples_uri: Mapped[str | None] = mapped_column(String(300))
    device_metadata: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    analysis: Mapped[dict[str, Any]] = mapped_column(JSON)
    #: every order's amplitude [µm] of ``analysis`` as little-endian float64 (orders 1…N, NaN
    #: where missing; ``app.db.order_amplitudes``); NULL: read ``analysis`` (0009)
    order_amplitudes_um: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    verdicts: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    # key figures
    dominant_order: Mapped[int | None] = mapped_column(Integer)
    peak_to_peak_um: Mapped[float | None] = mapped_column(Float)
    band_max_level_db: Mapped[float | None] = mapped_column(Float, index=True)
    band_max_order: Mapped[int | None] = mapped_column(Integer)
    max_flat_length_mm: Mapped[float | None] = mapped_column(Float)
    oor_mm: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # corrections and withdrawal (the audit trail is in RecordAudit)
    revision: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    withdrawn_at: Mapped[datetime | None] = mapped_column(UTCDateTime)

    wheel: Mapped[Wheel] = relationship()


class AxleboxRecording(Base):
    """An axle-box acceleration recording with its analysis summary."""

    __tablename__ = "axlebox_recording"
    __table_args__ = (Index(None, "wheel_id", "recorded_at"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    wheel_id: Mapped[int] = mapped_column(ForeignKey("wheel.id", ondelete="CASCADE"))
    recorded_at: Mapped[datetime] = mapped_column(UTCDateTime)
    mileage_km: Mapped[float] = mapped_column(Float, index=True)
    mileage_since_reprofiling_km: Mapped[float | None] = mapped_column(Float)
    device: Mapped[str | None] = mapped_column(String(120))
    filename: Mapped[str | None] = mapped_column(String(255))
    source_format: Mapped[str] = mapped_column(String(8))
    sample_rate_hz: Mapped[float] = mapped_column(Float)
    n_samples: Mapped[int] = mapped_column(Integer)
    radius_m: Mapped[float] = mapped_column(Float)
    speed_kmh_mean: Mapped[float | None] = mapped_column(Float)
    content_hash: Mapped[str] = mapped_column(String(64), unique=True)
    samples: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    #: where the samples live when not in ``samples`` (a path under the sample root; 0004)
    samples_uri: Mapped[str | None] = mapped_column(String(300))
    device_metadata: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    analysis: Mapped[dict[str, Any]] = mapped_column(JSON)
    # key figures [g]
    rms_max_g: Mapped[float | None] = mapped_column(Float)
    rms_p99_85_g: Mapped[float | None] = mapped_column(Float, index=True)
    rms_mean_g: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # corrections and withdrawal (the audit trail is in RecordAudit)
    revision: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    withdrawn_at: Mapped[datetime | None] = mapped_column(UTCDateTime)

    wheel: Mapped[Wheel] = relationship()


class WheelHealth(Base):
    """Current health of a wheel. ``version`` increases on every change (ETags)."""

    __tablename__ = "wheel_health"
    __table_args__ = (
        CheckConstraint(_in("status", HEALTH_STATUSES), name="status"),
        Index(None, "wheel_key"),
        Index(None, "updated_at"),
        Index("ix_wheel_health_plan", "plan_group", "plan_day", "plan_distance_km", "wheel_key"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    wheel_id: Mapped[int] = mapped_column(ForeignKey("wheel.id", ondelete="CASCADE"), unique=True)
    wheel_key: Mapped[str] = mapped_column(String(80))
    trainset: Mapped[str] = mapped_column(String(40), index=True)
    status: Mapped[str] = mapped_column(String(8), index=True)
    reasons: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    version: Mapped[int] = mapped_column(Integer, default=1)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # the re-profiling plan's order (migration 0004; docs/decisions/fleet.md): wheels with a
    # recommended date or mileage first (plan_group 0), by date (days since 1970-01-01),
    # distance to the recommendation [km], then key; others last (group 1, sentinels)
    due_date: Mapped[str | None] = mapped_column(String(10))
    plan_group: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    plan_day: Mapped[int] = mapped_column(
        Integer, default=PLAN_NO_DAY, server_default=str(PLAN_NO_DAY)
    )
    plan_distance_km: Mapped[float] = mapped_column(
        Float, default=PLAN_NO_DISTANCE_KM, server_default=str(int(PLAN_NO_DISTANCE_KM))
    )

    wheel: Mapped[Wheel] = relationship(back_populates="health")


class ApiKey(Base):
    """An API key: only the SHA-256 of the token is stored."""

    __tablename__ = "api_key"
    __table_args__ = (CheckConstraint(_in("role", ROLES), name="role"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    role: Mapped[str] = mapped_column(String(16))
    name: Mapped[str | None] = mapped_column(String(120))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class ForecastJob(Base):
    """A forecast request; the database is the record of job state (see app.jobs)."""

    __tablename__ = "forecast_job"
    __table_args__ = (CheckConstraint(_in("status", JOB_STATUSES), name="status"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    status: Mapped[str] = mapped_column(String(12), index=True, default="queued")
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    error: Mapped[str | None] = mapped_column(Text)
    runner: Mapped[str | None] = mapped_column(String(40))
    created_by_key_id: Mapped[int | None] = mapped_column(
        ForeignKey("api_key.id", ondelete="SET NULL")
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    # forecast jobs (migration 0003; see docs/decisions/forecast_jobs.md)
    idempotency_key: Mapped[str | None] = mapped_column(String(200), unique=True)
    step: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    n_wheels: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    n_done: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    attempts: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    lease_owner: Mapped[str | None] = mapped_column(String(64))
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class ForecastResult(Base):
    """Per-wheel forecast of a job; unique per (job, wheel) so writes are idempotent."""

    __tablename__ = "forecast_result"
    __table_args__ = (UniqueConstraint("job_id", "wheel_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("forecast_job.id", ondelete="CASCADE"))
    wheel_id: Mapped[int] = mapped_column(ForeignKey("wheel.id", ondelete="CASCADE"), index=True)
    result: Mapped[dict[str, Any]] = mapped_column(JSON)
    km_to_alarm: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    error: Mapped[str | None] = mapped_column(Text)  # migration 0003: the wheel failed


class RecordAudit(Base):
    """One correction or withdrawal of a stored measurement: who (key id and name), when,
    what the record was (``before``) and became (``after``), and why."""

    __tablename__ = "record_audit"
    __table_args__ = (
        CheckConstraint(_in("record_type", RECORD_TYPES), name="record_type"),
        CheckConstraint(_in("action", AUDIT_ACTIONS), name="action"),
        Index(None, "record_type", "record_id"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    record_type: Mapped[str] = mapped_column(String(20))
    record_id: Mapped[int] = mapped_column(Integer)
    wheel_id: Mapped[int] = mapped_column(ForeignKey("wheel.id", ondelete="CASCADE"), index=True)
    action: Mapped[str] = mapped_column(String(12))
    key_id: Mapped[int | None] = mapped_column(ForeignKey("api_key.id", ondelete="SET NULL"))
    actor: Mapped[str] = mapped_column(String(160))
    at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    before: Mapped[dict[str, Any]] = mapped_column(JSON)
    after: Mapped[dict[str, Any]] = mapped_column(JSON)
    reason: Mapped[str | None] = mapped_column(Text)


class WheelForecast(Base):
    """The latest forecast of a wheel (either mode): the screening forecast refreshed on every
    profile upload, or a job's result. One row per wheel (migration 0003)."""

    __tablename__ = "wheel_forecast"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    wheel_id: Mapped[int] = mapped_column(ForeignKey("wheel.id", ondelete="CASCADE"), unique=True)
    trainset: Mapped[str] = mapped_column(String(40), index=True)
    mode: Mapped[str] = mapped_column(String(12))
    job_id: Mapped[int | None] = mapped_column(ForeignKey("forecast_job.id", ondelete="SET NULL"))
    profile_id: Mapped[int | None] = mapped_column(ForeignKey("profile.id", ondelete="SET NULL"))
    own_fit: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    result: Mapped[dict[str, Any]] = mapped_column(JSON)
    km_to_alarm: Mapped[float | None] = mapped_column(Float)
    km_to_alarm_low: Mapped[float | None] = mapped_column(Float)
    km_to_alarm_high: Mapped[float | None] = mapped_column(Float)
    recommended_mileage_km: Mapped[float | None] = mapped_column(Float)
    recommended_date: Mapped[str | None] = mapped_column(String(10))
    limiting_threshold: Mapped[str | None] = mapped_column(String(40))
    calibration_source: Mapped[str | None] = mapped_column(String(12))
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # what a plan row shows, so that a plan page reads no result document (migration 0004)
    recommended_distance_km: Mapped[float | None] = mapped_column(Float)
    band_low_km: Mapped[float | None] = mapped_column(Float)
    band_high_km: Mapped[float | None] = mapped_column(Float)
    dominant_order: Mapped[int | None] = mapped_column(Integer)
    start_mileage_km: Mapped[float | None] = mapped_column(Float)
    # how far a null recommendation's "no alarm" reaches [km from the start] when that is short
    # of the horizon (the band verified less far; null otherwise; migration 0008)
    no_alarm_within_km: Mapped[float | None] = mapped_column(Float)


class ForecastRefresh(Base):
    """A wheel whose forecast (and health) must be refreshed: the durable queue of the
    deferred upload-time refresh (``forecast_on_upload=deferred``; migration 0004). One row per
    wheel; the first upload since the wheel's last refresh sets ``requested_at`` (later ones
    keep it: its age is the staleness); the refresher deletes the row under the wheel's row
    lock, so a later upload (which takes that lock first) queues the wheel again after it."""

    __tablename__ = "forecast_refresh"

    wheel_id: Mapped[int] = mapped_column(
        ForeignKey("wheel.id", ondelete="CASCADE"), primary_key=True
    )
    requested_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, index=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0, server_default="0")


class SigninLinkUse(Base):
    """The nonce of a one-time sign-in link, stored when the link is exchanged (migration
    0006_signin): the primary key makes the exchange single-use across processes and
    restarts (a second insert of the nonce fails). Rows are purged once the link expired."""

    __tablename__ = "signin_link_use"

    nonce: Mapped[str] = mapped_column(String(40), primary_key=True)
    key_id: Mapped[int] = mapped_column(ForeignKey("api_key.id", ondelete="CASCADE"), index=True)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime, index=True)
    used_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class DashboardSession(Base):
    """A dashboard session (migration 0006_signin): its id is signed into the cookie; the
    cookie is honoured only while this row exists with ``ended_at`` null and unexpired, so
    signing out ends the session on the server (a copied cookie dies with it)."""

    __tablename__ = "dashboard_session"

    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    key_id: Mapped[int] = mapped_column(ForeignKey("api_key.id", ondelete="CASCADE"), index=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime, index=True)
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class ShapeChoice(Base):
    """A planner's run of the fleet's shape choice (``POST /fleet/shape-choice``, migration
    0007_shape_choice; ``wheelpoly_core.prognosis.shape_choice``): the growth shapes the
    fleet's forecasts may weigh, chosen on the fleet's own backtest of the distance to the
    alarm, with the comparison it was chosen on. Append-only: the latest adopted row applies
    (``WHEELPOLY_FORECAST_SHAPES=auto``), earlier rows are the audit trail."""

    __tablename__ = "shape_choice"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    shapes: Mapped[str] = mapped_column(String(200))
    chosen: Mapped[bool] = mapped_column(Boolean)
    meets_targets: Mapped[bool] = mapped_column(Boolean)
    reason: Mapped[str] = mapped_column(Text)
    n_histories: Mapped[int] = mapped_column(Integer)
    n_scored: Mapped[int] = mapped_column(Integer)
    evidence: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_by_key_id: Mapped[int | None] = mapped_column(
        ForeignKey("api_key.id", ondelete="SET NULL")
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, index=True)
