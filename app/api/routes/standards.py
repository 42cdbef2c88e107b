"""EN 15313 limits as calculators (``wheelpoly_core.standards.en15313``)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query

from app.api.deps import Reader
from app.schemas.common import PROBLEM_RESPONSES

router = APIRouter(prefix="/standards/en15313", tags=["standards"], responses=PROBLEM_RESPONSES)

Pos = Annotated[float, Query(ge=0, le=1e4, allow_inf_nan=False)]


@router.get("/flat", response_model=dict[str, Any], dependencies=[Reader])
def flat(
    length_mm: Pos,
    axle_load_t: Annotated[float, Query(gt=0, le=100, allow_inf_nan=False)],
    speed_kmh: Annotated[float, Query(ge=0, le=1000, allow_inf_nan=False)],
    diameter_m: Annotated[float, Query(gt=0, le=3, allow_inf_nan=False)],
):
    """Wheel-flat length [mm] against the EN 15313 limit for the service conditions."""
    from wheelpoly_core.standards import en15313

    v = en15313.check_flat(
        length_mm, axle_load_t=axle_load_t, speed_kmh=speed_kmh, diameter_m=diameter_m
    )
    return v.to_dict()


@router.get("/oor", response_model=dict[str, Any], dependencies=[Reader])
def oor(
    deviation_mm: Pos,
    speed_kmh: Annotated[float, Query(ge=0, le=1000, allow_inf_nan=False)],
    diameter_m: Annotated[float, Query(gt=0, le=3, allow_inf_nan=False)],
):
    """Out-of-roundness [mm] against the EN 15313 limit for the service conditions."""
    from wheelpoly_core.standards import en15313

    v = en15313.check_oor(deviation_mm, speed_kmh=speed_kmh, diameter_m=diameter_m)
    return v.to_dict()
