"""An in-memory snapshot of all wheel-health rows, so that health reads (polled by many
dashboards every few seconds) need neither a database round trip nor a worker thread.

The snapshot is refreshed when older than ``ttl_s`` (setting ``health_cache_s``) or when
this process has just written health (``invalidate()``, called after uploads). A refresh
first asks the database for the fingerprint (count, Σ version, Σ wheel_id·version) of the
health table — one aggregate query — and reloads the rows only when it changed. Other
processes' writes are therefore visible after at most ``ttl_s``. Each row's version only
grows, so the fingerprint changes with every change of any row.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field
from typing import Any

from fastapi.concurrency import run_in_threadpool
from sqlalchemy import event, func, select
from sqlalchemy.orm import sessionmaker

from app.db.models import WheelHealth

STATUSES = ("ok", "watch", "alarm", "unknown")


def health_dict(h: WheelHealth) -> dict[str, Any]:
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


@dataclass
class Entry:
    wheel_id: int
    body: bytes
    etag: str
    trainset: str
    status: str
    version: int
    doc: dict[str, Any]


@dataclass
class Snapshot:
    fingerprint: tuple[int, int, int]
    by_key: dict[str, Entry]  # keyed by url_key (CR400-0101.1.4.L)
    ordered: list[Entry]
    fleet: dict[tuple[str | None, str | None], tuple[bytes, str]] = field(default_factory=dict)

    def fleet_body(self, trainset: str | None, status: str | None) -> tuple[bytes, str]:
        """(body, ETag) of the fleet health for a filter (computed once per snapshot)."""
        key = (trainset, status)
        hit = self.fleet.get(key)
        if hit is not None:
            return hit
        rows = [
            e
            for e in self.ordered
            if (trainset is None or e.trainset == trainset)
            and (status is None or e.status == status)
        ]
        counts = dict.fromkeys(STATUSES, 0)
        for e in rows:
            counts[e.status] += 1
        body = json.dumps(
            {"count": len(rows), "counts": counts, "wheels": [e.doc for e in rows]},
            separators=(",", ":"),
        ).encode()
        s = sum(e.version for e in rows)
        ws = sum(e.version * e.wheel_id for e in rows)
        etag = f'"f{len(rows)}-{s}-{ws}"'
        if len(self.fleet) < 512:
            self.fleet[key] = (body, etag)
        return body, etag


def _fingerprint(session) -> tuple[int, int, int]:
    n, s, ws = session.execute(
        select(
            func.count(),
            func.coalesce(func.sum(WheelHealth.version), 0),
            func.coalesce(func.sum(WheelHealth.version * WheelHealth.wheel_id), 0),
        )
    ).one()
    return int(n), int(s), int(ws)


def _load(session) -> Snapshot:
    rows = list(session.scalars(select(WheelHealth).order_by(WheelHealth.wheel_key)))
    entries = []
    for h in rows:
        doc = health_dict(h)
        entries.append(
            Entry(
                wheel_id=h.wheel_id,
                body=json.dumps(doc, separators=(",", ":")).encode(),
                etag=f'"w{h.wheel_id}-v{h.version}"',
                trainset=h.trainset,
                status=h.status,
                version=h.version,
                doc=doc,
            )
        )
    # the fingerprint of exactly these rows (the aggregate query may have seen a newer state)
    fp = (
        len(entries),
        sum(e.version for e in entries),
        sum(e.version * e.wheel_id for e in entries),
    )
    return Snapshot(fp, by_key={e.doc["url_key"]: e for e in entries}, ordered=entries)


class HealthCache:
    """The snapshot holder of one app; every commit through *session_factory* invalidates."""

    def __init__(self, session_factory: sessionmaker, ttl_s: float):
        self._factory = session_factory
        event.listen(session_factory, "after_commit", lambda _session: self.invalidate())
        self.ttl_s = ttl_s
        self._snap: Snapshot | None = None
        self._loaded_at = 0.0
        self._stale = True
        self._lock = asyncio.Lock()

    def invalidate(self) -> None:
        self._stale = True

    def _refresh_sync(self) -> Snapshot:
        with self._factory() as session:
            fp = _fingerprint(session)
            if self._snap is not None and fp == self._snap.fingerprint:
                return self._snap
            return _load(session)

    async def get(self) -> Snapshot:
        if not self._stale and self._snap is not None:
            if time.monotonic() - self._loaded_at < self.ttl_s:
                return self._snap
        async with self._lock:
            if (
                self._stale
                or self._snap is None
                or time.monotonic() - self._loaded_at >= self.ttl_s
            ):
                self._stale = False
                started = time.monotonic()
                try:
                    self._snap = await run_in_threadpool(self._refresh_sync)
                except Exception:
                    self._stale = True
                    raise
                self._loaded_at = started
        return self._snap
