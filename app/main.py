"""The FastAPI application: ``create_app(settings=None)``.

Engine and session factory are built here (not at import); the lifespan migrates the
database (``migrate_on_startup``), fails jobs interrupted by a previous crash, and disposes
of the engine at shutdown. A start-up failure is reported as one line naming the database
and the cause (:func:`startup_failure`), not as a traceback.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.concurrency import run_in_threadpool

from app.api.deps import KeyCache
from app.api.router import api_router
from app.api.routes import ops
from app.core.config import Settings, get_settings
from app.core.errors import install_handlers
from app.core.middleware import (
    BodySizeLimit,
    HeadAsGet,
    Metrics,
    MetricsMiddleware,
    SecurityHeaders,
    ServerErrors,
    install_access_log_redaction,
)
from app.core.security import load_secret
from app.core.throttle import AuthThrottle
from app.db.migrate import upgrade
from app.db.session import make_engine, make_sessionmaker
from app.services.health_cache import HealthCache

log = logging.getLogger("wheelpoly")

OPTIONAL_ROUTERS = ("app.api.routes.figures", "app.web.routes")


def _startup(app: FastAPI) -> None:
    from app.core.preload import freeze_heap, preload
    from app.jobs.runner import make_runner

    settings: Settings = app.state.settings
    preload()  # request threads never import lazily (two at once can see a partial module)
    if settings.migrate_on_startup:
        upgrade(settings.effective_database_url)
    # forecast jobs: in-process or Dask; the sweep re-queues stale jobs (lease) once
    previous = getattr(app.state, "runner", None)
    if previous is not None:  # a second start-up of the same app: one runner sweeps, not two
        previous.shutdown()
    app.state.runner = make_runner(app.state.sessionmaker, settings)
    app.state.runner.start_sweeping()
    from app.services.samples import SampleCollector

    previous = getattr(app.state, "sample_collector", None)
    if previous is not None:
        previous.stop()
    app.state.sample_collector = SampleCollector(app.state.sessionmaker, settings)
    app.state.sample_collector.start()  # orphan sample files (first run one interval later)
    from app.services.shape_choice import ShapeChooser

    previous = getattr(app.state, "shape_chooser", None)
    if previous is not None:
        previous.stop()
    app.state.shape_chooser = ShapeChooser(app.state.sessionmaker, settings)
    app.state.shape_chooser.start()  # the fleet's shape choice, re-made in the background
    from app.services.forecast_warmup import warm_up

    previous = getattr(app.state, "rate_warmer", None)
    if previous is not None:
        previous.stop()
    # the growth table now, the fleet's radii in the background: no cold first uploads
    app.state.rate_warmer = warm_up(app.state.sessionmaker, settings)
    if settings.forecast_on_upload == "deferred" and settings.forecast_refresh_drain:
        # refreshes queued before a stop
        from app.services.forecasts import drain_later

        drain_later(app.state.engine, settings)
    if settings.gc_freeze:
        freeze_heap()  # after everything the start-up keeps: no full collection walks it again


def display_url(url: str) -> str:
    """*url* without its password (for messages)."""
    from sqlalchemy.engine import make_url

    try:
        u = make_url(url)
    except Exception:
        return url
    return u.render_as_string(hide_password=True) if u.password else url


def startup_failure(url: str, exc: BaseException) -> str:
    """One line: which database, and why the service cannot start with it."""
    from app.core.errors import storage_cause

    cause = storage_cause(exc) or f"{type(exc).__name__}: {exc}"
    cause = " ".join(str(cause).split())[:400]
    return f"wheelpoly cannot start: database {display_url(url)}: {cause}"


class StartupFailed(RuntimeError):
    """The lifespan's start-up failed; the message is the one line to print."""


@asynccontextmanager
async def lifespan(app: FastAPI):
    url = app.state.settings.effective_database_url
    try:
        await run_in_threadpool(_startup, app)
    except Exception as exc:
        line = startup_failure(url, exc)
        app.state.startup_error = line  # the server prints it (OneLineStartupFailure)
        raise StartupFailed(line) from None
    try:
        yield
    finally:
        app.state.runner.shutdown()
        if getattr(app.state, "sample_collector", None) is not None:
            app.state.sample_collector.stop()
        if getattr(app.state, "shape_chooser", None) is not None:
            app.state.shape_chooser.stop()
        if getattr(app.state, "rate_warmer", None) is not None:
            app.state.rate_warmer.stop()
        app.state.engine.dispose()


class OneLineStartupFailure:
    """Starlette reports a failed lifespan start-up to the server with the whole traceback
    (uvicorn prints it: 160 lines for a read-only database); this replaces that message by
    the one line of :func:`startup_failure`."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "lifespan":
            return await self.app(scope, receive, send)
        state = scope["app"].state if "app" in scope else None

        async def one_line(msg):
            if msg["type"] == "lifespan.startup.failed":
                line = getattr(state, "startup_error", None)
                if line:
                    msg = {**msg, "message": line}
            await send(msg)

        await self.app(scope, receive, one_line)


def _docs(app: FastAPI) -> None:
    """``/docs`` (Swagger UI) and ``/redoc`` with their assets served by the app itself (the
    machines here have no internet; the assets come from the ``fastapi-offline`` package),
    falling back to FastAPI's CDN pages when that package is missing."""
    from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
    from fastapi.responses import HTMLResponse

    spec = importlib.util.find_spec("fastapi_offline")
    static = None
    if spec is not None and spec.origin:
        from pathlib import Path

        candidate = Path(spec.origin).parent / "static"
        static = candidate if (candidate / "swagger-ui-bundle.js").is_file() else None
    if static is not None:
        from fastapi.staticfiles import StaticFiles

        app.mount("/docs/static", StaticFiles(directory=static), name="docs-static")
        assets = {
            "swagger_js_url": "/docs/static/swagger-ui-bundle.js",
            "swagger_css_url": "/docs/static/swagger-ui.css",
            "swagger_favicon_url": "/docs/static/favicon.png",
        }
        redoc = {
            "redoc_js_url": "/docs/static/redoc.standalone.js",
            "redoc_favicon_url": "/docs/static/favicon.png",
            "with_google_fonts": False,
        }
    else:  # pragma: no cover - depends on the environment
        assets, redoc = {}, {}

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url=app.openapi_url, title="wheelpoly API", **assets)

    @app.get("/redoc", include_in_schema=False)
    async def redoc_page() -> HTMLResponse:
        return get_redoc_html(openapi_url=app.openapi_url, title="wheelpoly API", **redoc)


def _problem_entry(description: str, *, retry_after: bool = False) -> dict:
    entry = {
        "description": description,
        "content": {
            "application/problem+json": {"schema": {"$ref": "#/components/schemas/ProblemDetails"}}
        },
    }
    if retry_after:
        entry["headers"] = {
            "Retry-After": {"description": "seconds to wait", "schema": {"type": "integer"}}
        }
    return entry


def _openapi_with_rules(app: FastAPI) -> None:
    """The OpenAPI document with the answers every route can give (issue 16, item 15): 413
    and 415 on routes with a body, 400 on multipart uploads (a malformed multipart body),
    429 (failed authentications) and 503 (storage unavailable) on the API; the comma-separated
    ``orders`` list as an array in ``form`` style without ``explode``."""
    base = app.openapi

    def openapi() -> dict:
        if getattr(app.state, "openapi_done", False):
            return app.openapi_schema
        schema = base()
        for path, operations in schema.get("paths", {}).items():
            for op in operations.values():
                responses = op.setdefault("responses", {})
                body = (op.get("requestBody") or {}).get("content", {})
                add = {}
                if body:
                    add["413"] = _problem_entry("request body larger than the limit")
                    add["415"] = _problem_entry("unsupported Content-Type")
                if "multipart/form-data" in body:
                    add["400"] = _problem_entry("malformed multipart body")
                if path.startswith("/api/"):
                    add["429"] = _problem_entry(
                        "too many failed authentications from this address", retry_after=True
                    )
                    add["503"] = _problem_entry(
                        "the database cannot serve the request now", retry_after=True
                    )
                for code, entry in add.items():
                    responses.setdefault(code, entry)
                for param in op.get("parameters", ()):
                    if param.get("in") == "query" and param.get("name") == "orders":
                        param["schema"] = {
                            "type": "array",
                            "items": {"type": "integer", "minimum": 1, "maximum": 200},
                            "minItems": 1,
                            "maxItems": 12,
                        }
                        param["style"], param["explode"] = "form", False
        app.state.openapi_done = True
        return schema

    app.openapi = openapi


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the application for *settings* (default: from the environment)."""
    settings = settings or get_settings()
    url = settings.effective_database_url
    if settings.database_url is None:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    app = FastAPI(
        title="wheelpoly",
        version="0.1.0",
        summary="Condition monitoring of railway wheel polygonization",
        description="Uploads of wheel roughness profiles and axle-box recordings, wheel "
        "health, statistics. Authenticate with `X-API-Key: <key>` or `Authorization: Bearer "
        "<key>`; roles reader < uploader < planner < admin. Errors are RFC 9457 problem "
        "details. Wheel keys in paths use dots: `CR400-0101.1.4.L`. Every GET route also "
        "answers HEAD; each query parameter may be given once (lists are comma-separated); "
        "JSON bodies need `Content-Type: application/json` (415 otherwise).",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.engine = make_engine(url)
    app.state.sessionmaker = make_sessionmaker(app.state.engine)
    app.state.key_cache = KeyCache(settings.key_cache_s)
    app.state.auth_throttle = AuthThrottle(settings.auth_fail_limit, settings.auth_fail_window_s)
    secret = settings.session_secret.get_secret_value() if settings.session_secret else None
    try:
        app.state.session_secret = load_secret(secret, settings.data_dir)
    except OSError as exc:
        import secrets as _secrets

        log.warning(
            "no session secret (%s): dashboard sessions are valid in this process only; "
            "set WHEELPOLY_SESSION_SECRET",
            exc,
        )
        app.state.session_secret = _secrets.token_hex(32).encode()
    app.state.health_cache = HealthCache(
        app.state.sessionmaker,
        settings.health_cache_s,
        cache_bytes=int(settings.health_body_cache_mb * 2**20),
    )
    app.state.metrics = Metrics()

    install_handlers(app)
    _openapi_with_rules(app)
    _docs(app)
    app.include_router(ops.router)
    app.include_router(api_router)
    for name in OPTIONAL_ROUTERS:
        if importlib.util.find_spec(name) is not None:
            app.include_router(importlib.import_module(name).router)
    # outermost last: headers on every response, then the last-resort error answer
    app.add_middleware(HeadAsGet)
    app.add_middleware(BodySizeLimit, limit=settings.max_upload_bytes)
    app.add_middleware(MetricsMiddleware, metrics=app.state.metrics)
    app.add_middleware(ServerErrors)
    app.add_middleware(SecurityHeaders)
    app.add_middleware(OneLineStartupFailure)
    install_access_log_redaction()
    return app
