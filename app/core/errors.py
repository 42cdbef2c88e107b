"""RFC 9457 problem details: one error class that carries its HTTP status, and handlers that
turn every error (ours, FastAPI's validation errors, HTTP exceptions, wheelpoly_core's
``InvalidInput``) into ``application/problem+json`` with an ``errors`` list naming fields.
"""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from wheelpoly_core.errors import InvalidInput

log = logging.getLogger("wheelpoly.api")

PROBLEM_JSON = "application/problem+json"
TYPE_BASE = "https://wheelpoly.invalid/problems/"


class Problem(Exception):
    """An error with its HTTP status; ``errors`` is a list of ``{field, problem, line}``."""

    def __init__(
        self,
        status: int,
        detail: str,
        *,
        title: str | None = None,
        type_: str | None = None,
        errors: list[dict[str, Any]] | None = None,
        headers: dict[str, str] | None = None,
    ):
        super().__init__(detail)
        self.status = status
        self.detail = detail
        self.title = title or HTTPStatus(status).phrase
        self.type = type_ or TYPE_BASE + self.title.lower().replace(" ", "-")
        self.errors = errors or []
        self.headers = headers


def field_error(field: str | None, problem: str, line: int | None = None) -> dict[str, Any]:
    return {"field": field, "problem": problem, "line": line}


def problem_response(p: Problem) -> JSONResponse:
    body = {
        "type": p.type,
        "title": p.title,
        "status": p.status,
        "detail": p.detail,
        "errors": p.errors,
    }
    return JSONResponse(body, status_code=p.status, media_type=PROBLEM_JSON, headers=p.headers)


_TAGS = {"float", "int", "str", "bool", "list", "dict", "none"}


def _loc_to_field(loc: tuple | list) -> str:
    # drop pydantic's union-member tags such as "list[float]", "float", "function-after[...]"
    parts = [str(x) for x in loc if not (isinstance(x, str) and ("[" in x or x in _TAGS))]
    if parts and parts[0] in {"body", "query", "path", "header", "cookie", "form"}:
        parts = parts[1:]
    return ".".join(parts) or "body"


def invalid_input_problem(exc: InvalidInput, *, status: int = 422) -> Problem:
    return Problem(
        status,
        exc.message,
        title="Invalid input",
        type_=TYPE_BASE + "invalid-input",
        errors=[field_error(exc.field, exc.problem, exc.line)],
    )


def install_handlers(app: FastAPI) -> None:
    @app.exception_handler(Problem)
    async def _problem(_: Request, exc: Problem):
        return problem_response(exc)

    @app.exception_handler(InvalidInput)
    async def _invalid(_: Request, exc: InvalidInput):
        return problem_response(invalid_input_problem(exc))

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError):
        errors = [
            field_error(_loc_to_field(e.get("loc", ())), e.get("msg", "")) for e in exc.errors()
        ]
        detail = "; ".join(f"{e['field']}: {e['problem']}" for e in errors) or "invalid request"
        return problem_response(
            Problem(
                422,
                detail,
                title="Invalid request",
                type_=TYPE_BASE + "invalid-request",
                errors=errors,
            )
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException):
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        return problem_response(Problem(exc.status_code, detail, headers=exc.headers))

    @app.exception_handler(Exception)
    async def _unexpected(_: Request, exc: Exception):  # pragma: no cover - defensive
        log.exception("unhandled error", exc_info=exc)
        return problem_response(Problem(500, "internal error; see the server log"))
