"""Shared response shapes."""

from __future__ import annotations

from pydantic import BaseModel


class FieldProblem(BaseModel):
    field: str | None
    problem: str
    line: int | None = None


class ProblemDetails(BaseModel):
    """RFC 9457 problem details (``application/problem+json``)."""

    type: str
    title: str
    status: int
    detail: str
    errors: list[FieldProblem] = []


PROBLEM_RESPONSES = {
    code: {"model": ProblemDetails, "content": {"application/problem+json": {}}}
    for code in (401, 403, 404, 422)
}
