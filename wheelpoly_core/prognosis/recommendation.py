"""The risk-based recommendation of a forecast: the risk level, the first alarm of every
scenario and the sentence that states it.

Risk level and band (docs/decisions/prognosis_shapes.md)
--------------------------------------------------------
A forecast reports one band for everything, the (r, 1 − r) quantile band of the predicted
levels (r the risk level, default 10 % in the service and CLI): its *early* end is the crossing
of the upper quantile curve, reached with probability r by the true level (under the band's
model), the *late* end the crossing of the lower one.  The **recommended re-profiling** is the
early end of the first alarm:

.. math:: d_{rec} = \\min_a d_a^{(1-r)}, \\qquad
          d_{central} = \\min_a d_a^{(1/2)}, \\qquad d_{late} = \\min_a d_a^{(r)}

over the alarm thresholds a (order-level alarm, EN 15313, axle-box alarm), each crossing taken
in the same scenario (all quantities at their upper curve, at their central curve, at their
lower curve), so that the recommendation, the printed band and ``km_to_alarm_band`` are one and
the same pair and d_rec ≤ d_central ≤ d_late always hold (null = beyond the horizon, ordered
last).  The recommendation is therefore null only when the early end is (no alarm within the
horizon even at risk r), and an open late end or a central estimate beyond the horizon is said
in :func:`recommendation_text`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wheelpoly_core.errors import InvalidParameter

__all__ = [
    "DEFAULT_RISK",
    "AlarmBand",
    "check_risk",
    "first_alarm",
    "multiplier_band",
    "no_alarm_reach",
    "open_late_end",
    "ordered_crossings",
    "recommendation_text",
]

#: Default risk level of the service and the CLI (a tenth of the wheels reach the alarm
#: before the recommended mileage, if the band is calibrated).
DEFAULT_RISK = 0.10


def check_risk(risk: float) -> float:
    """*risk* as a float in (0, 0.5), else :class:`InvalidParameter` naming ``risk``."""
    r = float(risk)
    if not (math.isfinite(r) and 0.0 < r < 0.5):
        raise InvalidParameter(f"{risk!r} must be within (0, 0.5)", field="risk")
    return r


def multiplier_band(calibration, risk: float) -> tuple[float, float]:
    """(m_low, m_high) of a calibration at the quantiles (risk, 1 − risk).

    At the calibration's own band the stored ends; otherwise rescaled by z = Φ⁻¹(1 − r):
    m ± (m_high − m)·z/z_cal for a normal posterior, m·(m_high/m)^(z/z_cal) for the log-normal
    default (``sd`` None), exact for both."""
    from wheelpoly_core.prognosis.calibration import quantile_z

    c = calibration
    if abs(risk - c.band[0]) < 1e-12:
        return c.low, c.high
    ratio = quantile_z(1.0 - risk) / quantile_z(c.band[1])
    m = c.multiplier
    if c.sd is None and m > 0 and c.low > 0:
        return m * (c.low / m) ** ratio, m * (c.high / m) ** ratio
    return m - (m - c.low) * ratio, m + (c.high - m) * ratio


def _key(v: float | None) -> float:
    return math.inf if v is None else v


def ordered_crossings(early, central, late):
    """(early, central, late) made monotone: early ≤ central ≤ late with None (beyond the
    horizon) last. The three curves are ordered pointwise, so their crossings are too up to
    the 1 m search tolerance (and the rare non-monotone out-of-round of a scaled profile):
    this removes those last metres rather than report a band that excludes its centre."""
    e, c, la = _key(early), _key(central), _key(late)
    c = max(c, e)
    la = max(la, c)
    return tuple(None if math.isinf(v) else v for v in (e, c, la))


@dataclass(frozen=True)
class AlarmBand:
    """The first alarm in each scenario [km from the forecast's start], None = beyond the
    horizon; ``limiting`` the threshold of the early end (else of the central one), ``late_by``
    the threshold of the late end."""

    early: float | None
    central: float | None
    late: float | None
    limiting: str | None
    central_by: str | None
    late_by: str | None


def first_alarm(thresholds) -> AlarmBand:
    """The :class:`AlarmBand` of the alarm thresholds among *thresholds* (module docstring)."""
    from wheelpoly_core.prognosis.limits import ALARM_THRESHOLDS

    alarms = [t for t in thresholds if t.name in ALARM_THRESHOLDS]

    def first(get):
        hits = [(get(t), t.name) for t in alarms if get(t) is not None]
        return min(hits) if hits else (None, None)

    early, by_e = first(lambda t: t.band_km[0])
    central, by_c = first(lambda t: t.distance_km)
    late, by_l = first(lambda t: t.band_km[1])
    early, central, late = ordered_crossings(early, central, late)
    return AlarmBand(early, central, late, by_e or by_c, by_c, by_l)


def no_alarm_reach(alarm: AlarmBand, horizon_km: float, verified_km: float | None
                   ) -> float | None:  # fmt: skip
    """d_none [km] (module docstring): how far a null recommendation's "no alarm" reaches;
    None when the recommendation is not null."""
    if alarm.early is not None:
        return None
    h = float(horizon_km)
    return h if verified_km is None else min(h, float(verified_km))


def open_late_end(horizon_km: float) -> str:
    """The words for a band whose late end lies beyond the horizon."""
    return f"late end open: beyond the horizon of {horizon_km:,.0f} km"


def recommendation_text(
    alarm: AlarmBand,
    risk: float,
    horizon_km: float,
    start_mileage_km: float = 0.0,
    verified_km: float | None = None,
) -> str:
    """The recommendation in words (mileages since the re-profiling [km]); *verified_km* the
    band's verified distance D_v [km] from the latest profile (None: not limited)."""
    pct = f"{100 * risk:g} %"

    def km(d):
        return f"{start_mileage_km + d:,.0f} km"

    reach = no_alarm_reach(alarm, horizon_km, verified_km)
    if reach is not None and reach < horizon_km:
        return (
            f"no alarm within {reach:,.0f} km of the latest profile, even at the {pct} risk "
            f"level: no re-profiling recommended yet; the band is checked against held-out "
            f"forecasts only that far (beyond it, up to the horizon of {horizon_km:,.0f} km, "
            f"it is extrapolated): measure again by {km(reach)}"
        )
    if alarm.early is None:
        return (
            f"no alarm within the horizon of {horizon_km:,.0f} km, even at the {pct} risk "
            "level: no re-profiling recommended yet"
        )
    if alarm.early == 0.0:
        head = (
            f"re-profile now: the alarm ({alarm.limiting}) is already reached at the {pct} "
            "risk level"
        )
    else:
        head = (
            f"re-profile by {km(alarm.early)} ({alarm.limiting} reached earlier with "
            f"probability {pct})"
        )
    if alarm.central is None:
        tail = (
            f"; the central estimate and the band's late end lie beyond the horizon "
            f"({horizon_km:,.0f} km from the latest profile)"
        )
    elif alarm.late is None:
        tail = (
            f"; central estimate {km(alarm.central)}; {open_late_end(horizon_km)} from the "
            "latest profile"
        )
    else:
        tail = (
            f"; central estimate {km(alarm.central)}; band {km(alarm.early)} – {km(alarm.late)}"
            f" ({100 * (1 - 2 * risk):g} % band"
            + ("" if alarm.late_by in (None, alarm.limiting) else f"; late end: {alarm.late_by}")
            + ")"
        )
    return head + tail
