"""The fleet's choice of growth shapes (planner role; issue 15): which shapes the forecasts
of uploads, jobs and backtests may weigh, chosen on the fleet's own backtest of the distance
to the order-level alarm (``wheelpoly_core.prognosis.shape_choice``).

``POST /fleet/shape-choice`` (:func:`run_choice`):

1. **Histories**: the re-profiling periods of the fleet's wheels with at least two active
   profiles (at most :data:`MAX_SCAN_WHEELS` wheels, evenly spread over them by id) that
   reach the alarm, each cut after its first profile at or over it
   (``backtest.period_histories(until_db=...)``); at most *max_histories* of them, evenly
   spread.  Periods that never reach the alarm cannot score a distance and are left out —
   so the choice is made on wheels that did cross (a shape that cries wolf on wheels that
   have not crossed yet is not penalised: stated in the response's ``notes``).
2. **Comparison**: ``skill.compare_shapes`` — the same split (default ``keep_first=3``, the
   long-range question where the shapes differ most) forecast once with every shape and once
   with each shape alone, at the service's growth source, risk level and alarm.
3. **Choice**: ``choose_shape_set`` (enough wheels scored, the coverage and lateness targets
   — coverage at the service's risk level r: 1 − 2r less 10 points —, then the lowest median
   |error|).  When a set is chosen and ``adopt`` (default), it is
   stored (``shape_choice``, append-only) and, with ``WHEELPOLY_FORECAST_SHAPES=auto`` (the
   default), applies to every forecast from then on: the upload-time refresh, jobs and the
   trainset backtest (:func:`candidate_shapes`).  Nothing is stored when no set had enough
   evidence.

Cost: seven backtests of the histories, ≈ 7 × 25 ms CPU per history (≈ 35 s for the default
200 histories on this project's 2-core reference machine), on request.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from typing import Any

from sqlalchemy.orm import Session

from app.core.config import Settings
from app.core.periodic import PeriodicTask
from app.db import repositories as repo
from app.db.models import ShapeChoice
from app.db.session import writing
from app.services.ingest.storage import json_ready

__all__ = [
    "DEFAULT_MAX_HISTORIES",
    "MAX_SCAN_WHEELS",
    "ShapeChooser",
    "candidate_shapes",
    "choice_doc",
    "current_choice",
    "run_choice",
]

log = logging.getLogger(__name__)

#: Most wheels whose periods one choice reads (evenly spread by id): bounds the request's
#: reads on a national fleet (a period is ~10 profiles' analyses).
MAX_SCAN_WHEELS = 4000
#: Histories compared by default (each is forecast seven times).
DEFAULT_MAX_HISTORIES = 200
_SELECTION_NOTE = (
    "scored on periods that reached the alarm; a set that forecasts crossings too early on "
    "wheels that have not crossed yet is not penalised by this choice"
)
#: The service setting's value that applies the stored choice.
AUTO = "auto"


def candidate_shapes(session: Session, s: Settings, *, latest: Any = repo.NOT_READ) -> str:
    """The shapes a forecast may weigh, as ``model_choice.shape_set`` reads them: the setting
    (``WHEELPOLY_FORECAST_SHAPES``), or with ``auto`` the latest stored choice (every shape
    while none is stored). (*latest*: the latest stored choice's ``shapes``, or None when
    none is stored, when the caller has read it in the same transaction:
    ``repo.trainset_forecast_rows``.)"""
    spec = (s.forecast_shapes or "").strip()
    if spec.lower() != AUTO:
        return spec
    if latest is repo.NOT_READ:
        row = repo.latest_shape_choice(session)
        latest = None if row is None else row.shapes
    if latest is None:
        return "all"
    return _known(latest)


@functools.lru_cache(maxsize=64)
def _known(shapes: str) -> str:
    """*shapes* when this version knows every shape it names, else ``all``."""
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.prognosis.model_choice import shape_set

    try:  # a choice stored by another version may name a shape this one does not know
        shape_set(shapes)
    except InvalidInput:
        log.warning("the stored shape choice names unknown shapes (%s): all shapes weighed",
                    shapes)  # fmt: skip
        return "all"
    return shapes


def choice_doc(row: ShapeChoice) -> dict[str, Any]:
    """A stored choice as the API's JSON."""
    return {
        "id": row.id,
        "shapes": row.shapes.split(","),
        "chosen": row.chosen,
        "meets_targets": row.meets_targets,
        "reason": row.reason,
        "n_histories": row.n_histories,
        "n_scored": row.n_scored,
        "created_at": row.created_at.isoformat(),
        "evidence": row.evidence,
    }


def current_choice(session: Session, s: Settings) -> dict[str, Any]:
    """``GET /fleet/shape-choice``: the setting, the shapes forecasts weigh now and why, the
    latest stored choice and the earlier ones (brief)."""
    from wheelpoly_core.prognosis.model_choice import shape_set

    rows = repo.list_shape_choices(session)
    spec = candidate_shapes(session, s)
    auto = (s.forecast_shapes or "").strip().lower() == AUTO
    source = ("stored choice" if rows else "default (no choice stored)") if auto else "setting"
    return {
        "setting": s.forecast_shapes,
        "effective_shapes": list(shape_set(spec)),
        "source": source,
        "latest": choice_doc(rows[0]) if rows else None,
        "earlier": [_brief(r) for r in rows[1:]],
    }


def _brief(r: ShapeChoice) -> dict[str, Any]:
    return {"id": r.id, "shapes": r.shapes.split(","), "created_at": r.created_at.isoformat(),
            "n_scored": r.n_scored}  # fmt: skip


def _spread(items: list, limit: int) -> list:
    from wheelpoly_core.prognosis.model_choice import thin_positions

    return [items[i] for i in thin_positions(len(items), limit)]


def run_choice(
    session: Session,
    s: Settings,
    *,
    split: dict[str, Any] | None = None,
    horizon_km: float = 200_000.0,
    max_histories: int = DEFAULT_MAX_HISTORIES,
    min_scored: int | None = None,
    adopt: bool = True,
    key_id: int | None = None,
) -> tuple[dict[str, Any], bool]:
    """Compare the shape sets on the fleet's histories and choose (module docstring).

    Returns
    -------
    (doc, stored)
        The API's JSON and whether a choice was stored.

    Raises
    ------
    Problem
        422 when no history reaches the alarm, or for a split given twice.
    """
    from app.core.errors import Problem, field_error
    from app.services.backtest import period_histories, service_growth
    from app.services.forecasts import limits_of, store_for
    from wheelpoly_core.errors import InsufficientData
    from wheelpoly_core.prognosis import shape_choice as sc
    from wheelpoly_core.prognosis import skill

    split = dict(split or {"keep_first": 3})
    if len(split) != 1:
        raise Problem(422, "give at most one of hide_last, keep_first, hide_after_km",
                      errors=[field_error(k, "one split only") for k in split])  # fmt: skip
    limits = dataclasses.replace(limits_of(s), en15313_speed_kmh=None)
    t = float(limits.order_level_alarm_db)
    wheels = repo.wheels_with_profiles(session, 2)
    n_wheels = len(wheels)
    wheels = _spread(wheels, MAX_SCAN_WHEELS)
    histories, unread = period_histories(session, wheels, limits.band, split, store_for(s),
                                         until_db=t)  # fmt: skip
    n_crossing = len(histories)
    histories = _spread(histories, int(max_histories))
    if not histories:
        raise Problem(
            422,
            f"no re-profiling period of the fleet's {n_wheels} wheel(s) with two or more "
            f"profiles reaches the {t:g} dB alarm: there is nothing to choose on",
            errors=[field_error("histories", "no history reaches the alarm")],
        )
    config, growth, notes = service_growth(s)
    try:
        rows = skill.compare_shapes(histories, growth, limits=limits, horizon_km=horizon_km,
                                    risk=s.forecast_risk, **split)  # fmt: skip
    except InsufficientData as exc:
        raise Problem(
            422, f"nothing to choose on: {exc.message}",
            errors=[field_error("histories", "no history with a shown and a hidden part")],
        ) from None  # fmt: skip
    kw = {"min_scored": int(s.shape_choice_min_scored if min_scored is None else min_scored),
          "min_coverage": sc.coverage_floor(s.forecast_risk)}  # fmt: skip
    choice = sc.choose_shape_set(rows, **kw)
    evidence = {
        "split": split,
        "horizon_km": float(horizon_km),
        "risk": s.forecast_risk,
        "threshold_db": t,
        "n_wheels": n_wheels,
        "n_wheels_read": len(wheels),
        "n_crossing_histories": n_crossing,
        "min_scored": kw["min_scored"],
        "automatic": key_id is None,
        "comparison": [dict(r) for r in choice.comparison],
        "growth": config.to_dict(),
    }
    doc: dict[str, Any] = {
        "choice": choice.to_dict(),
        "n_histories": len(histories),
        "skipped": [{"key": k, "reason": r} for k, r in unread],
        "notes": [*sorted(notes), _SELECTION_NOTE],
        **{k: v for k, v in evidence.items() if k != "comparison"},
    }
    stored = False
    if adopt and choice.chosen:
        session.rollback()  # end the long read transaction before the write
        with writing(session):
            row = repo.add_shape_choice(
                session, shapes=choice.spec, chosen=True, meets_targets=choice.meets_targets,
                reason=choice.reason, n_histories=len(histories), n_scored=choice.n_scored,
                evidence=json_ready(evidence), created_by_key_id=key_id,
            )  # fmt: skip
            session.commit()
        doc["stored"] = choice_doc(row)
        stored = True
    doc["adopted"] = stored
    doc["applies"] = stored and (s.forecast_shapes or "").strip().lower() == AUTO
    return doc, stored


class ShapeChooser(PeriodicTask):
    """Re-makes the fleet's shape choice in a daemon thread (module docstring) every
    ``shape_choice_interval_s``, when ``forecast_shapes`` is ``auto`` and the latest stored
    choice (by any process) is older than the interval: so the choice follows the fleet's
    history without a planner's request. The first check runs at most 15 min after the start;
    a run that finds nothing to choose on (422) or too few scored wheels stores nothing."""

    FIRST_S = 900.0
    name = "shape-chooser"
    failure = "automatic shape choice failed"

    def __init__(self, factory, settings: Settings):
        super().__init__(log)
        self.factory = factory
        self.settings = settings

    def interval_s(self) -> float:
        return self.settings.shape_choice_interval_s

    def first_s(self) -> float:
        return min(self.FIRST_S, self.interval_s())

    def due(self, session: Session) -> bool:
        """``auto`` is set and no choice is younger than the interval."""
        from app.db.base import utcnow

        if (self.settings.forecast_shapes or "").strip().lower() != AUTO:
            return False
        row = repo.latest_shape_choice(session)
        if row is None:
            return True
        age = (utcnow() - row.created_at).total_seconds()
        return age >= self.settings.shape_choice_interval_s

    def run_once(self) -> dict[str, Any] | None:
        """One check: the choice's document when it ran, None when it was not due or there
        was nothing to choose on."""
        from app.core.errors import Problem

        with self.factory() as session:
            if not self.due(session):
                return None
            try:
                doc, stored = run_choice(session, self.settings)
            except Problem as exc:
                log.info("automatic shape choice: %s", exc.detail)
                return None
        log.info("automatic shape choice: %s (%s)", doc["choice"]["spec"],
                 "stored" if stored else doc["choice"]["reason"])  # fmt: skip
        return doc
