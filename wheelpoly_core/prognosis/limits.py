"""Limits a forecast is checked against and the search for a threshold's first crossing.

- :class:`Limits`: the operator's order-level watch/alarm over an order band, the axle-box
  peak-RMS watch/alarm, the EN 15313 speed (the service's settings are passed in).
- :class:`AxleboxModel`: a fitted correlation y = a + b·L_max of axle-box peak RMS [g] with
  the band maximum level [dB re 1 µm], turning an RMS limit into a level.
- :class:`Threshold`: the first crossing of one limit with its band (distances from the
  forecast's start [km], mileages since the re-profiling [km]).
- :func:`first_crossing`: the first distance at which a function of distance reaches a limit,
  on a grid refined to 1 m by a safeguarded regula falsi; :func:`first_crossings`: several
  such searches in lockstep, each round's probes evaluated together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "ALARM_THRESHOLDS",
    "CROSSING_TOL_KM",
    "AxleboxModel",
    "Limits",
    "Threshold",
    "first_crossing",
    "first_crossings",
]

#: Thresholds whose crossing fixes the recommended re-profiling.
ALARM_THRESHOLDS = ("order_level_alarm", "en15313_oor", "axlebox_rms_alarm")
_BISECTIONS = 40
#: Resolution of a threshold crossing [km] (1 m).
CROSSING_TOL_KM = 1e-3
_CROSSING_TOL_KM = CROSSING_TOL_KM


@dataclass(frozen=True)
class Limits:
    """Operator limits (the service's settings are passed in; core reads no settings).

    Attributes
    ----------
    band : (int, int)
        Orders whose highest level is checked (default 10–30).
    order_level_watch_db, order_level_alarm_db : float
        [dB re 1 µm] (defaults 24 and 30, docs/decisions/profiles.md).
    axlebox_rms_watch_g, axlebox_rms_alarm_g : float
        Peak RMS (99.85 % of the 2 s moving RMS) [g] (defaults 20 and 50).
    en15313_speed_kmh : float or None
        Maximum operating speed for the EN 15313 out-of-round row (default: the forecast speed).
    """

    band: tuple[int, int] = (10, 30)
    order_level_watch_db: float = 24.0
    order_level_alarm_db: float = 30.0
    axlebox_rms_watch_g: float = 20.0
    axlebox_rms_alarm_g: float = 50.0
    en15313_speed_kmh: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "band": list(self.band),
            "order_level_watch_db": self.order_level_watch_db,
            "order_level_alarm_db": self.order_level_alarm_db,
            "axlebox_rms_watch_g": self.axlebox_rms_watch_g,
            "axlebox_rms_alarm_g": self.axlebox_rms_alarm_g,
            "en15313_speed_kmh": self.en15313_speed_kmh,
        }


@dataclass(frozen=True)
class AxleboxModel:
    """Fitted correlation of axle-box peak RMS [g] with the band maximum level [dB re 1 µm].

    y = intercept_g + slope_g_per_db·L_max (least squares, :func:`statistics.correlate` with
    x = band maximum level, y = peak RMS).
    """

    slope_g_per_db: float
    intercept_g: float
    n: int
    r_squared: float | None
    source: str = "wheel"

    @classmethod
    def from_correlation(cls, corr, *, source: str = "fleet") -> AxleboxModel:
        """From a :class:`wheelpoly_core.statistics.Correlation` (x = L_max dB, y = g)."""
        return cls(float(corr.slope), float(corr.intercept), int(corr.n), float(corr.r_squared),
                   source)  # fmt: skip

    @classmethod
    def fit(cls, band_max_db, peak_rms_g, *, source: str = "fleet") -> AxleboxModel:
        """Least-squares fit of peak RMS [g] on the band maximum level [dB re 1 µm] of the
        profile paired with each recording (:func:`wheelpoly_core.statistics.pair_by_mileage`),
        via :func:`wheelpoly_core.statistics.correlate` (≥ 3 pairs)."""
        from wheelpoly_core.statistics import correlate

        return cls.from_correlation(correlate(band_max_db, peak_rms_g), source=source)

    def level_for(self, rms_g: float) -> float | None:
        """The band maximum level [dB] at which the model reaches ``rms_g`` (None if slope ≤ 0)."""
        if not self.slope_g_per_db > 0:
            return None
        return (rms_g - self.intercept_g) / self.slope_g_per_db

    def to_dict(self) -> dict[str, Any]:
        return {
            "slope_g_per_db": self.slope_g_per_db,
            "intercept_g": self.intercept_g,
            "n": self.n,
            "r_squared": self.r_squared,
            "source": self.source,
            "x": "band maximum order level [dB re 1 um]",
            "y": "axle-box peak RMS [g]",
        }


@dataclass(frozen=True)
class Threshold:
    """First crossing of one limit (distances from the latest profile, mileages since the
    re-profiling); None beyond the horizon."""

    name: str
    limit: float | None
    unit: str
    distance_km: float | None
    mileage_km: float | None
    date: str | None
    band_km: tuple[float | None, float | None]
    band_mileage_km: tuple[float | None, float | None]
    note: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {
            "name": self.name,
            "limit": self.limit,
            "unit": self.unit,
            "distance_km": self.distance_km,
            "mileage_km": self.mileage_km,
            "date": self.date,
            "band_km": list(self.band_km),
            "band_mileage_km": list(self.band_mileage_km),
        }
        if self.note:
            d["note"] = self.note
        return d


def first_crossing(fun, limit: float, grid: np.ndarray) -> float | None:
    """First d in [0, grid[-1]] with fun(d) ≥ limit, to :data:`_CROSSING_TOL_KM`.

    Grid search for the first bracketing interval, then a safeguarded regula falsi
    (Illinois variant; Dowell & Jarratt 1971, BIT 11, 168–174) that probes its estimate
    ±½ tolerance in one call of *fun* and stops once the two probes bracket the limit; a
    bisection step is taken whenever the bracket did not halve. The result ``hi`` has
    fun(hi) ≥ limit and a point < limit within the tolerance below it, as plain bisection
    to the same tolerance gives, in about 3–6 calls of *fun* instead of ~23.
    """
    search = _search(limit, grid)
    try:
        d = next(search)
        while True:
            d = search.send(fun(d))
    except StopIteration as stop:
        return stop.value


def first_crossings(searches, grid: np.ndarray, evaluate=None) -> list[float | None]:
    """``[first_crossing(fun, limit, grid) for fun, limit in searches]``, the searches run
    in lockstep: each round's points of every unfinished search (its grid first, then its
    probes) are asked of *evaluate* in one call, ``evaluate([(i, d), ...])`` → the values
    ``searches[i][0](d)`` of each, in that order (default: each *fun* called on its own).
    The same steps as :func:`first_crossing` search by search, so the same crossings when
    *evaluate* gives the values each *fun* gives; a forecast evaluates the probes of its
    nine searches together (one level model and one matrix product per round instead of
    one per probe: the probes were most of a fleet job's forecast CPU)."""
    if evaluate is None:

        def evaluate(reqs):
            return [searches[i][0](d) for i, d in reqs]

    out: list[float | None] = [None] * len(searches)
    live: dict[int, Any] = {}
    asked: list[tuple[int, np.ndarray]] = []
    for i, (_, limit) in enumerate(searches):
        live[i] = _search(limit, grid)
        asked.append((i, next(live[i])))
    while asked:
        values = evaluate(asked)
        nxt = []
        for (i, _), v in zip(asked, values, strict=True):
            try:
                nxt.append((i, live[i].send(v)))
            except StopIteration as stop:
                out[i] = stop.value
        asked = nxt
    return out


def _search(limit: float, grid: np.ndarray):
    """:func:`first_crossing`'s steps as a generator: yields the points to evaluate (the
    grid, then each pair of probes), is sent their values, returns the crossing."""
    v = yield grid
    hit = np.nonzero(v >= limit)[0]
    if hit.size == 0:
        return None
    i = int(hit[0])
    if i == 0:
        return 0.0
    lo, hi = float(grid[i - 1]), float(grid[i])
    f_lo, f_hi = float(v[i - 1]) - limit, float(v[i]) - limit
    half = 0.4999 * _CROSSING_TOL_KM
    side = 0
    bisect = False
    for _ in range(2 * _BISECTIONS):  # at least halves every second step
        width = hi - lo
        if width < _CROSSING_TOL_KM:
            break
        if bisect or not (math.isfinite(f_lo) and math.isfinite(f_hi)) or f_hi <= f_lo:
            x = 0.5 * (lo + hi)
        else:
            x = lo + width * (-f_lo) / (f_hi - f_lo)
        x = min(max(x, lo + half), hi - half)
        pts = np.array([x - half, x + half])
        fv = np.asarray((yield pts), dtype=float) - limit
        if fv[0] >= 0.0:  # the crossing is below the probes
            hi, f_hi = float(pts[0]), float(fv[0])
            if side == 1:
                f_lo *= 0.5  # Illinois: the same end moved twice
            side = 1
        elif fv[1] >= 0.0:  # the probes bracket it
            lo, hi = float(pts[0]), float(pts[1])
            break
        else:  # above the probes
            lo, f_lo = float(pts[1]), float(fv[1])
            if side == -1:
                f_hi *= 0.5
            side = -1
        bisect = (hi - lo) > 0.5 * width
    return hi
