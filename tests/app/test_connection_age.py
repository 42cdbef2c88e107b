"""Keep-alive connections that stay on one worker (issue 17, "uploads at speed"): eight
clients' connections, opened together, all landed on one of `serve --workers 2`'s processes
(seen: 8/0 and 7/1 for a whole run) and the other process idled. `connection_max_age_s`
makes uvicorn close a connection after its first response once it is that old, so the client
reconnects and lands where the kernel hands it (docs/decisions/fleet.md)."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import pytest

from tests.app.helpers import wait_for

pytestmark = pytest.mark.committed  # a real server on its own thread


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_old_keep_alive_connection_is_closed_after_its_response(settings):
    import uvicorn

    from app.main import create_app

    app = create_app(settings.model_copy(update={"migrate_on_startup": False}))
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning",
                                           limit_connection_max_age=1))  # fmt: skip
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, "the server started", 30.0)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}") as c:
            first = c.get("/healthz")
            assert first.status_code == 200 and first.headers.get("connection") != "close"
            again = c.get("/healthz")  # young: kept
            assert again.headers.get("connection") != "close"
            time.sleep(1.05)  # past the age (1 s minus up to 10 % jitter)
            old = c.get("/healthz")
            assert old.status_code == 200 and old.headers.get("connection") == "close"
            after = c.get("/healthz")  # the client reconnects on its own
            assert after.status_code == 200 and after.headers.get("connection") != "close"
    finally:
        server.should_exit = True
        thread.join(30)
        app.state.engine.dispose()
    assert not thread.is_alive()
