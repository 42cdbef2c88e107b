"""Pure ASGI middleware: request-body size limit (before any parsing) and Prometheus metrics."""

from __future__ import annotations

import json
import time

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from app.core.errors import PROBLEM_JSON, TYPE_BASE, Problem


def _too_large(limit: int) -> Problem:
    return Problem(
        413,
        f"request body larger than the limit of {limit} bytes",
        title="Content Too Large",
        type_=TYPE_BASE + "content-too-large",
        errors=[{"field": "file", "problem": f"larger than {limit} bytes", "line": None}],
    )


class BodySizeLimit:
    """Refuse bodies above *limit* bytes with 413: at once from ``Content-Length``, and while
    streaming by counting (chunked bodies or a lying header) — before anything is parsed."""

    def __init__(self, app, limit: int):
        self.app = app
        self.limit = limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = 0
                if declared > self.limit:
                    return await _send_problem(send, _too_large(self.limit))
        received = 0
        limit = self.limit

        async def counted():
            nonlocal received
            msg = await receive()
            if msg["type"] == "http.request":
                received += len(msg.get("body", b""))
                if received > limit:
                    raise _too_large(limit)
            return msg

        started = False

        async def tracking_send(msg):
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, counted, tracking_send)
        except Problem as p:
            if started or p.status != 413:
                raise
            await _send_problem(send, p)


async def _send_problem(send, p: Problem) -> None:
    body = json.dumps(
        {
            "type": p.type,
            "title": p.title,
            "status": p.status,
            "detail": p.detail,
            "errors": p.errors,
        }
    ).encode()
    await send(
        {
            "type": "http.response.start",
            "status": p.status,
            "headers": [
                (b"content-type", PROBLEM_JSON.encode()),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class Metrics:
    """The app's Prometheus collectors (own registry, so several apps may coexist)."""

    def __init__(self):
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "wheelpoly_http_requests_total",
            "HTTP requests",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "wheelpoly_http_request_duration_seconds",
            "HTTP request duration",
            ["route"],
            buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10),
            registry=self.registry,
        )
        self.wheels = Gauge(
            "wheelpoly_wheels", "Wheels by health status (at the last scrape)", ["status"],
            registry=self.registry,
        )  # fmt: skip
        self.uploads = Counter(
            "wheelpoly_uploads_total",
            "Uploaded measurements",
            ["kind", "created"],
            registry=self.registry,
        )


class MetricsMiddleware:
    def __init__(self, app, metrics: Metrics):
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        t0 = time.perf_counter()
        status = [500]

        async def tracking_send(msg):
            if msg["type"] == "http.response.start":
                status[0] = msg["status"]
            await send(msg)

        try:
            await self.app(scope, receive, tracking_send)
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            self.metrics.requests.labels(scope["method"], path, str(status[0])).inc()
            self.metrics.latency.labels(path).observe(time.perf_counter() - t0)
