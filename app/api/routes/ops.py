"""Operational endpoints (no key): liveness, readiness, Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.concurrency import run_in_threadpool
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from sqlalchemy import text

from app.core.errors import Problem
from app.db.migrate import current_revision, head_revision

router = APIRouter(tags=["ops"])


@router.get("/healthz")
async def healthz() -> dict[str, str]:
    """The process is alive."""
    return {"status": "ok"}


def _ready(request: Request) -> dict[str, str]:
    engine = request.app.state.engine
    try:
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        current = current_revision(engine)
    except Exception as exc:
        raise Problem(503, f"database unreachable: {type(exc).__name__}") from None
    head = head_revision()
    if current != head:
        raise Problem(503, f"database at revision {current}, migrations head is {head}")
    return {"status": "ready", "revision": current or ""}


@router.get("/readyz", responses={503: {"description": "not ready"}})
async def readyz(request: Request) -> dict[str, str]:
    """Ready when the database answers and its schema is at the migrations' head."""
    return await run_in_threadpool(_ready, request)


@router.get("/metrics", response_class=Response)
async def metrics(request: Request) -> Response:
    """Prometheus text exposition (HTTP counters and latencies, uploads, wheels by status)."""
    m = request.app.state.metrics
    try:
        snap = await request.app.state.health_cache.get()
    except Exception:  # the database is down: still expose the HTTP metrics
        snap = None
    if snap is not None:
        counts = dict.fromkeys(("ok", "watch", "alarm", "unknown"), 0)
        for e in snap.ordered:
            counts[e.status] += 1
        for status, n in counts.items():
            m.wheels.labels(status).set(n)
    return Response(
        generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST
    )
