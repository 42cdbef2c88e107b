"""The dependencies every upload resolves (role, session, settings) run on the event loop:
FastAPI runs a sync dependency in the thread pool, a hop per request for what is an
attribute read (``get_settings_dep`` was one)."""

from __future__ import annotations

import inspect

import fastapi.dependencies.utils as fastapi_deps

from app.api import deps


def test_settings_dependency_is_async():
    assert inspect.iscoroutinefunction(deps.get_settings_dep)


def test_an_upload_route_resolves_its_dependencies_without_the_thread_pool(
    client, auth, monkeypatch
):
    calls: list[str] = []
    real = fastapi_deps.run_in_threadpool

    async def counted(fn, *args, **kwargs):
        calls.append(getattr(fn, "__name__", repr(fn)))
        return await real(fn, *args, **kwargs)

    monkeypatch.setattr(fastapi_deps, "run_in_threadpool", counted)
    headers = {**auth("uploader"), "content-type": "text/plain"}
    for _ in range(2):  # the first resolves the key (its own hop, in app.api.deps), the
        r = client.post("/api/v1/profiles", content=b"x", headers=headers)  # second from cache
        assert r.status_code == 415, r.text
        assert r.json()["errors"][0]["field"] == "content-type"
    assert calls == []
