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


_NOT_AN_OBJECT = {"model_attributes_type", "dict_type", "model_type"}


def _is_json(content_type: str) -> bool:
    media = content_type.split(";")[0].strip().lower()
    return media == "application/json" or media.endswith("+json")


def _unsupported_media(request: Request, errors: list[dict]) -> Problem | None:
    """415 when a JSON body route got another Content-Type (FastAPI then validates the raw
    bytes and says "body: Input should be a valid dictionary")."""
    ctype = request.headers.get("content-type", "")
    if _is_json(ctype):
        return None
    for e in errors:
        if tuple(e.get("loc", ())) == ("body",) and e.get("type") in _NOT_AN_OBJECT | {"missing"}:
            shown = ctype.split(";")[0].strip() or "none"
            return Problem(
                415,
                f"Content-Type {shown!r}: this route takes a JSON body "
                "(Content-Type: application/json)",
                errors=[field_error("Content-Type", f"{shown!r} is not application/json")],
            )
    return None


def _plain(e: dict) -> tuple[str, str]:
    """(field, problem) of one pydantic error, in words a client can act on: a JSON syntax
    error says where and what, a non-finite number says so (not "less than or equal to
    500"), a body that is not an object says what it is."""
    import math

    loc = tuple(e.get("loc", ()))
    kind = e.get("type", "")
    msg = e.get("msg", "")
    inp = e.get("input")
    if kind == "json_invalid":
        at = loc[1] if len(loc) > 1 else None
        what = (e.get("ctx") or {}).get("error") or "JSON decode error"
        where = f" at character {at}" if isinstance(at, int) else ""
        return "body", f"invalid JSON{where}: {what}"
    field = _loc_to_field(loc)
    if isinstance(inp, float) and not math.isfinite(inp):
        return field, f"must be a finite number (got {inp!r})"
    if isinstance(inp, str) and inp.strip().lower() in {"nan", "inf", "-inf", "+inf",
                                                        "infinity", "-infinity"}:  # fmt: skip
        if kind.startswith(("greater", "less", "finite")):
            return field, f"must be a finite number (got {inp!r})"
    if loc == ("body",) and kind == "missing":
        return "body", "a JSON object is required (the request has no body)"
    if loc == ("body",) and kind in _NOT_AN_OBJECT:
        got = {list: "an array", str: "a string", int: "a number", float: "a number",
               bool: "a boolean", type(None): "null"}.get(type(inp), "something else")  # fmt: skip
        return "body", f"must be a JSON object, got {got}"
    return field, msg


def install_handlers(app: FastAPI) -> None:
    @app.exception_handler(Problem)
    async def _problem(_: Request, exc: Problem):
        return problem_response(exc)

    @app.exception_handler(InvalidInput)
    async def _invalid(_: Request, exc: InvalidInput):
        return problem_response(invalid_input_problem(exc))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        raw = list(exc.errors())
        unsupported = _unsupported_media(request, raw)
        if unsupported is not None:
            return problem_response(unsupported)
        errors = [field_error(*_plain(e)) for e in raw]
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
        if exc.status_code == 400 and isinstance(exc.__cause__, RecursionError):
            # FastAPI's body parser answers 400 for anything but a JSONDecodeError
            return problem_response(
                Problem(
                    422,
                    "body: JSON nested too deeply",
                    title="Invalid input",
                    type_=TYPE_BASE + "invalid-input",
                    errors=[field_error("body", "nested too deeply")],
                )
            )
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        return problem_response(Problem(exc.status_code, detail, headers=exc.headers))

    from sqlalchemy.exc import SQLAlchemyError

    @app.exception_handler(SQLAlchemyError)
    async def _database(_: Request, exc: SQLAlchemyError):
        return problem_response(unexpected_problem(exc))

    @app.exception_handler(OSError)
    async def _os(_: Request, exc: OSError):
        return problem_response(unexpected_problem(exc))


# --- storage failures: 503, everything else unexpected: 500 ------------------------------

#: Messages of SQLite errors that mean "the database cannot be written or read now"
#: (read-only file or mount, full disk, I/O error, corrupted file, busy beyond the timeout).
_SQLITE_STORAGE = (
    "readonly database",
    "read-only",
    "disk is full",
    "disk i/o error",
    "malformed",
    "not a database",
    "unable to open database",
    "database is locked",
    "no such table",
)
#: PostgreSQL SQLSTATE classes/codes of the same kind: 08 connection, 53 insufficient
#: resources (53100 disk full), 57 operator intervention (shutdown), 58 system error,
#: 25006 read-only transaction, XX001/XX002 corrupted data/index.
_PG_STORAGE_CLASSES = ("08", "53", "57", "58")
_PG_STORAGE_CODES = ("25006", "XX001", "XX002")
_OS_STORAGE_ERRNO = {"ENOSPC", "EROFS", "EIO", "EDQUOT", "EACCES", "EPERM"}


def storage_cause(exc: BaseException) -> str | None:
    """A short cause when *exc* is a storage failure (database unwritable, full, corrupted,
    unreachable), else ``None``."""
    import errno

    from sqlalchemy import exc as sa_exc

    if isinstance(exc, sa_exc.TimeoutError | sa_exc.DisconnectionError):
        return f"database connection unavailable ({type(exc).__name__})"
    orig = getattr(exc, "orig", None) if isinstance(exc, sa_exc.DBAPIError) else exc
    if orig is None:
        return None
    code = getattr(orig, "sqlstate", None) or getattr(orig, "pgcode", None)
    first = (str(orig).strip().splitlines() or [""])[0][:200]
    if isinstance(code, str) and code:
        if code[:2] in _PG_STORAGE_CLASSES or code in _PG_STORAGE_CODES:
            return f"{first} (SQLSTATE {code})"
        return None
    mod = type(orig).__module__
    if mod.startswith("sqlite3"):
        low = first.lower()
        if any(m in low for m in _SQLITE_STORAGE):
            return first
        return None
    if mod.startswith("psycopg") and type(orig).__name__ in ("OperationalError", "InterfaceError"):
        return first or type(orig).__name__
    if isinstance(orig, OSError) and errno.errorcode.get(orig.errno or -1) in _OS_STORAGE_ERRNO:
        return f"{orig.strerror or first} ({errno.errorcode[orig.errno]})"
    if isinstance(exc, sa_exc.OperationalError):
        return first or type(orig).__name__
    return None


#: PostgreSQL SQLSTATEs of a transaction rolled back for a concurrent one (serialization
#: failure, deadlock detected): the same request succeeds when sent again.
_PG_TRANSIENT_CODES = ("40001", "40P01")


def transient_conflict(exc: BaseException) -> str | None:
    """A short cause when *exc* rolled the transaction back because of a concurrent one
    (PostgreSQL 40001/40P01), else ``None``."""
    from sqlalchemy import exc as sa_exc

    orig = getattr(exc, "orig", None) if isinstance(exc, sa_exc.DBAPIError) else None
    code = getattr(orig, "sqlstate", None) or getattr(orig, "pgcode", None)
    if code not in _PG_TRANSIENT_CODES:
        return None
    first = (str(orig).strip().splitlines() or [""])[0][:200]
    return f"{first} (SQLSTATE {code})"


def unexpected_problem(exc: BaseException) -> Problem:
    """503 with the cause for a storage failure or a transaction that a concurrent one rolled
    back (nothing was stored; send it again), else a logged 500 without internals."""
    conflict = transient_conflict(exc)
    if conflict is not None:
        log.warning("transaction rolled back by a concurrent one: %s", conflict)
        return Problem(
            503,
            f"a concurrent write rolled this request back, nothing was stored; send it again:"
            f" {conflict}",
            title="Service Unavailable",
            type_=TYPE_BASE + "concurrent-write",
            errors=[field_error("database", conflict)],
            headers={"Retry-After": "1"},
        )
    cause = storage_cause(exc)
    if cause is not None:
        log.error("storage failure: %s", cause)
        return Problem(
            503,
            f"the database cannot serve this request now: {cause}",
            title="Service Unavailable",
            type_=TYPE_BASE + "storage-unavailable",
            errors=[field_error("database", cause)],
            headers={"Retry-After": "30"},
        )
    log.error("unhandled error", exc_info=exc)
    return Problem(500, "internal error; see the server log")
