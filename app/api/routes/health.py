"""Wheel and fleet health: cheap reads of stored health rows with ETags.

``ETag`` of a wheel: its health row's version. ``ETag`` of the fleet (per filter): the count,
the sum of versions and a wheel-weighted sum over the selected rows (every change raises a
row's version, so the tag changes). ``If-None-Match`` with the current tag → 304 without a
body. Serialized fleet bodies are cached in memory by tag.
"""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response
from sqlalchemy import func, select

from app.api.deps import Reader, SessionDep, WheelDep
from app.db import repositories as repo
from app.db.models import WheelHealth
from app.schemas.common import PROBLEM_RESPONSES
from app.schemas.wheels import FleetHealthOut, HealthOut, Status

router = APIRouter(tags=["health"], responses=PROBLEM_RESPONSES)

CACHE_CONTROL = "private, max-age=2, must-revalidate"
_HEADERS = {"Cache-Control": CACHE_CONTROL, "Vary": "X-API-Key, Authorization"}


def _matches(if_none_match: str | None, etag: str) -> bool:
    if not if_none_match:
        return False
    if if_none_match.strip() == "*":
        return True
    tags = [t.strip().removeprefix("W/") for t in if_none_match.split(",")]
    return etag in tags


def _health_dict(h: WheelHealth) -> dict:
    trainset, car, axle, side = h.wheel_key.split("/")
    return {
        "wheel": h.wheel_key,
        "url_key": f"{trainset}.{car}.{axle}.{side}",
        "trainset": h.trainset,
        "status": h.status,
        "reasons": h.reasons,
        "version": h.version,
        "updated_at": h.updated_at.isoformat() if h.updated_at else None,
    }


def _json(body, etag: str, status: int = 200) -> Response:
    data = body if isinstance(body, bytes) else json.dumps(body, separators=(",", ":")).encode()
    return Response(
        data, status_code=status, media_type="application/json", headers=_HEADERS | {"ETag": etag}
    )


@router.get(
    "/wheels/{key}/health",
    response_model=HealthOut,
    dependencies=[Reader],
    responses={304: {"description": "not modified (If-None-Match matched the ETag)"}},
)
def wheel_health(
    wheel: WheelDep,
    session: SessionDep,
    if_none_match: Annotated[str | None, Header()] = None,
):
    h = repo.get_health(session, wheel.id)
    if h is None:
        body = {
            "wheel": wheel.key,
            "url_key": wheel.url_key,
            "trainset": wheel.trainset,
            "status": "unknown",
            "reasons": [],
            "version": 0,
            "updated_at": None,
        }
        etag = f'"w{wheel.id}-v0"'
    else:
        etag = f'"w{wheel.id}-v{h.version}"'
        if _matches(if_none_match, etag):
            return Response(status_code=304, headers=_HEADERS | {"ETag": etag})
        body = _health_dict(h)
    if _matches(if_none_match, etag):
        return Response(status_code=304, headers=_HEADERS | {"ETag": etag})
    return _json(body, etag)


@router.get(
    "/fleet/health",
    response_model=FleetHealthOut,
    dependencies=[Reader],
    responses={304: {"description": "not modified (If-None-Match matched the ETag)"}},
)
def fleet_health(
    request: Request,
    session: SessionDep,
    trainset: Annotated[str | None, Query(pattern=r"^[A-Za-z0-9_-]{1,40}$")] = None,
    status: Status | None = None,
    if_none_match: Annotated[str | None, Header()] = None,
):
    stmt = select(
        func.count(),
        func.coalesce(func.sum(WheelHealth.version), 0),
        func.coalesce(func.sum(WheelHealth.version * WheelHealth.wheel_id), 0),
    )
    if trainset:
        stmt = stmt.where(WheelHealth.trainset == trainset)
    if status:
        stmt = stmt.where(WheelHealth.status == status)
    n, s, ws = session.execute(stmt).one()
    etag = f'"f{n}-{s}-{ws}"'
    if _matches(if_none_match, etag):
        return Response(status_code=304, headers=_HEADERS | {"ETag": etag})
    cache: dict = request.app.state.fleet_cache
    ck = (trainset, status, etag)
    body = cache.get(ck)
    if body is None:
        rows = repo.fleet_health(session, trainset=trainset, status=status)
        counts = {k: 0 for k in ("ok", "watch", "alarm", "unknown")}
        for h in rows:
            counts[h.status] += 1
        body = json.dumps(
            {"count": len(rows), "counts": counts, "wheels": [_health_dict(h) for h in rows]},
            separators=(",", ":"),
        ).encode()
        if len(cache) > 256:
            cache.clear()
        cache[ck] = body
    return _json(body, etag)
