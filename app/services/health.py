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
- forecast: the wheel's latest forecast (``wheel_forecast``, refreshed on every profile
  upload) reaches an alarm within ``forecast_watch_km`` → watch (with distance, date, band,
  calibration source);
- an EN 15313 check that gave no verdict (an error: e.g. a diameter outside the table) →
  unknown with the error as its reason, which outranks ok (never read as ok);
- nothing measured since re-profiling → unknown.

Withdrawn measurements are not considered (the repositories leave them out).

The status is the worst of the reasons. The row's ``version`` grows only when the status or
the reasons change, so unchanged health keeps its ETag.
"""

from __future__ import annotations

import math
from datetime import date
from types import SimpleNamespace
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.core.config import Settings
from app.core.wording import calibration_words, limit_words, mode_words
from app.db import order_amplitudes
from app.db import repositories as repo
from app.db.base import utcnow
from app.db.models import PLAN_NO_DAY, PLAN_NO_DISTANCE_KM, Profile, Wheel, WheelHealth

SEVERITY = {"unknown": -1, "ok": 0, "watch": 1, "alarm": 2}
#: How statuses combine: a check that could not be made (``unknown``) outranks ``ok`` — a
#: wheel is never ``ok`` while one of its verdicts is an error — but not watch or alarm.
_RANK = {"ok": 0, "unknown": 1, "watch": 2, "alarm": 3}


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


def fmt_mm(x: float | None) -> str:
    """*x* [mm] to three significant digits, without exponent or trailing zeros
    (0.14520705 → ``0.145``, 0.5 → ``0.5``, 37.42 → ``37.4``, 1234.5 → ``1234``)."""
    if x is None:
        return "n/a"
    x = float(x)
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    decimals = max(0, 2 - math.floor(math.log10(abs(x))))
    text = f"{x:.{decimals}f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


#: EN 15313 verdict names in messages (the codes stay ``en15313_oor``, ``en15313_flat``).
EN15313_WORDS = {"oor": "out-of-round", "flat": "flat"}


def _en15313_message(name: str, value, limit, ok: bool) -> str:
    """Reason text of an EN 15313 verdict (rounded; the reason's data keep full values)."""
    verdict = "pass" if ok else "FAIL"
    limit_text = "no permitted value" if limit is None else f"limit {fmt_mm(limit)} mm"
    if name == "flat" and value is not None and float(value) == 0.0:
        return f"EN 15313 flat: no flat detected ({limit_text}): {verdict}"
    return (
        f"EN 15313 {EN15313_WORDS.get(name, name)}: {fmt_mm(value)} mm vs {limit_text}: {verdict}"
    )


def column_band_maximum(row, low: int, high: int) -> tuple[int, float] | None:
    """The band maximum of :func:`band_maximum` read from a profile's columns
    (``band_max_order``, ``band_max_level_db``, ``order_amplitudes_um``) without its analysis
    JSON, or None when the columns cannot show that they are it (then read the JSON).

    The columns hold the maximum of the band configured at the upload
    (``assess.band_maximum`` of the analysis the JSON stores: the same level, bit for bit,
    and the same rule), which need not be today's band. They are used only when the order
    amplitudes of today's band (the column of 0009, the JSON's amplitudes) show that the
    stored order is today's maximum: every amplitude of the band finite and > 0 (a level
    for each: the JSON's level is None only for a zero amplitude), the stored order the
    largest amplitude by a margin of 10⁻⁹ (a level is 20·log₁₀(A/√2), increasing in A:
    ``spectra.order_spectrum``; 10⁻⁹ in A is 8.7·10⁻⁹ dB, far above the rounding of the
    levels, so no tie of levels and no other order can be the maximum), and the stored level
    that amplitude's level within 10⁻⁶ dB (a row that does not belong to its amplitudes).
    """
    blob, order, level = row.order_amplitudes_um, row.band_max_order, row.band_max_level_db
    if blob is None or order is None or level is None or not 1 <= low <= order <= high:
        return None
    seg = order_amplitudes.band(blob, (low, high))  # (None: an order missing or not finite)
    if seg is None or not (seg > 0).all():
        return None
    k = int(np.argmax(seg))
    top = float(seg[k])
    if low + k != order:
        return None
    if seg.shape[0] > 1 and not top > float(np.partition(seg, -2)[-2]) * (1.0 + 1e-9):
        return None
    level = float(level)
    if not (math.isfinite(level) and abs(level - 20.0 * math.log10(top / math.sqrt(2.0))) <= 1e-6):
        return None
    return int(order), level


def band_maxima(session: Session, rows, s: Settings) -> dict[int, tuple]:
    """Profile id → (order, level_db) of :func:`band_maximum` in the configured band for
    plain profile rows (``repo.health_rows_of_profiles``): from the columns where
    :func:`column_band_maximum` shows them to be it, else from the analysis JSON (one query
    of those analyses per 2 000)."""
    low, high = s.order_band_low, s.order_band_high
    out: dict[int, tuple] = {}
    rest = []
    for r in rows:
        got = column_band_maximum(r, low, high)
        if got is None:
            rest.append(r.id)
        else:
            out[r.id] = got
    for i in range(0, len(rest), _ANALYSES_AT_ONCE):
        for pid, a in repo.analyses_of_profiles(session, rest[i : i + _ANALYSES_AT_ONCE]):
            out[pid] = band_maximum(a or {}, low, high)
    return out


#: Analyses parsed at a time by :func:`band_maxima` (≈ 20 kB of objects each).
_ANALYSES_AT_ONCE = 500


def _profile_reasons(p: Profile, s: Settings, band_max=None) -> list[dict[str, Any]]:
    """*band_max*: the profile's (order, level_db) when known (:func:`band_maxima`; *p* then
    a plain row), else read from its analysis."""
    reasons = []
    if band_max is None:
        band_max = band_maximum(p.analysis or {}, s.order_band_low, s.order_band_high)
    order, level = band_max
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
        if isinstance(verdict, dict) and "error" in verdict and "pass" not in verdict:
            reasons.append(
                {
                    "code": f"en15313_{name}",
                    "status": "unknown",
                    "message": f"EN 15313 {name}: no verdict ({verdict['error']})",
                    "data": base | {"verdict": verdict},
                }
            )
            continue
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
                "message": _en15313_message(name, value, limit, ok),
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


def _forecast_reason(state, s: Settings) -> dict[str, Any]:
    """The ``forecast`` reason from the wheel's latest forecast (``wheel_forecast`` row):
    watch when the earliest alarm crossing lies within ``forecast_watch_km``."""
    km = state.fc_km_to_alarm
    status = "watch" if km is not None and km <= s.forecast_watch_km else "ok"
    src = state.fc_calibration_source
    what = f"{mode_words(state.fc_mode)}, {calibration_words(src)}"
    limit = limit_words(state.fc_limiting_threshold)
    lo, hi = state.fc_km_to_alarm_low, state.fc_km_to_alarm_high
    if km is None and lo is not None:
        # the central estimate is beyond the horizon but the band's early end (the risk-based
        # recommendation) is not: said, so the reason agrees with the plan's date
        message = (
            f"{what}: the central estimate reaches no alarm limit within the horizon, but "
            f"{limit} may be reached from {lo:.0f} km (the band's early end, where the "
            "re-profiling is recommended)"
        )
    elif km is None and getattr(state, "fc_no_alarm_within_km", None) is not None:
        # "no alarm" only as far as the band is verified (issue 15; prognosis.recommendation)
        reach = state.fc_no_alarm_within_km
        start = getattr(state, "fc_start_mileage_km", None)
        by = "" if start is None else f" (by {start + reach:.0f} km since re-profiling)"
        message = (
            f"{what}: no alarm limit reached within {reach:.0f} km, as far as the forecast "
            f"band is checked against held-out forecasts; measure again by then{by}"
        )
    elif km is None:
        message = f"{what}: no alarm limit reached within the horizon"
    elif km <= 0.5:
        # a forecast starting at or past the limit (issue 16, item 23: "reaches … in 0 km")
        message = f"{limit} is already exceeded at the last measurement: re-profile now ({what})"
    else:
        band = ""
        if lo is not None:
            band = f", band {lo:.0f} km – beyond the horizon" if hi is None else (
                f", band {lo:.0f}–{hi:.0f} km")  # fmt: skip
        message = (
            f"{what}: reaches {limit} in {km:.0f} km{band}"
            f"{'' if not state.fc_date else f' (about {state.fc_date})'}; "
            f"watch within {s.forecast_watch_km:g} km"
        )
    disagrees = bool(getattr(state, "fc_model_disagrees", None))
    if disagrees:  # issue 14, item 7: never silently
        message += (
            "; the growth model disagrees with this wheel's history (it predicts the polygon "
            "wears away, the measurements show it growing): the forecast follows the history"
        )
    return {
        "code": "forecast",
        "status": status,
        "message": message,
        "data": {
            "forecast_id": state.fc_id,
            "job_id": state.fc_job_id,
            "mode": state.fc_mode,
            "km_to_alarm": km,
            "band_km": [state.fc_km_to_alarm_low, state.fc_km_to_alarm_high],
            "mileage_km": state.fc_mileage_km,
            "date": state.fc_date,
            "limiting_threshold": state.fc_limiting_threshold,
            "calibration_source": src,
            "model_disagrees": disagrees,
            "watch_km": s.forecast_watch_km,
        },
    }


def _compute(session: Session, state, s: Settings, profiles=None) -> tuple[str, list[dict]]:
    """*profiles*: profile id → (plain row, band maximum) read in bulk (``refresh_health_many``);
    None: the latest profile from the session."""
    since = state.rp_mileage_km
    reasons: list[dict[str, Any]] = []
    if state.profile_id is not None:
        if profiles is None:
            p, band_max = session.get(Profile, state.profile_id), None  # identity map when
        else:  # just written
            p, band_max = profiles.get(state.profile_id, (None, None))
        if p is not None and (since is None or p.mileage_km >= since):
            reasons += _profile_reasons(p, s, band_max)
    if state.recording_id is not None and (since is None or state.recording_mileage_km >= since):
        reason = _recording_reason(
            SimpleNamespace(
                id=state.recording_id,
                recorded_at=state.recorded_at,
                mileage_km=state.recording_mileage_km,
                rms_p99_85_g=state.rms_p99_85_g,
                rms_max_g=state.rms_max_g,
            ),
            s,
        )
        if reason:
            reasons.append(reason)
    if reasons and state.fc_id is not None:
        reasons.append(_forecast_reason(state, s))
    if not reasons:
        msg = (
            "no measurement since the last re-profiling" if since is not None else "no measurement"
        )
        return "unknown", [{"code": "no_data", "status": "unknown", "message": msg, "data": {}}]
    status = max((x["status"] for x in reasons), key=_RANK.__getitem__)
    # worst first, then by code, for a stable order
    reasons.sort(key=lambda x: (-_RANK[x["status"]], x["code"]))
    return status, reasons


def compute_health(session: Session, wheel: Wheel, s: Settings) -> tuple[str, list[dict]]:
    """(status, reasons) of *wheel* from its stored data (one query, plus the latest
    profile unless it is already in the session)."""
    return _compute(session, repo.latest_state(session, wheel.id), s)


def _day(iso_date: str | None) -> int | None:
    if not iso_date:
        return None
    try:
        return (date.fromisoformat(str(iso_date)[:10]) - _EPOCH).days
    except ValueError:
        return None


_EPOCH = date(1970, 1, 1)


def plan_order(state) -> dict[str, Any]:
    """The re-profiling plan's order of a wheel from its latest forecast (the plan sorts by
    recommended date, then distance to it, then key; wheels with neither a recommended date
    nor mileage last): ``due_date``, ``plan_group``, ``plan_day``, ``plan_distance_km``."""
    if state.fc_id is None:
        date_, mileage, dist = None, None, None
    else:
        date_, mileage, dist = state.fc_date, state.fc_mileage_km, state.fc_distance_km
    day = _day(date_) if date_ else None
    return {
        "due_date": date_,
        "plan_group": 0 if (date_ is not None or mileage is not None) else 1,
        "plan_day": PLAN_NO_DAY if day is None else day,
        "plan_distance_km": PLAN_NO_DISTANCE_KM if dist is None else float(dist),
    }


def refresh_health(
    session: Session,
    wheel: Wheel,
    s: Settings,
    *,
    _state=None,
    _flush: bool = True,
    _profiles=None,
) -> WheelHealth:
    """Recompute and store *wheel*'s health (bumps the version only on change of status,
    reasons or due date; the plan order columns follow the forecast; no commit).
    (``_state``: its :func:`~app.db.repositories.latest_state` row when read in bulk;
    ``_profiles``: as for :func:`_compute`.)"""
    state = repo.latest_state(session, wheel.id) if _state is None else _state
    status, reasons = _compute(session, state, s, _profiles)
    order = plan_order(state)
    row = state.WheelHealth
    if row is None:
        row = WheelHealth(
            wheel_id=wheel.id,
            wheel_key=wheel.key,
            trainset=wheel.trainset,
            status=status,
            reasons=reasons,
            version=1,
            updated_at=utcnow(),
            **order,
        )
        session.add(row)
    else:
        if row.status != status or row.reasons != reasons or row.due_date != order["due_date"]:
            row.status = status
            row.reasons = reasons
            row.version = WheelHealth.version + 1  # atomic in SQL
            row.updated_at = utcnow()
        for k, v in order.items():
            if getattr(row, k) != v:
                setattr(row, k, v)
    if _flush:
        session.flush()
    return row


def refresh_health_many(session: Session, wheels: list[Wheel], s: Settings) -> None:
    """:func:`refresh_health` of many wheels: their states in one query per 2 000 wheels,
    their latest profiles in one more, the stored rows updated in (at most) two executemany
    statements, the new ones in one flush (no commit). Call it after their forecasts are
    flushed (the state reads them)."""
    session.flush()
    states = repo.latest_states(session, [w.id for w in wheels])
    pids = [st.profile_id for st in states.values() if st.profile_id is not None]
    # the latest profiles as plain rows of the columns read, their band maxima from the
    # columns where these are shown to be today's band's (else the analysis JSON): loading
    # every Profile with its analysis and parsing it was ≈ 1 ms per wheel of a fleet job
    rows = repo.health_rows_of_profiles(session, pids) if pids else []
    maxima = band_maxima(session, rows, s)
    profiles = {r.id: (r, maxima[r.id]) for r in rows}
    changed, moved, stale = [], [], []
    for w in wheels:
        state = states[w.id]
        row = state.WheelHealth
        if row is None:  # a first health row: as refresh_health writes it
            refresh_health(session, w, s, _state=state, _flush=False, _profiles=profiles)
            continue
        # the stored rows in two executemany UPDATEs (the end state refresh_health leaves:
        # status, reasons, version and time when one of them or the due date changed; else
        # only the plan order, when it moved)
        status, reasons = _compute(session, state, s, profiles)
        order = plan_order(state)
        if row.status != status or row.reasons != reasons or row.due_date != order["due_date"]:
            changed.append({"wheel_id": w.id, "status": status, "reasons": reasons,
                            "updated_at": utcnow(), **order})  # fmt: skip
        elif any(getattr(row, k) != v for k, v in order.items()):
            moved.append({"wheel_id": w.id, **order})
        else:
            continue
        stale.append(row)
    repo.update_health_rows(session, changed, bump_version=True)
    repo.update_health_rows(session, moved)
    session.flush()
    for row in stale:  # read again if used before the commit
        session.expire(row)
