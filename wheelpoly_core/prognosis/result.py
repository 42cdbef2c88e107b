"""The forecast of one wheel as a value: :class:`Forecast` (its fields, the thresholds' crossings,
the recommendation and the trajectory; ``to_dict()`` is the CLI/API JSON). Built by
:mod:`wheelpoly_core.prognosis.forecast`, which also exports it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wheelpoly_core.prognosis.calibration import Calibration
from wheelpoly_core.prognosis.limits import AxleboxModel, Limits, Threshold
from wheelpoly_core.prognosis.trajectory import LevelModel, Trajectory

__all__ = ["Forecast"]


@dataclass(frozen=True)
class Forecast:
    """The forecast of one wheel (module docstring); ``to_dict()`` is the CLI/API JSON."""

    mode: str
    thresholds: tuple[Threshold, ...]
    recommended_reprofiling_km: float | None
    recommended_reprofiling_distance_km: float | None
    recommended_reprofiling_date: str | None
    recommended_reprofiling_band_km: tuple[float | None, float | None]
    limiting_threshold: str | None
    dominant_order: int | None
    calibration: Calibration
    trajectory: Trajectory
    growth_db_per_1000km: np.ndarray  # calibrated m·g_n (band orders: r_j), orders 1 … n_max
    start_mileage_km: float
    start_date: str | None
    km_per_day: float | None
    horizon_km: float
    radius_m: float
    limits: Limits
    axlebox: AxleboxModel | None = None
    oor_definition: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)
    risk: float = 0.05
    recommended_reprofiling_central_km: float | None = None
    recommended_reprofiling_central_distance_km: float | None = None
    recommended_reprofiling_central_date: str | None = None
    recommended_reprofiling_band_distance_km: tuple[float | None, float | None] = (None, None)
    recommended_reprofiling_text: str = ""
    shapes: dict[str, Any] | None = None
    #: how far a null recommendation's "no alarm" reaches [km from the start]: min(horizon,
    #: band_verified_km) (recommendation.py); None when the recommendation is not null
    no_alarm_within_km: float | None = None
    #: the conformal band's verified distance D_v [km from the start] (conformal.py); None
    #: for the model band
    band_verified_km: float | None = None
    _levels: LevelModel | None = field(default=None, repr=False, compare=False)
    _band_idx: np.ndarray | None = field(default=None, repr=False, compare=False)

    def threshold(self, name: str) -> Threshold | None:
        """The threshold called *name*, or None."""
        return next((t for t in self.thresholds if t.name == name), None)

    def levels_at(self, distance_km: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mid, low, high) predicted levels [dB] of orders 1 … n_max at one distance [km]."""
        lm = self._levels
        d = np.array([float(distance_km)])
        return tuple(lm.level0 + lm.offsets(d, w)[0] for w in ("mid", "low", "high"))

    def band_max_at(self, distance_km: float) -> tuple[float, float, float]:
        """(mid, low, high) of the band maximum level [dB] at one distance [km]."""
        mid, lo, hi = self.levels_at(distance_km)
        b = self._band_idx
        return float(mid[b].max()), float(lo[b].max()), float(hi[b].max())

    def to_dict(self) -> dict[str, Any]:
        c = self.calibration
        return {
            "mode": self.mode,
            "thresholds": [t.to_dict() for t in self.thresholds],
            "recommended_reprofiling_km": self.recommended_reprofiling_km,
            "recommended_reprofiling_distance_km": self.recommended_reprofiling_distance_km,
            "recommended_reprofiling_date": self.recommended_reprofiling_date,
            "recommended_reprofiling_band_km": list(self.recommended_reprofiling_band_km),
            "recommended_reprofiling_risk": self.risk,
            "recommended_reprofiling_central_km": self.recommended_reprofiling_central_km,
            "recommended_reprofiling_central_distance_km": (
                self.recommended_reprofiling_central_distance_km
            ),
            "recommended_reprofiling_central_date": self.recommended_reprofiling_central_date,
            "recommended_reprofiling_band_distance_km": list(
                self.recommended_reprofiling_band_distance_km
            ),
            "recommended_reprofiling_text": self.recommended_reprofiling_text,
            "no_alarm_within_km": self.no_alarm_within_km,
            "band_verified_km": self.band_verified_km,
            "band_quantiles": [self.risk, 1.0 - self.risk],
            "shapes": self.shapes,
            "limiting_threshold": self.limiting_threshold,
            "dominant_order": self.dominant_order,
            "calibration": {
                "multiplier": c.multiplier,
                "low": c.low,
                "high": c.high,
                "n_profiles": c.n_profiles,
                "source": c.source,
                "band": list(c.band),
                "noise_um": c.noise_um,
                "noise_db": c.noise_db,
                "shrinkage": c.shrinkage,
                "own": c.own.to_dict() if c.own else None,
                "prior": c.prior.to_dict() if c.prior else None,
            },
            "growth_db_per_1000km": [round(float(v), 6) for v in self.growth_db_per_1000km],
            "start_mileage_km": self.start_mileage_km,
            "start_date": self.start_date,
            "km_per_day": self.km_per_day,
            "horizon_km": self.horizon_km,
            "radius_m": self.radius_m,
            "limits": self.limits.to_dict(),
            "axlebox_model": self.axlebox.to_dict() if self.axlebox else None,
            "oor_definition": self.oor_definition,
            "notes": list(self.notes),
            # a negative m turned the model's sign: said, never silently (issue 14, item 7)
            "model_disagrees": bool(c.multiplier < 0),
            "trajectory": self.trajectory.to_dict(),
        }
