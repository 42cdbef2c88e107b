"""Role matrix: every /api/v1 route declares a role, refuses a missing or unknown key (401)
and a key of the role just below the one it needs (403); the role hierarchy itself."""

from __future__ import annotations

import re

import pytest
from fastapi.routing import APIRoute

from app.core.security import Role

ORDER = [Role.reader, Role.uploader, Role.planner, Role.admin]


def _flat_routes(routes):
    """APIRoutes, also those FastAPI keeps inside included routers (effective contexts)."""
    for r in routes:
        if hasattr(r, "effective_route_contexts"):
            yield from r.effective_route_contexts()
        elif isinstance(r, APIRoute):
            yield r


def _needed_role(route) -> Role | None:
    stack = list(route.dependant.dependencies)
    while stack:
        d = stack.pop()
        name = getattr(d.call, "__name__", "")
        if name.startswith("require_"):
            return Role(name.removeprefix("require_"))
        stack.extend(d.dependencies)
    return None


def _api_routes():
    from app.core.config import Settings
    from app.main import create_app

    app = create_app(Settings(database_url="sqlite:////nonexistent/x.db", migrate_on_startup=False))
    out = []
    for r in _flat_routes(app.routes):
        if r.path.startswith("/api/"):
            for m in sorted(r.methods - {"HEAD", "OPTIONS"}):
                out.append((m, r.path, _needed_role(r)))
    app.state.engine.dispose()
    return out


ROUTES = _api_routes()
IDS = [f"{m} {p}" for m, p, _ in ROUTES]


def _url(path: str) -> str:
    path = path.replace("{key}", "CR400-0101.1.4.L")
    return re.sub(r"\{[^}]+\}", "1", path)


def test_every_api_route_declares_a_role():
    missing = [f"{m} {p}" for m, p, role in ROUTES if role is None]
    assert not missing, f"routes without require_role: {missing}"
    assert len(ROUTES) >= 20


def test_expected_roles():
    roles = {(m, p): r for m, p, r in ROUTES}
    assert roles[("POST", "/api/v1/profiles")] == Role.uploader
    assert roles[("POST", "/api/v1/axlebox-recordings")] == Role.uploader
    assert roles[("POST", "/api/v1/wheels/{key}/reprofilings")] == Role.uploader
    assert roles[("GET", "/api/v1/fleet/health")] == Role.reader
    assert roles[("POST", "/api/v1/keys")] == Role.admin


@pytest.mark.parametrize(("method", "path", "role"), ROUTES, ids=IDS)
def test_missing_or_unknown_key_is_401(client, keys, method, path, role):
    url = _url(path)
    r = client.request(method, url, json={})
    assert r.status_code == 401, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert "www-authenticate" in r.headers
    r = client.request(method, url, json={}, headers={"X-API-Key": "wp_not-a-key"})
    assert r.status_code == 401
    r = client.request(method, url, json={}, headers={"Authorization": "Bearer wp_nope"})
    assert r.status_code == 401


@pytest.mark.parametrize(("method", "path", "role"), ROUTES, ids=IDS)
def test_every_lower_role_is_403_and_needed_role_passes_auth(client, keys, method, path, role):
    # the "a key of the wrong role": every role below the needed one, not only the
    # one just below (a route guarded by a set of roles instead of the hierarchy would pass
    # that check and still admit a reader)
    assert role is not None
    url = _url(path)
    for lower in ORDER[: ORDER.index(role)]:
        r = client.request(method, url, json={}, headers={"X-API-Key": keys[lower]})
        assert r.status_code == 403, (lower, r.text)
        assert r.json()["errors"][0]["field"] == "X-API-Key"
    for allowed in ORDER[ORDER.index(role) :]:
        r = client.request(method, url, json={}, headers={"X-API-Key": keys[allowed]})
        assert r.status_code not in (401, 403), (allowed, r.text)


def test_hierarchy():
    assert Role.admin.allows("reader") and Role.planner.allows("uploader")
    assert not Role.reader.allows("uploader") and not Role.uploader.allows("planner")


def test_settings_refuse_unsafe_or_contradictory_values(tmp_path):
    from pydantic import ValidationError

    from app.core.config import Settings

    with pytest.raises(ValidationError, match="ALLOW_INSECURE_AUTH"):
        Settings(auth_mode="disabled", data_dir=tmp_path)
    with pytest.raises(ValidationError, match="order_level_watch_db"):
        Settings(order_level_watch_db=31, order_level_alarm_db=30, data_dir=tmp_path)
    with pytest.raises(ValidationError, match="order_band_low"):
        Settings(order_band_low=30, order_band_high=10, data_dir=tmp_path)


def test_settings_from_environment(monkeypatch, tmp_path):
    from app.core.config import Settings

    monkeypatch.setenv("WHEELPOLY_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("WHEELPOLY_AXLEBOX_RMS_ALARM_G", "40")
    s = Settings()
    assert s.axlebox_rms_alarm_g == 40.0
    assert s.effective_database_url == f"sqlite:///{(tmp_path / 'wheelpoly.db').resolve()}"


def test_auth_disabled_admits_everyone(db_url, tmp_path):
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app

    s = Settings(database_url=db_url, data_dir=tmp_path, auth_mode="disabled",
                 allow_insecure_auth=True)  # fmt: skip
    application = create_app(s)
    try:
        with TestClient(application) as c:
            assert c.get("/api/v1/wheels").status_code == 200
            assert c.get("/api/v1/keys").status_code == 200  # even admin routes
    finally:
        application.state.engine.dispose()
