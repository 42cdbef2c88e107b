"""The ``/api/v1`` router: every route here declares its role (see app.api.deps)."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request

from app.api.routes import (
    backtest,
    forecasts,
    health,
    keys,
    measurements,
    shape_choice,
    standards,
    statistics,
    trainsets,
    wheels,
)
from app.core.errors import Problem, field_error


async def single_query_values(request: Request) -> None:
    """422 for a query parameter given more than once: every parameter of the API is a single
    value (``?orders=`` is comma-separated), and silently taking the last one of
    ``?trainset=A&trainset=B`` would answer another question than the one asked."""
    seen: set[str] = set()
    for name, _ in request.query_params.multi_items():
        if name in seen:
            raise Problem(
                422,
                f"{name}: given more than once; give each query parameter once "
                "(lists are comma-separated)",
                title="Invalid request",
                errors=[field_error(name, "repeated")],
            )
        seen.add(name)


api_router = APIRouter(prefix="/api/v1", dependencies=[Depends(single_query_values)])
api_router.include_router(measurements.router)
api_router.include_router(wheels.router)
api_router.include_router(health.router)
api_router.include_router(statistics.router)
api_router.include_router(standards.router)
api_router.include_router(keys.router)
api_router.include_router(forecasts.router)
api_router.include_router(backtest.router)
api_router.include_router(shape_choice.router)
api_router.include_router(trainsets.router)
