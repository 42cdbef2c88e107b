"""The statements of one profile upload (issue 17, "uploads at speed"): the work that no
longer reaches the database is shown not to, and the answers stay those of the path before."""

from __future__ import annotations

import pytest
from sqlalchemy import event

import app.api.routes.measurements as route
from tests.app.helpers import form, profile_csv

pytestmark = pytest.mark.db


def _upload(client, auth, mileage_km, seed, day):
    return client.post(
        "/api/v1/profiles",
        files={"file": ("p.csv", profile_csv(20, 8.0, seed=seed))},
        data=form(axle=4, mileage_km=mileage_km, measured_at=f"2026-11-{day:02d}T08:00:00Z"),
        headers=auth("uploader"),
    )


@pytest.mark.parametrize("refresh", [True, False])
def test_the_response_of_an_upload_reads_nothing(app, client, auth, monkeypatch, refresh):
    """The response model is built from the row object the upload wrote: no statement. (With
    the forecast refresh on, the refresh's ``load_only`` read of the wheel's profiles used to
    defer the new record's unloaded ``withdrawn_at``, and the response read it by one more
    SELECT.)"""
    app.state.settings.forecast_on_upload = refresh
    seen: list[str] = []
    real = route.profile_out

    def out(p):
        engine = app.state.engine
        listen = lambda *a: seen.append(a[2])  # noqa: E731  (conn, cursor, statement, ...)
        event.listen(engine, "before_cursor_execute", listen)
        try:
            return real(p)
        finally:
            event.remove(engine, "before_cursor_execute", listen)

    monkeypatch.setattr(route, "profile_out", out)
    for i, km in enumerate((10_000.0, 12_000.0, 14_000.0)):
        r = _upload(client, auth, km, seed=i, day=i + 1)
        assert r.status_code == 201, r.text
        body = r.json()
        assert body["withdrawn_at"] is None and body["revision"] == 1
        assert body["mileage_km"] == km
        assert seen == [], seen
    # the stored row agrees with the answer
    got = client.get(f"/api/v1/profiles/{body['id']}", headers=auth("uploader")).json()
    assert got["withdrawn_at"] is None and got["revision"] == 1
