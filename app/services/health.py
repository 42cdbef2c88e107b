"""Wheel health: a status (``ok | watch | alarm | unknown``) with the reasons and their data.

Recomputed whenever data arrive for a wheel (upload, re-profiling). Only measurements made
since the latest re-profiling count. The rules (limits from :class:`Settings`):

- roughness: the highest order level in the band [order_band_low, order_band_high] of the
  latest profile, ``>= order_level_alarm_db`` → alarm, ``>= order_level_watch_db`` → watch;
- EN 15313: a failed wheel-flat or out-of-roundness verdict of the latest profile → alarm;
- EN 15313 margin: a passed verdict whose value reaches ``en15313_watch_fraction`` of the
  limit → watch;
- axle box: the peak RMS (99.85 % value of the 2 s moving RMS) of the latest recording,
  ``>= axlebox_rms_alarm_g`` → alarm, ``>= axlebox_rms_watch_g`` → watch;
- forecast: the latest forecast predicts the alarm within ``forecast_watch_km`` → watch;
- nothing measured since re-profiling → unknown.

The status is the worst of the reasons. The row's ``version`` grows only when the status or
the reasons change, so unchanged health keeps its ETag.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.core.config import Settings
from app.db import repositories as repo
from app.db.base import utcnow
from app.db.models import ForecastResult, Profile, Wheel, WheelHealth

SEVERITY = {"unknown": -1, "ok": 0, "watch": 1, "alarm": 2}


def band_maximum(analysis: dict[str, Any], low: int, high: int) -> tuple[int | None, float | None]:
    """(order, level_db) of the highest order level with ``low <= order <= high``."""
    best: tuple[int | None, float | None] = (None, None)
    for o in analysis.get("orders") or []:
        order, level = o.get("order"), o.get("level_db")
        if order is None or level is None or not (low <= order <= high):
            continue
        if best[1] is None or level > best[1]:
            best = (int(order), float(level))
    return best


def _grade(value: float, watch: float, alarm: float) -> str:
    return "alarm" if value >= alarm else "watch" if value >= watch else "ok"


def _profile_reasons(p: Profile, s: Settings) -> list[dict[str, Any]]:
    reasons = []
    order, level = band_maximum(p.analysis or {}, s.order_band_low, s.order_band_high)
    base = {
        "profile_id": p.id,
        "measured_at": p.measured_at.isoformat(),
        "mileage_km": p.mileage_km,
    }
    if level is not None:
        status = _grade(level, s.order_level_watch_db, s.order_level_alarm_db)
        reasons.append(
            {
                "code": "order_level",
                "status": status,
                "message": (
                    f"order {order} at {level:.1f} dB re 1 µm (watch "
                    f"{s.order_level_watch_db:g}, alarm {s.order_level_alarm_db:g} dB; "
                    f"band {s.order_band_low}–{s.order_band_high})"
                ),
                "data": base
                | {
                    "order": order,
                    "level_db": level,
                    "watch_db": s.order_level_watch_db,
                    "alarm_db": s.order_level_alarm_db,
                    "band": [s.order_band_low, s.order_band_high],
                },
            }
        )
    for name, verdict in sorted((p.verdicts or {}).items()):
        if not isinstance(verdict, dict) or "pass" not in verdict:
            continue
        ok = bool(verdict["pass"])
        status = "ok" if ok else "alarm"
        value, limit = verdict.get("value_mm"), verdict.get("limit_mm")
        if ok and value is not None and limit and value >= s.en15313_watch_fraction * limit:
            status = "watch"
        reasons.append(
            {
                "code": f"en15313_{name}",
                "status": status,
                "message": f"EN 15313 {name}: {verdict.get('value_mm')} mm vs limit "
                f"{verdict.get('limit_mm')} mm: {'pass' if ok else 'FAIL'}",
                "data": base | {"verdict": verdict},
            }
        )
    return reasons


def _recording_reason(r, s: Settings) -> dict[str, Any] | None:
    if r.rms_p99_85_g is None:
        return None
    status = _grade(r.rms_p99_85_g, s.axlebox_rms_watch_g, s.axlebox_rms_alarm_g)
    return {
        "code": "axlebox_rms",
        "status": status,
        "message": (
            f"axle-box peak RMS (99.85 %) {r.rms_p99_85_g:.2f} g "
            f"(watch {s.axlebox_rms_watch_g:g}, alarm {s.axlebox_rms_alarm_g:g} g)"
        ),
        "data": {
            "recording_id": r.id,
            "recorded_at": r.recorded_at.isoformat(),
            "mileage_km": r.mileage_km,
            "rms_p99_85_g": r.rms_p99_85_g,
            "rms_max_g": r.rms_max_g,
            "watch_g": s.axlebox_rms_watch_g,
            "alarm_g": s.axlebox_rms_alarm_g,
        },
    }


def _forecast_reason(session: Session, wheel: Wheel, s: Settings) -> dict[str, Any] | None:
    fr = session.scalar(
        select(ForecastResult)
        .where(ForecastResult.wheel_id == wheel.id, ForecastResult.km_to_alarm.is_not(None))
        .order_by(ForecastResult.created_at.desc(), ForecastResult.id.desc())
    )
    if fr is None:
        return None
    status = "watch" if fr.km_to_alarm <= s.forecast_watch_km else "ok"
    return {
        "code": "forecast",
        "status": status,
        "message": f"forecast reaches the alarm level in {fr.km_to_alarm:.0f} km "
        f"(watch within {s.forecast_watch_km:g} km)",
        "data": {"job_id": fr.job_id, "km_to_alarm": fr.km_to_alarm},
    }


def compute_health(session: Session, wheel: Wheel, s: Settings) -> tuple[str, list[dict]]:
    """(status, reasons) of *wheel* from its stored data."""
    rp = repo.last_reprofiling(session, wheel.id)
    since = rp.mileage_km if rp is not None else None
    reasons: list[dict[str, Any]] = []
    p = repo.latest_profile(session, wheel.id)
    if p is not None and (since is None or p.mileage_km >= since):
        reasons += _profile_reasons(p, s)
    r = repo.latest_recording(session, wheel.id)
    if r is not None and (since is None or r.mileage_km >= since):
        reason = _recording_reason(r, s)
        if reason:
            reasons.append(reason)
    if reasons:
        fc = _forecast_reason(session, wheel, s)
        if fc:
            reasons.append(fc)
    if not reasons:
        msg = "no measurement since the last re-profiling" if rp else "no measurement"
        return "unknown", [{"code": "no_data", "status": "unknown", "message": msg, "data": {}}]
    status = max((x["status"] for x in reasons), key=SEVERITY.__getitem__)
    # worst first, then by code, for a stable order
    reasons.sort(key=lambda x: (-SEVERITY[x["status"]], x["code"]))
    return status, reasons


def refresh_health(session: Session, wheel: Wheel, s: Settings) -> WheelHealth:
    """Recompute and store *wheel*'s health (bumps the version only on change; no commit)."""
    status, reasons = compute_health(session, wheel, s)
    row = repo.get_health(session, wheel.id)
    if row is None:
        row = WheelHealth(
            wheel_id=wheel.id,
            wheel_key=wheel.key,
            trainset=wheel.trainset,
            status=status,
            reasons=reasons,
            version=1,
            updated_at=utcnow(),
        )
        session.add(row)
    elif row.status != status or row.reasons != reasons:
        row.status = status
        row.reasons = reasons
        row.version = WheelHealth.version + 1  # atomic in SQL
        row.updated_at = utcnow()
    session.flush()
    return row
