"""Dependencies: the request's session, settings, the caller's role, the wheel in the path.

``SessionDep`` gives one session per request (from ``app.state.sessionmaker``); the unit of
work in the service commits. ``require_role(r)`` accepts ``X-API-Key: <token>`` or
``Authorization: Bearer <token>`` and admits roles at or above *r* in the hierarchy
``reader < uploader < planner < admin``: missing/unknown key → 401, lower role → 403.
A dashboard session cookie (``wheelpoly_session``, set by ``/dashboard/login``) is accepted
instead of a key for ``GET`` and ``HEAD`` only (the dashboard only reads; a cookie never
authorises a write, so a cross-site form cannot upload even where SameSite is not honoured).
Resolved keys are cached in memory for ``settings.key_cache_s`` seconds (default 1 s): a
revocation through this process's API clears its cache at once, and a key revoked in any
other process is refused by every worker at most ``key_cache_s`` after the commit; a
dashboard session (a row, app.services.signin) ended by signing out is refused at once by
the process that ended it and by every other worker at most ``key_cache_s`` later.
Failed authentications are throttled per client (app.core.throttle): a client with
``auth_fail_limit`` failures within ``auth_fail_window_s`` gets 429 with ``Retry-After``.
"""

from __future__ import annotations

import time
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from app.core.clients import client_address
from app.core.config import Settings
from app.core.errors import Problem, field_error
from app.core.security import (
    SESSION_COOKIE,
    SESSION_PREFIX,
    Role,
    hash_token,
    parse_token,
    same_hash,
    token_valid,
)
from app.db import repositories as repo
from app.db.models import AxleboxRecording, Profile, Wheel
from app.schemas.common import IdPath

#: Default life of a cached key resolution [s] (``settings.key_cache_s`` overrides it).
KEY_CACHE_S = 1.0
SAFE_METHODS = frozenset({"GET", "HEAD"})

api_key_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="API key")
bearer = HTTPBearer(auto_error=False, description="API key as a bearer token")


async def get_session(request: Request) -> AsyncIterator[Session]:
    """One session per request.

    An *async* generator on purpose: creating a session does not connect, and closing it
    (returning the connection to the pool) runs on the event loop — a sync generator would
    need a thread-pool slot for the clean-up, and under load every slot can end up waiting
    for a pooled connection that only such a clean-up would release (a deadlock).
    """
    session = request.app.state.sessionmaker()
    try:
        yield session
    finally:
        session.close()


async def get_settings_dep(request: Request) -> Settings:
    """The app's settings. An *async* function: FastAPI runs a sync dependency in the thread
    pool, a hop per request for an attribute read."""
    return request.app.state.settings


SessionDep = Annotated[Session, Depends(get_session)]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


@dataclass(frozen=True)
class Principal:
    """The authenticated caller."""

    role: Role
    key_id: int | None


class KeyCache:
    """Resolved keys (by hash, or by id for session cookies) for *ttl_s* seconds each."""

    def __init__(self, ttl_s: float = KEY_CACHE_S):
        self.ttl_s = ttl_s
        self._d: dict[str, tuple[float, object]] = {}

    def get(self, h: str):
        hit = self._d.get(h)
        if hit is None or hit[0] < time.monotonic():
            return None
        return hit

    def put(self, h: str, p) -> None:
        if self.ttl_s <= 0:
            return
        if len(self._d) > 10_000:
            self._d.clear()
        self._d[h] = (time.monotonic() + self.ttl_s, p)

    def clear(self) -> None:
        self._d.clear()

    def drop(self, h: str) -> None:
        self._d.pop(h, None)


def _lookup(request: Request, h: str) -> Principal | None:
    with request.app.state.sessionmaker() as session:
        key = repo.get_key_by_hash(session, h)
        # the index finds the row; the comparison that admits the caller is constant-time
        if key is None or not same_hash(key.key_hash, h):
            return None
        return Principal(Role(key.role), key.id)


def _lookup_id(request: Request, key_id: int) -> tuple[Principal, str] | None:
    """``(principal, stored hash)`` of the active key *key_id*, else None."""
    from app.services.keys import active_key

    with request.app.state.sessionmaker() as session:
        key = active_key(session, key_id)
        return None if key is None else (Principal(Role(key.role), key.id), key.key_hash)


def _session_alive(request: Request, sid: str, key_id: int) -> bool:
    from app.services.signin import session_alive

    with request.app.state.sessionmaker() as session:
        return session_alive(session, sid, key_id, time.time())


def session_slot(sid: str) -> str:
    """The key cache's slot of dashboard session *sid*."""
    return f"sid:{sid}"


async def session_principal(request: Request, token: str) -> Principal | None:
    """The principal of a dashboard session cookie, or None (bad MAC, expired, signed out,
    revoked). The MAC is checked before the session's row is read (a forged id costs no
    query beyond the cached key)."""
    parsed = parse_token(token, SESSION_PREFIX)
    if parsed is None or parsed[1] < time.time():
        return None
    cache: KeyCache = request.app.state.key_cache
    slot = f"id:{parsed[0]}"
    hit = cache.get(slot)
    if hit is not None:
        found = hit[1]
    else:
        found = await run_in_threadpool(_lookup_id, request, parsed[0])
        cache.put(slot, found)
    if found is None:
        return None
    principal, key_hash = found
    secret = request.app.state.session_secret
    if not token_valid(secret, token, SESSION_PREFIX, key_hash, time.time()):
        return None
    sid = parsed[2][0]
    hit = cache.get(session_slot(sid))
    if hit is not None:
        alive = hit[1]
    else:
        alive = await run_in_threadpool(_session_alive, request, sid, principal.key_id)
        cache.put(session_slot(sid), alive)
    return principal if alive else None


async def resolve_token(request: Request, token: str) -> Principal | None:
    """The principal of an API key, or None (unknown or revoked), through the key cache."""
    h = hash_token(token)
    cache: KeyCache = request.app.state.key_cache
    hit = cache.get(h)
    if hit is not None:
        return hit[1]
    principal = await run_in_threadpool(_lookup, request, h)
    cache.put(h, principal)
    return principal


def _unauthorized(detail: str) -> Problem:
    return Problem(
        401,
        detail,
        errors=[field_error("X-API-Key", detail)],
        headers={"WWW-Authenticate": 'Bearer realm="wheelpoly"'},
    )


def throttled(retry_after: int) -> Problem:
    """429 for a client that failed to authenticate too often (app.core.throttle)."""
    return Problem(
        429,
        f"too many failed authentications from this client: retry in {retry_after} s",
        errors=[field_error("X-API-Key", "too many failed attempts")],
        headers={"Retry-After": str(retry_after)},
    )


def require_role(role: Role | str):
    """Dependency admitting callers whose role is *role* or higher."""
    needed = Role(role)

    async def _dep(
        request: Request,
        api_key: Annotated[str | None, Security(api_key_header)] = None,
        cred: Annotated[HTTPAuthorizationCredentials | None, Security(bearer)] = None,
    ) -> Principal:
        settings: Settings = request.app.state.settings
        if settings.auth_mode == "disabled":
            return Principal(Role.admin, None)
        token = api_key or (cred.credentials if cred else None)
        throttle = request.app.state.auth_throttle
        client = client_address(request)
        wait = throttle.retry_after(client)
        if wait:
            raise throttled(wait)
        if token:
            principal = await resolve_token(request, token)
            if principal is None:
                throttle.failed(client)
                raise _unauthorized("unknown or revoked API key")
        else:
            cookie = request.cookies.get(SESSION_COOKIE)
            if not cookie or request.method not in SAFE_METHODS:
                raise _unauthorized("an API key is required (X-API-Key or Authorization: Bearer)")
            principal = await session_principal(request, cookie)
            if principal is None:
                raise _unauthorized("the dashboard session expired or its key was revoked")
        if not principal.role.allows(needed):
            raise Problem(
                403,
                f"this route needs the role '{needed}' (or higher); the key has '{principal.role}'",
                errors=[field_error("X-API-Key", f"role '{principal.role}' is not enough")],
            )
        return principal

    _dep.__name__ = f"require_{needed.value}"
    return _dep


def get_wheel(key: str, session: SessionDep) -> Wheel:
    """The wheel named by the path's ``{key}`` (dotted ``CR400-0101.1.4.L``) or 404."""
    wheel = repo.get_wheel_by_key(session, key)
    if wheel is None:
        raise Problem(
            404,
            f"no wheel {key!r} (path keys look like CR400-0101.1.4.L)",
            errors=[field_error("key", "unknown wheel")],
        )
    return wheel


WheelDep = Annotated[Wheel, Depends(get_wheel)]
Reader = Depends(require_role(Role.reader))
Uploader = Depends(require_role(Role.uploader))
Planner = Depends(require_role(Role.planner))
Admin = Depends(require_role(Role.admin))


def get_profile(profile_id: IdPath, session: SessionDep) -> Profile:
    """The profile named by the path's ``{profile_id}`` (withdrawn ones too) or 404."""
    p = repo.get_profile(session, profile_id)
    if p is None:
        raise Problem(
            404, f"no profile {profile_id}", errors=[field_error("profile_id", "unknown")]
        )
    return p


def get_recording(recording_id: IdPath, session: SessionDep) -> AxleboxRecording:
    """The axle-box recording named by ``{recording_id}`` (withdrawn ones too) or 404."""
    r = repo.get_recording(session, recording_id)
    if r is None:
        raise Problem(
            404,
            f"no axle-box recording {recording_id}",
            errors=[field_error("recording_id", "unknown")],
        )
    return r


ProfileDep = Annotated[Profile, Depends(get_profile)]
RecordingDep = Annotated[AxleboxRecording, Depends(get_recording)]
