"""Backtest of a trainset's forecasts on its own stored histories (the planner's "can I trust
these dates?"): every re-profiling period of every wheel of the trainset is one history, the
later profiles of each are hidden, and the distance to the order-level alarm of the product
and of the naive baselines is scored against them (``wheelpoly_core.prognosis.skill``;
docs/decisions/prognosis_backtest.md).

Mapping of rows to histories (nothing else happens here: the science is the core's):

- a wheel's active profiles are cut at its re-profilings (a profile at or after a
  re-profiling's mileage belongs to it); the profiles before the first recorded re-profiling
  form a period of their own, their mileage counted from the first of them;
- within a period, the mileage since the period's start; of profiles at equal mileages the
  later measured one (as the forecasts do);
- the profiles' stored analyses give the band levels; the profile a forecast starts from (the
  last shown one) is analysed again from its samples, as the forecasts do;
- the history's key is ``WHEEL@MILEAGE`` (the period's re-profiling mileage [km], ``start``
  for the period before the first one).

The growth source is the service's (the screening model at ``WHEELPOLY_FORECAST_SPEED_KMH``),
the risk level its ``WHEELPOLY_FORECAST_RISK``, the limits its order-level alarm and band;
EN 15313 and the axle-box thresholds do not enter (the backtest scores the order-level alarm
only).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.core.config import Settings
from app.db import repositories as repo
from app.db.models import Profile, Wheel

__all__ = ["backtest_trainset", "period_histories", "service_growth"]

#: Most histories one request backtests (a trainset has 64 wheels; a few periods each).
MAX_HISTORIES = 1000


def _periods(session: Session, wheel: Wheel) -> list[tuple[str, float | None, list[Profile]]]:
    """(label, re-profiling mileage or None, profiles by mileage) of each period of *wheel*."""
    cuts = [r.mileage_km for r in repo.list_reprofilings(session, wheel.id)]
    profiles = repo.list_profiles(session, wheel.id)
    bounds: list[float | None] = [None, *cuts]
    out = []
    for i, start in enumerate(bounds):
        end = bounds[i + 1] if i + 1 < len(bounds) else None
        ps = [p for p in profiles if (start is None or p.mileage_km >= start)
              and (end is None or p.mileage_km < end)]  # fmt: skip
        if ps:
            out.append(("start" if start is None else f"{start:.0f}", start, ps))
    return out


def service_growth(s: Settings):
    """(operating profile, growth source ``(orders, radius_m) -> rates``, the notes it
    collects): the service's screening growth, as the forecasts use it."""
    from app.services.forecasts import growth_rates, upload_config

    config = upload_config(s)
    notes: set[str] = set()

    def growth(orders, radius_m):
        g, note = growth_rates(config, radius_m)
        if note:
            notes.add(note)
        return g[np.asarray(orders, dtype=int) - 1]

    return config, growth, notes


def period_histories(session: Session, wheels, band, split: dict[str, Any], store=None, *,
                     until_db: float | None = None):  # fmt: skip
    """(histories, skipped) of every re-profiling period of *wheels* (module docstring);
    *split* as for ``skill.n_shown``; *store* the sample store (``repo.profile_samples``).
    *until_db*: only the periods whose band maximum reaches it, each cut after its first
    profile at or over it (the distance to that level is what is scored; the periods that
    never reach it are left out silently)."""
    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.errors import WheelpolyError
    from wheelpoly_core.prognosis import skill
    from wheelpoly_core.prognosis.history import WheelHistory, band_levels

    histories, skipped = [], []
    for wheel in wheels:
        for label, start, ps in _periods(session, wheel):
            key = f"{wheel.key}@{label}"
            origin = start if start is not None else ps[0].mileage_km
            by_mileage: dict[float, Profile] = {}
            for p in ps:  # ordered by mileage, then time: the later of equal mileages wins
                by_mileage[round(float(p.mileage_km - origin), 6)] = p
            items = sorted(by_mileage.items())
            rows = [p for _, p in items]
            try:
                h = WheelHistory(key, tuple(d for d, _ in items),
                                 tuple(p.analysis for p in rows), float(rows[-1].radius_m),
                                 tuple(p.measured_at for p in rows))  # fmt: skip
                bmax = band_levels(h, band).max(axis=1)
                if until_db is not None:
                    over = np.flatnonzero(bmax >= until_db)
                    if over.size == 0 or over[0] == 0:
                        continue
                    h, rows = h.head(int(over[0]) + 1), rows[: int(over[0]) + 1]
                k = skill.n_shown(h, **split)
                if 2 <= k:
                    start_p = rows[k - 1]
                    samples = repo.profile_samples(start_p, store)
                    a = analyze_profile(samples, radius_m=start_p.radius_m)
                    an = list(h.analyses)
                    an[k - 1] = a
                    h = dataclasses.replace(h, analyses=tuple(an),
                                            radius_m=float(start_p.radius_m))  # fmt: skip
            except (WheelpolyError, ValueError, KeyError, TypeError) as exc:
                msg = getattr(exc, "message", None) or str(exc)
                skipped.append((key, f"cannot be read as a history: {msg}"))
                continue
            histories.append(h)
            if len(histories) > MAX_HISTORIES:
                from app.core.errors import Problem, field_error

                raise Problem(422, f"more than {MAX_HISTORIES} histories in one backtest",
                              errors=[field_error("trainset", "too many histories")])  # fmt: skip
    return histories, skipped


def backtest_trainset(
    session: Session,
    s: Settings,
    trainset: str,
    *,
    hide_last: int | None = None,
    keep_first: int | None = None,
    hide_after_km: float | None = None,
    horizon_km: float = 200_000.0,
    wheels: bool = False,
) -> dict[str, Any]:
    """The backtest of *trainset* as the API's JSON (module docstring).

    Raises
    ------
    Problem
        404 for an unknown trainset; 422 when no history can be backtested or for a split
        given twice.
    """
    from app.core.errors import Problem, field_error
    from app.services.forecasts import limits_of, store_for
    from app.services.shape_choice import candidate_shapes
    from wheelpoly_core.errors import InsufficientData
    from wheelpoly_core.prognosis import skill
    from wheelpoly_core.prognosis.model_choice import shape_set

    if repo.get_trainset(session, trainset) is None:
        raise Problem(404, f"no trainset {trainset!r}",
                      errors=[field_error("trainset", "unknown trainset")])  # fmt: skip
    given = {k: v for k, v in (("hide_last", hide_last), ("keep_first", keep_first),
                               ("hide_after_km", hide_after_km)) if v is not None}  # fmt: skip
    if len(given) > 1:
        raise Problem(422, "give at most one of hide_last, keep_first, hide_after_km",
                      errors=[field_error(k, "one split only") for k in given])  # fmt: skip
    split = given or {"hide_last": 1}
    limits = dataclasses.replace(limits_of(s), en15313_speed_kmh=None)
    histories, unread = period_histories(
        session, repo.wheels_of_trainset(session, trainset), limits.band, split, store_for(s)
    )
    config, growth, notes = service_growth(s)
    shapes = candidate_shapes(session, s)
    try:
        result = skill.backtest_histories(histories, growth, limits=limits, horizon_km=horizon_km,
                                          risk=s.forecast_risk, shapes=shapes, **split)  # fmt: skip
    except InsufficientData as exc:
        reasons = "; ".join(f"{k}: {r}" for k, r in unread[:3])
        raise Problem(
            422,
            f"trainset {trainset!r}: nothing to backtest ({exc.message}"
            + (f"; {reasons}" if reasons else "") + ")",
            errors=[field_error("trainset", "no history with a shown and a hidden part")],
        ) from None  # fmt: skip
    doc = result.to_dict(wheels=wheels)
    doc["skipped"] = [{"key": k, "reason": r} for k, r in unread] + doc["skipped"]
    doc["shapes"] = list(shape_set(shapes))  # the product's candidates, as it forecasts
    doc.update(trainset=trainset, growth=config.to_dict(), notes=sorted(notes))
    return doc
