"""The fleet's shape choices (``shape_choice``): append-only, the latest applies."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.models import ShapeChoice

__all__ = ["add_shape_choice", "latest_shape_choice", "list_shape_choices"]


def latest_shape_choice(session: Session) -> ShapeChoice | None:
    """The latest stored choice (the one ``WHEELPOLY_FORECAST_SHAPES=auto`` applies)."""
    return session.scalar(select(ShapeChoice).order_by(ShapeChoice.id.desc()).limit(1))


def list_shape_choices(session: Session, limit: int = 20) -> list[ShapeChoice]:
    """The latest *limit* choices, newest first."""
    q = select(ShapeChoice).order_by(ShapeChoice.id.desc()).limit(int(limit))
    return list(session.scalars(q))


def add_shape_choice(session: Session, **values: Any) -> ShapeChoice:
    row = ShapeChoice(**values)
    session.add(row)
    session.flush()
    return row
