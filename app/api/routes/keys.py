"""API key administration (role admin)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request

from app.api.deps import Admin, SessionDep
from app.core.errors import Problem, field_error
from app.schemas.common import PROBLEM_RESPONSES
from app.schemas.wheels import KeyIn, KeyOut
from app.services import keys as key_service

router = APIRouter(prefix="/keys", tags=["keys"], responses=PROBLEM_RESPONSES)


def _out(k, token: str | None = None) -> KeyOut:
    return KeyOut(
        id=k.id,
        role=k.role,
        name=k.name,
        created_at=k.created_at,
        revoked_at=k.revoked_at,
        token=token,
    )


@router.get("", response_model=list[KeyOut], dependencies=[Admin])
def list_keys(session: SessionDep):
    return [_out(k) for k in key_service.list_keys(session)]


@router.post("", status_code=201, response_model=KeyOut, dependencies=[Admin])
def create_key(body: KeyIn, session: SessionDep):
    """Create a key; the token is in this response only."""
    key, token = key_service.create_key_record(session, body.role, body.name)
    return _out(key, token)


@router.delete("/{key_id}", response_model=KeyOut, dependencies=[Admin])
def revoke_key(
    key_id: Annotated[int, Path(ge=1, le=2**31 - 1)], session: SessionDep, request: Request
):
    key = key_service.revoke_key(session, key_id)
    if key is None:
        raise Problem(404, f"no key {key_id}", errors=[field_error("key_id", "unknown")])
    request.app.state.key_cache.clear()
    return _out(key)
