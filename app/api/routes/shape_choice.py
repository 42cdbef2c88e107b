"""The fleet's choice of growth shapes (planner role): ``POST /fleet/shape-choice`` compares
the shape sets on the fleet's own histories and stores the choice; ``GET`` shows what the
forecasts weigh now (``app.services.shape_choice``)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Response

from app.api.deps import Principal, SessionDep, SettingsDep, require_role
from app.api.routes.backtest import HideAfterKm, HideLast, HorizonKm, KeepFirst
from app.core.security import Role
from app.schemas.common import PROBLEM_RESPONSES
from app.services import shape_choice as service

router = APIRouter(tags=["forecasts"], responses=PROBLEM_RESPONSES)
PlannerP = Annotated[Principal, Depends(require_role(Role.planner))]
ReaderP = Annotated[Principal, Depends(require_role(Role.reader))]


@router.get("/fleet/shape-choice")
def get_shape_choice(session: SessionDep, settings: SettingsDep, principal: ReaderP
                     ) -> dict[str, Any]:  # fmt: skip
    """The growth shapes the fleet's forecasts weigh now: the setting
    (``WHEELPOLY_FORECAST_SHAPES``; with ``auto`` the latest stored choice), the latest
    stored choice with the comparison it was made on, and the earlier ones."""
    return service.current_choice(session, settings)


@router.post("/fleet/shape-choice")
def post_shape_choice(
    response: Response,
    session: SessionDep,
    settings: SettingsDep,
    principal: PlannerP,
    hide_last: HideLast = None,
    keep_first: KeepFirst = None,  # the service's default: 3
    hide_after_km: HideAfterKm = None,
    horizon_km: HorizonKm = 200_000.0,
    max_histories: Annotated[
        int, Query(ge=1, le=1000, description="most histories compared (evenly spread)")
    ] = service.DEFAULT_MAX_HISTORIES,
    min_scored: Annotated[
        int | None,
        Query(ge=1, le=1000, description="fewest crossing wheels a set is scored on (10)"),
    ] = None,
    adopt: Annotated[bool, Query(description="store the choice (false: compare only)")] = True,
) -> dict[str, Any]:
    """Choose the growth shapes of the fleet's forecasts on its own backtest: the
    re-profiling periods that reached the order-level alarm, split (default: the first 3
    profiles shown), forecast with every shape and with each shape alone; the set with the
    lowest median |error| of the distance to the alarm among those covering ≥ 80 % with
    ≤ 10 % of recommendations late is chosen and (``adopt``) stored — 201 when stored, 200
    otherwise (the response says why). With ``WHEELPOLY_FORECAST_SHAPES=auto`` the stored
    choice applies to every forecast from then on. Computed on request (≈ 7 × 25 ms CPU per
    history)."""
    split = {k: v for k, v in (("hide_last", hide_last), ("keep_first", keep_first),
                               ("hide_after_km", hide_after_km)) if v is not None}  # fmt: skip
    doc, stored = service.run_choice(
        session, settings, split=split or None, horizon_km=horizon_km,
        max_histories=max_histories, min_scored=min_scored, adopt=adopt,
        key_id=principal.key_id,
    )  # fmt: skip
    response.status_code = 201 if stored else 200
    return doc
