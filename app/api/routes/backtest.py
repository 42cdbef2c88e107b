"""The backtest of a trainset's forecasts on its own histories (planner role):
``GET /fleet/backtest?trainset=...`` (``app.services.backtest``)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query

from app.api.deps import Principal, SessionDep, SettingsDep, require_role
from app.core.security import Role
from app.schemas.common import PROBLEM_RESPONSES, TRAINSET_PATTERN
from app.services import backtest as service

router = APIRouter(tags=["forecasts"], responses=PROBLEM_RESPONSES)
# the split of a backtest's histories (also POST /fleet/shape-choice): at most one of the three
HideLast = Annotated[
    int | None, Query(ge=0, le=1000, description="hide each history's last N profiles")
]
KeepFirst = Annotated[
    int | None, Query(ge=2, le=1000, description="show each history's first K profiles")
]
HideAfterKm = Annotated[
    float | None,
    Query(ge=0, le=1e7, description="hide the profiles after this mileage since re-profiling [km]"),
]
HorizonKm = Annotated[float, Query(gt=0, le=2e6, description="forecast horizon [km]")]
PlannerP = Annotated[Principal, Depends(require_role(Role.planner))]


@router.get("/fleet/backtest")
def trainset_backtest(
    session: SessionDep,
    settings: SettingsDep,
    principal: PlannerP,
    trainset: Annotated[str, Query(max_length=40, pattern=TRAINSET_PATTERN)],
    hide_last: HideLast = None,
    keep_first: KeepFirst = None,
    hide_after_km: HideAfterKm = None,
    horizon_km: HorizonKm = 200_000.0,
    wheels: Annotated[bool, Query(description="include the per-history rows")] = False,
) -> dict[str, Any]:
    """Backtest the distance to the order-level alarm on every re-profiling period of the
    trainset's wheels: the later profiles hidden (default: the last one), the product's
    forecast and the naive baselines (line through the last two points, least-squares line
    in dB, exponential in µm) scored against them — errors in km and % of the remaining
    distance (late > 0), the share late by > 20 %, band coverage, "not within the horizon"
    answers, dominant-order hits. At most one of ``hide_last``, ``keep_first``,
    ``hide_after_km``. Computed on request (a few seconds of CPU per 64 histories)."""
    return service.backtest_trainset(
        session, settings, trainset, hide_last=hide_last, keep_first=keep_first,
        hide_after_km=hide_after_km, horizon_km=horizon_km, wheels=wheels,
    )  # fmt: skip
