"""Forecast of one wheel: predicted order spectrum versus distance and the threshold crossings.

Model (docs/decisions/forecast.md; calibration in :mod:`wheelpoly_core.prognosis.calibration`)
-----------------------------------------------------------------------------------------
From the latest profile since re-profiling (distance d = 0), every order n = 1 … n_max of the
radius deviation keeps its phase and grows or decays exponentially at the calibrated rate
m·g_n [dB per 1 000 km] (g_n from the growth source: the linearised screening model, or the
rates the time-domain wear loop produced for this wheel, ``mode``; with a per-order model
error, τ_o > 0, the band orders at their BLUP rates r_j, :mod:`.order_error`):

.. math:: L_n(d) = L_n(0) + m\\,g_n\\,d, \\qquad
          X_n(d) = X_n(0)\\cdot 10^{\\,m g_n d/20}

The **predicted profile** is the inverse DFT of the latest profile's spectrum with each order's
complex amplitude scaled so (orders above n_max unchanged), and its out-of-round value is the
one the profile analytics check against EN 15313 (``analysis.OOR_DEFINITION``: peak-to-peak
radius deviation, order 1 included; the largest over the lateral tracks).

Band (quantiles ``calibration.band``, default 5–95 %)
-----------------------------------------------------
Two independent errors, combined in quadrature per order at distance d:

- the multiplier: m_high − m and m − m_low from the calibration, times |g_n|·d;
- the measurement: σ_n² = σ_r² + (8.686·σ_a/a_n)² (capped at 10 dB), σ_a and σ_r the amplitude
  noise and repeatability of the wheel's history (``calibration.noise_um``, ``noise_db``),
  a_n the order's amplitude; twice, once for the starting profile and once for the future
  measurement the forecast is compared with (the band is a *prediction* band for what the
  next profile will show, so the backtest can check its coverage).

.. math:: L_n^{\\pm}(d) = L_n(d) \\pm \\sqrt{((m^{\\pm}-m)\\,g_n d)^2 + 2(z\\,\\sigma_n)^2}

The upper curve of every order at once gives the early end of a crossing's band, the lower
curve the late end (for the profile: all orders at their upper (lower) level together, which is
conservative for the out-of-round value).  For normal errors this is the exact quantile of each
order's level.

Thresholds
----------
``order_level_watch`` / ``order_level_alarm``: the highest level among the band orders
(``Limits.band``, as the service's health) reaches the operator limit [dB re 1 µm];
``en15313_oor``: the predicted out-of-round value reaches the EN 15313 limit for the wheel
diameter and the maximum operating speed [mm]; ``axlebox_rms_watch`` / ``axlebox_rms_alarm``,
only with a fitted correlation (:class:`AxleboxModel`): the peak RMS predicted from the band
maximum level, y = intercept + slope·L_max, reaches the limit [g].  Each crossing is the first
distance at which the value reaches the limit (0 when it already does), found on a grid and
refined to 1 m by a safeguarded regula falsi; null beyond ``horizon_km``.

Recommendation (:mod:`wheelpoly_core.prognosis.recommendation`)
--------------------------------------------------------------
Every band of a forecast is the (r, 1 − r) band at the risk level r (``risk``; default the
calibration's 5 %, the service and CLI default 10 %).  The recommended re-profiling is the
band's early end for the first *alarm* (order level alarm, EN 15313, axle-box alarm): the
earliest crossing of the upper curves, reached earlier with probability r; the central
estimate (``recommended_reprofiling_central_km``) and the late end are the first alarm of the
central and the lower curves, so early ≤ central ≤ late always, and the recommendation is null
only when no alarm is reached within the horizon even at risk r.
"""

from __future__ import annotations

import math
from datetime import date, datetime, timedelta
from typing import Any

import numpy as np

from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.prognosis.calibration import (
    DB_PER_NEPER_AMPLITUDE,
    Calibration,
    default_calibration,
    quantile_z,
)
from wheelpoly_core.prognosis.growth import growth_for
from wheelpoly_core.prognosis.limits import (
    AxleboxModel,
    Limits,
    Threshold,
    first_crossings,
)
from wheelpoly_core.prognosis.order_error import forecast_rates, order_error_note
from wheelpoly_core.prognosis.recommendation import (
    check_risk,
    first_alarm,
    multiplier_band,
    no_alarm_reach,
    open_late_end,
    ordered_crossings,
    recommendation_text,
)
from wheelpoly_core.prognosis.result import Forecast
from wheelpoly_core.prognosis.trajectory import (
    MAX_LEVEL_DB,
    SCENARIOS,
    LevelModel,
    StartProfile,
    Trajectory,
    oor_basis,
    oor_function,
    oor_of_offsets,
    start_profile,
)

__all__ = [
    "MAX_START_NOISE_DB",
    "MODEL_DISAGREES_TEXT",
    "Forecast",
    "forecast_fleet",
    "forecast_history",
    "forecast_profile",
]

#: Cap of the starting-level noise of an order [dB] (an order at the noise floor).
MAX_START_NOISE_DB = 10.0


#: What a forecast says when its calibrated multiplier is negative (``model_disagrees``).
MODEL_DISAGREES_TEXT = (
    "the model disagrees with this wheel's history: the growth model predicts that its "
    "polygon wears away, the measurements show it growing (calibrated multiplier < 0); the "
    "forecast follows the history, not the model"
)


def _as_date(value) -> date | None:
    if value is None:
        return None
    if isinstance(value, datetime):
        return value.date()
    if isinstance(value, date):
        return value
    return datetime.fromisoformat(str(value)).date()


def forecast_profile(
    start: StartProfile,
    growth,
    *,
    calibration: Calibration | None = None,
    limits: Limits | None = None,
    axlebox: AxleboxModel | None = None,
    speed_kmh: float | None = None,
    radius_m: float | None = None,
    start_mileage_km: float = 0.0,
    start_date=None,
    km_per_day: float | None = None,
    horizon_km: float = 200_000.0,
    n_points: int = 101,
    mode: str = "screening",
    en15313_table=None,
    risk: float | None = None,
    shapes=None,
) -> Forecast:
    """Forecast one wheel from its latest profile (module docstring).

    Parameters
    ----------
    start : StartProfile
        From :func:`start_profile` of the latest profile since re-profiling.
    growth : ndarray or GrowthSource
        Growth rate at multiplier 1 [dB per 1 000 km] of orders 1 … n_max (an array indexed by
        order − 1), or a callable ``(orders, radius_m) -> rates`` (e.g. the screening model at
        the wheel's speed distribution).
    calibration : Calibration, optional
        The wheel's calibrated multiplier (default: :func:`calibrate.default_calibration`).
    limits : Limits, optional
        Operator limits and band.
    axlebox : AxleboxModel, optional
        Correlation of peak RMS with the band maximum level; without it no axle-box
        thresholds are reported.
    speed_kmh : float, optional
        Maximum operating speed [km/h] for the EN 15313 row (``limits.en15313_speed_kmh``
        wins); without either, the EN 15313 threshold is not reported.
    radius_m : float, optional
        Wheel radius [m] (default: the profile's mean radius); diameter 2R for EN 15313.
    start_mileage_km : float
        Mileage of the latest profile since the re-profiling [km].
    start_date : date, datetime or ISO string, optional
        When the latest profile was measured; with ``km_per_day`` the crossings get dates.
    km_per_day : float, optional
        Mean daily distance of the wheel [km/day].
    horizon_km : float
        Distance forecast [km] (crossings beyond it are null).
    n_points : int
        Points of the trajectory grid (also the crossing search grid).
    mode : str
        Recorded in the result (``screening`` or ``full``: where the growth came from).
    en15313_table : BandTable, optional
        A maintenance-plan table for EN 15313 (default: the shipped one).
    risk : float, optional
        Risk level r of the recommendation, 0 < r < 0.5: every band of the forecast is the
        (r, 1 − r) quantile band and the recommended re-profiling is its early end, the
        mileage at which the alarm is reached with probability r (module docstring,
        "Recommendation"). Default: the calibration's lower band quantile (5 %).
    shapes : ShapePlan, optional
        Growth shapes and their weights (:func:`~wheelpoly_core.prognosis.model_choice.
        plan_shapes`; :func:`forecast_history` makes one): the band orders follow the
        weighted shapes, and the band is the conformal band of the held-out errors when
        there are enough (:mod:`~wheelpoly_core.prognosis.conformal`). Without it the physics
        shape alone with the model band (the forecast before issue 15).
    """
    from wheelpoly_core.analysis import OOR_DEFINITION
    from wheelpoly_core.standards import en15313

    limits = limits or Limits()
    calibration = calibration or default_calibration()
    if not (math.isfinite(horizon_km) and 0 < horizon_km <= 2e6):
        raise InvalidParameter(f"{horizon_km!r} km must be in (0, 2 000 000]", field="horizon_km")
    if km_per_day is not None and not (math.isfinite(km_per_day) and 0 < km_per_day <= 5000):
        raise InvalidParameter(f"{km_per_day!r} must be in (0, 5000] km/day", field="km_per_day")
    if not 2 <= int(n_points) <= 10_000:
        raise InvalidParameter("must be 2 … 10 000", field="n_points")
    lo_b, hi_b = (int(v) for v in limits.band)
    n_max = int(start.order[-1])
    if not 1 <= lo_b <= hi_b <= n_max:
        raise InvalidParameter(f"band {limits.band} outside orders 1…{n_max}", field="band")
    radius = float(radius_m if radius_m is not None else start.radius_m)
    g = growth_for(growth, start.order, radius)
    risk = check_risk(calibration.band[0] if risk is None else risk)
    z = quantile_z(1.0 - risk)
    m = calibration.multiplier
    m_low, m_high = multiplier_band(calibration, risk)
    a = np.maximum(start.amplitude_um, 1e-9)
    sigma = np.minimum(
        np.hypot(calibration.noise_db, DB_PER_NEPER_AMPLITUDE * calibration.noise_um / a),
        MAX_START_NOISE_DB,
    )
    level0 = np.where(np.isfinite(start.level_db), start.level_db, -200.0)
    band_idx = np.arange(lo_b - 1, hi_b)
    rate, up, down = forecast_rates(calibration, g, band_idx, (m_low, m, m_high), z)
    lm = LevelModel(
        level0=level0,
        rate=rate,
        up=up,
        down=down,
        noise=z * math.sqrt(2.0) * sigma,
    )
    grid = np.linspace(0.0, float(horizon_km), int(n_points))
    shapes_doc = None
    if shapes is not None:
        lm, shapes_doc = _mixture(lm, band_idx, shapes, risk)

    lm_grid = _GridOffsets(lm, grid)  # each scenario's offsets on the grid computed once

    def band_max(which):
        return lambda d: (lm.level0[band_idx] + lm_grid.offsets(d, which)[:, band_idx]).max(axis=1)

    basis: list = []  # one OorBasis for the three scenarios, made on first use
    oor_funs: dict = {}  # one function per scenario: its grid values, kept, serve the
    # crossing search and the trajectory (they were computed twice, the largest products)

    def oor(which):
        if not basis:
            basis.append(oor_basis(start))
        if which not in oor_funs:
            f = oor_function(start, lm_grid, which, grid, basis[0])

            def on_grid(d, f=f, which=which):  # oor_function's values; the grid's kept
                return lm_grid.grid_oor(basis[0], which) if d is grid else f(d)

            oor_funs[which] = on_grid
        return oor_funs[which]

    start_day = _as_date(start_date)

    def when(dist):
        if dist is None or start_day is None or km_per_day is None:
            return None
        return (start_day + timedelta(days=dist / km_per_day)).isoformat()

    def mileage(dist):
        return None if dist is None else float(start_mileage_km + dist)

    sc = ("mid", "low", "high")
    funs = {"level": {w: band_max(w) for w in sc}}
    # every threshold's three searches (mid, the early end on the high curves, the late end
    # on the low ones) run together (first_crossings): each round's probes of all of them
    # are evaluated in one pass (the level model once per scenario, one matrix product for
    # the OOR probes), the same values as each search's own calls (one per probe before)
    specs: list = []  # per threshold: (name, limit, unit, kind, note) or a Threshold

    def crossing(name, limit, unit, kind, note=None):
        if limit is None:
            specs.append(Threshold(name, None, unit, None, None, None, (None, None),
                                   (None, None), note or "no permitted value"))  # fmt: skip
        else:
            specs.append((name, limit, unit, kind, note))

    crossing("order_level_watch", limits.order_level_watch_db, "dB re 1 um", "level")
    crossing("order_level_alarm", limits.order_level_alarm_db, "dB re 1 um", "level")
    notes = [] if shapes_doc is None else list(shapes_doc.pop("notes"))
    speed = limits.en15313_speed_kmh if limits.en15313_speed_kmh is not None else speed_kmh
    if m < 0:
        notes.append(MODEL_DISAGREES_TEXT)
    notes.extend(order_error_note(calibration, lo_b))
    if speed is not None:
        lim = en15313.oor_limit(speed_kmh=speed, diameter_m=2 * radius, table=en15313_table)
        funs["oor"] = {w: oor(w) for w in sc}
        crossing("en15313_oor", lim, "mm", "oor")
    else:
        notes.append("EN 15313 out-of-round not checked: no operating speed given")
    axle_levels: dict[str, float] = {}
    if axlebox is not None:
        for name, lim_g in (
            ("axlebox_rms_watch", limits.axlebox_rms_watch_g),
            ("axlebox_rms_alarm", limits.axlebox_rms_alarm_g),
        ):
            lv = axlebox.level_for(lim_g)
            if lv is None:
                specs.append(
                    Threshold(name, float(lim_g), "g", None, None, None, (None, None),
                              (None, None), "correlation slope ≤ 0: no crossing predicted")
                )  # fmt: skip
            else:
                axle_levels[name] = float(lim_g)
                crossing(name, lv, "g", "level")
    else:
        notes.append("axle-box thresholds not forecast: no fitted correlation given")
    searches, keys = [], []
    for spec in specs:
        if not isinstance(spec, Threshold):
            _, limit, _, kind, _ = spec
            for w in ("mid", "high", "low"):
                searches.append((funs[kind][w], limit))
                keys.append((kind, w))

    level0_band = lm.level0[band_idx]

    def evaluate(reqs):
        """The values of the searches' points: the grid's from each function (kept), the
        probes of every search in one pass."""
        out: list = [None] * len(reqs)
        probes = []
        for k, (i, d) in enumerate(reqs):
            if d is grid:
                out[k] = searches[i][0](grid)
            else:
                probes.append(k)
        if not probes:
            return out
        ds = [reqs[k][1] for k in probes]
        d_all = np.concatenate(ds) if len(ds) > 1 else ds[0]
        needed = {keys[reqs[k][0]] for k in probes}
        off = lm_grid.offsets_all(d_all, [w for w in sc if any(x[1] == w for x in needed)])
        # the band maximum of every probe of a scenario at once (row by row the same)
        bmax = {w: (level0_band + off[w][:, band_idx]).max(axis=1)
                for w in sc if ("level", w) in needed}  # fmt: skip
        oor_rows = []
        at = 0
        for k, d in zip(probes, ds, strict=True):
            kind, w = keys[reqs[k][0]]
            rows = slice(at, at + d.size)
            at += d.size
            if kind == "level":
                out[k] = bmax[w][rows]
            else:
                oor_rows.append((k, off[w][rows]))
        if oor_rows:
            stacked = np.concatenate([o for _, o in oor_rows])
            if not basis:
                basis.append(oor_basis(start))
            vals = oor_of_offsets(basis[0], lm_grid.level0, stacked)
            at = 0
            for k, o in oor_rows:
                out[k] = vals[at : at + o.shape[0]]
                at += o.shape[0]
        return out

    found = iter(first_crossings(searches, grid, evaluate))
    thresholds = []
    for spec in specs:
        if isinstance(spec, Threshold):
            thresholds.append(spec)
            continue
        name, limit, unit, _, note = spec
        mid, early, late = next(found), next(found), next(found)
        early, mid, late = ordered_crossings(early, mid, late)
        if late is None and early is not None:
            note = "; ".join(filter(None, [note, open_late_end(horizon_km)]))
        if name in axle_levels:
            note = f"band maximum level {limit:.2f} dB by the axle-box correlation"
            limit = axle_levels[name]
        thresholds.append(
            Threshold(name, float(limit), unit, mid, mileage(mid), when(mid), (early, late),
                      (mileage(early), mileage(late)), note)
        )  # fmt: skip
    alarm = first_alarm(thresholds)
    conf_doc = (shapes_doc or {}).get("band", {}).get("conformal") or {}
    verified = conf_doc.get("verified_km")
    d_dom = (
        alarm.central
        if alarm.central is not None
        else (alarm.early if alarm.early is not None else float(horizon_km))
    )
    mid_dom = lm.level0[band_idx] + lm.offsets(np.array([d_dom]), "mid")[0, band_idx]
    dominant = int(start.order[band_idx][int(np.argmax(mid_dom))])
    traj_levels = {w: np.minimum(lm.level0 + lm_grid.offsets(grid, w), MAX_LEVEL_DB) for w in sc}
    traj = Trajectory(
        distance_km=grid,
        mileage_km=grid + start_mileage_km,
        orders=start.order[band_idx].copy(),
        level_db=traj_levels["mid"][:, band_idx],
        level_low_db=traj_levels["low"][:, band_idx],
        level_high_db=traj_levels["high"][:, band_idx],
        band_max_db=traj_levels["mid"][:, band_idx].max(axis=1),
        band_max_low_db=traj_levels["low"][:, band_idx].max(axis=1),
        band_max_high_db=traj_levels["high"][:, band_idx].max(axis=1),
        oor_mm=oor("mid")(grid),
        oor_low_mm=oor("low")(grid),
        oor_high_mm=oor("high")(grid),
    )
    return Forecast(
        mode=mode,
        thresholds=tuple(thresholds),
        recommended_reprofiling_km=mileage(alarm.early),
        recommended_reprofiling_distance_km=alarm.early,
        recommended_reprofiling_date=when(alarm.early),
        recommended_reprofiling_band_km=(mileage(alarm.early), mileage(alarm.late)),
        limiting_threshold=alarm.limiting,
        dominant_order=dominant,
        calibration=calibration,
        trajectory=traj,
        growth_db_per_1000km=rate,
        start_mileage_km=float(start_mileage_km),
        start_date=start_day.isoformat() if start_day else None,
        km_per_day=None if km_per_day is None else float(km_per_day),
        horizon_km=float(horizon_km),
        radius_m=radius,
        limits=limits,
        axlebox=axlebox,
        oor_definition=OOR_DEFINITION + " of the predicted profile",
        notes=tuple(notes),
        risk=risk,
        shapes=shapes_doc,
        recommended_reprofiling_central_km=mileage(alarm.central),
        recommended_reprofiling_central_distance_km=alarm.central,
        recommended_reprofiling_central_date=when(alarm.central),
        recommended_reprofiling_band_distance_km=(alarm.early, alarm.late),
        recommended_reprofiling_text=recommendation_text(
            alarm, risk, float(horizon_km), float(start_mileage_km), verified
        ),
        no_alarm_within_km=no_alarm_reach(alarm, float(horizon_km), verified),
        band_verified_km=verified,
        _levels=lm,
        _band_idx=band_idx,
    )


class _GridOffsets:
    """A level model whose offsets at the forecast's grid (the array itself) are computed
    once, every scenario together, and shared by every caller (the crossing searches of each
    limit, the OOR and the trajectory read them; none writes into them); other distances as
    asked. :meth:`grid_oor`: the predicted OOR at the grid, every scenario in one call."""

    def __init__(self, lm, grid: np.ndarray):
        self.lm, self.grid, self.level0 = lm, grid, lm.level0
        self._kept: dict[str, np.ndarray] = {}
        self._oor: dict[str, np.ndarray] = {}

    def grid_oor(self, ob, which: str) -> np.ndarray:
        """``oor_of_offsets(ob, level0, offsets(grid, which))``, the rows of the three
        scenarios asked together on the first call (row by row the same values)."""
        if not self._oor:
            rows = np.concatenate([self.offsets(self.grid, w) for w in SCENARIOS])
            vals = oor_of_offsets(ob, self.level0, rows)
            self._oor.update(zip(SCENARIOS, np.split(vals, len(SCENARIOS)), strict=True))
        return self._oor[which]

    def offsets_all(self, d_km, whiches) -> dict[str, np.ndarray]:
        """The level model's offsets of several scenarios at distances off the grid."""
        f = getattr(self.lm, "offsets_all", None)
        if f is None:
            return {w: self.lm.offsets(d_km, w) for w in whiches}
        return f(d_km, whiches)

    def offsets(self, d_km, which: str) -> np.ndarray:
        if d_km is not self.grid:
            return self.lm.offsets(d_km, which)
        if not self._kept:  # every scenario at once (the mixture and central curve once)
            self._kept = self.offsets_all(self.grid, SCENARIOS)
            for v in self._kept.values():
                v.flags.writeable = False  # shared: a caller writing into it fails loudly
        return self._kept[which]


def _mixture(lm: LevelModel, band_idx: np.ndarray, plan, risk: float):
    """The :class:`MixtureLevelModel` of a shape plan and the ``shapes`` document."""
    from wheelpoly_core.prognosis.trajectory import MixtureLevelModel

    w = plan.weights.weights
    rate = lm.rate[band_idx]

    def physics(u, rate=rate):
        return np.multiply.outer(np.asarray(u, dtype=float) / 1e3, rate)

    names = [s for s, v in w.items() if v > 0 and (s == "physics" or s in plan.deltas)]
    comps = tuple((float(w[s]), physics if s == "physics" else plan.deltas[s]) for s in names)
    if not comps:
        names, comps = ["physics"], ((1.0, physics),)
    batch = None
    fitted = [s for s in names if s != "physics"]
    at = getattr(plan.deltas, "at", None)
    stacked = getattr(plan.deltas, "stacked", None)
    if fitted and stacked is not None:  # every component at a probe in one (S, P, J) array

        def batch(u):
            return stacked(u, names, physics)

    elif fitted and at is not None:  # every component at a probe in one pass, the same values

        def batch(u):
            vs = iter(at(u, fitted))
            return [physics(u) if s == "physics" else next(vs) for s in names]

    conf = plan.conformal(risk)
    doc = plan.to_dict()
    cov = 1.0 - 2.0 * risk
    doc["band"] = {
        "source": "conformal" if conf is not None else "model",
        "nominal_coverage": cov,
        "conformal": None if conf is None else conf.to_dict(),
    }
    notes = []
    if conf is None:
        notes.append(
            f"band: the model's own (multiplier, spread of the shapes, measurement noise), "
            f"not calibrated: too few held-out errors for a conformal {100 * cov:g} % band"
        )
    else:
        notes.append(
            f"band: conformal {100 * cov:g} % band of {sum(conf.n_scores)} held-out errors "
            f"({conf.source})"
        )
    shown = ", ".join(f"{s} {v:.2f}" for s, v in sorted(w.items(), key=lambda kv: -kv[1]) if v)
    notes.append(f"growth shapes ({plan.weights.source}): {shown}")
    doc["notes"] = notes
    mix = MixtureLevelModel(lm, band_idx, comps, float(w.get("physics", 0.0)), conf, batch)
    return mix, doc


def forecast_history(
    history,
    growth,
    *,
    calibration: Calibration | None = None,
    shapes=True,
    fleet_records=None,
    own_records=None,
    **kwargs,
) -> Forecast:
    """Forecast a :class:`~wheelpoly_core.prognosis.history.WheelHistory` from its latest profile
    (its mileage, date and the wheel radius); other keywords as :func:`forecast_profile`.

    With *shapes* (default) the growth shapes of :mod:`~wheelpoly_core.prognosis.model_choice`
    are weighted by the wheel's held-out errors (*own_records*, computed from the history
    unless given) pooled with *fleet_records* (the other wheels' ``SkillRecords``, optional),
    and the band is their conformal band where there are enough; ``shapes=False`` is the
    physics shape with the model band; a list of shape names (or a comma-separated string,
    :func:`~wheelpoly_core.prognosis.model_choice.shape_set`) restricts the candidates."""
    from wheelpoly_core.prognosis.history import band_amplitudes
    from wheelpoly_core.prognosis.model_choice import plan_shapes, shape_set

    if history.n_profiles == 0:
        raise InvalidParameter(f"wheel {history.key}: no profile to start from", field="profiles")
    when = history.measured_at[-1] if history.measured_at else None
    kwargs.setdefault("radius_m", history.radius_m)
    calibration = calibration or default_calibration()
    candidates = shape_set(shapes)
    if shapes is not False:
        band = (kwargs.get("limits") or Limits()).band
        orders = np.arange(int(band[0]), int(band[1]) + 1)
        g = growth_for(growth, orders, float(kwargs["radius_m"]))
        kwargs["shapes"] = plan_shapes(
            history.mileage_km, band_amplitudes(history, band), g, calibration.multiplier,
            prior=calibration.prior, own=own_records, fleet=fleet_records,
            candidates=candidates, physics_rate=calibration.order_rates(g)[0],
            order_error=calibration.own is not None and calibration.own.order_slope is not None,
        )  # fmt: skip
    return forecast_profile(
        start_profile(history.analyses[-1]),
        growth,
        calibration=calibration,
        start_mileage_km=float(history.mileage_km[-1]),
        start_date=when,
        **kwargs,
    )


def forecast_fleet(
    histories,
    growth,
    *,
    limits: Limits | None = None,
    axlebox=None,
    quantiles: tuple[float, float] | None = None,
    shapes=True,
    **kwargs,
) -> tuple[dict[str, Forecast], Any]:
    """Calibrate a fleet (:func:`~wheelpoly_core.prognosis.calibration.calibrate_fleet`: own fits,
    fleet prior, pooling) and forecast every wheel from its latest profile.

    Parameters
    ----------
    histories : sequence of WheelHistory
        All wheels of one trainset type (wheels without a profile are skipped).
    growth : ndarray or GrowthSource
        As for :func:`forecast_profile` (a callable is evaluated at each wheel's radius).
    limits : Limits, optional
    axlebox : AxleboxModel or mapping key → AxleboxModel, optional
        One correlation for the fleet, or one per wheel.
    quantiles : (float, float), optional
        Band (default 5–95 %).
    shapes : bool or sequence of str or str
        As for :func:`forecast_history`: the growth shapes (default all), physics only
        (``False``), or the candidates named.
    kwargs :
        ``speed_kmh``, ``km_per_day``, ``horizon_km``, ``n_points``, ``mode``,
        ``en15313_table`` as for :func:`forecast_profile`.

    Returns
    -------
    (dict key → Forecast, FleetPrior or None)
    """
    from wheelpoly_core.prognosis.calibration import DEFAULT_BAND, calibrate_fleet
    from wheelpoly_core.prognosis.history import band_amplitudes
    from wheelpoly_core.prognosis.model_choice import SkillRecords, shape_set, skill_records

    limits = limits or Limits()
    hs = [h for h in histories if h.n_profiles > 0]
    cals, prior = calibrate_fleet(hs, growth, band=limits.band, quantiles=quantiles or DEFAULT_BAND)
    orders = np.arange(int(limits.band[0]), int(limits.band[1]) + 1)
    records = {}
    shape_set(shapes)  # an unknown name: refused before the fleet's work
    if shapes is not False:  # every wheel's held-out errors, pooled for the others
        for h in hs:
            g = growth_for(growth, orders, h.radius_m)
            records[h.key] = skill_records(
                h.mileage_km, band_amplitudes(h, limits.band), g, prior=prior
            )
    out = {}
    for h in hs:
        ab = axlebox.get(h.key) if isinstance(axlebox, dict) else axlebox
        fleet = SkillRecords.concat([r for k, r in records.items() if k != h.key])
        out[h.key] = forecast_history(
            h, growth, calibration=cals[h.key], limits=limits, axlebox=ab, shapes=shapes,
            own_records=records.get(h.key), fleet_records=fleet, **kwargs,
        )  # fmt: skip
    return out, prior
